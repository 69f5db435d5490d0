#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <set>
#include <sstream>

#include <cmath>

#include "common/stats.hpp"
#include "tools/eval/evaluator.hpp"
#include "tools/plot/plot.hpp"

namespace fs = std::filesystem;

namespace tether {

namespace {

// The project's quantile sketch (1 % relative error): the same figures the latency tools give.
double percentile(const std::vector<double>& v, double p) {
  StreamingStats s;
  for (double x : v) s.add(x);
  return s.quantile(p / 100);
}

struct Tally {
  int n = 0, successes = 0, interventions = 0, revokes = 0, aborts = 0;
  // A replay is faithful when it reproduces the demonstration's outcome: a labelled scripted failure
  // (a missed grasp on purpose) must fail again, so it is not counted against the simulator.
  int recorded_successes = 0, recorded_successes_reproduced = 0, outcomes_reproduced = 0;
  int64_t motion_commands = 0, motion_while_revoked = 0;
  std::map<std::string, int64_t> limits;
  std::map<std::string, int> categories;
  std::vector<double> latency_ms, time_to_success_s;
  void add(const AttemptResult& a) {
    ++n;
    successes += a.success;
    const bool recorded_success = a.recorded_outcome == "success";
    recorded_successes += recorded_success;
    recorded_successes_reproduced += recorded_success && a.success;
    outcomes_reproduced += recorded_success == a.success;
    interventions += a.interventions;
    revokes += a.revokes;
    aborts += a.aborted;
    motion_commands += a.motion_commands;
    motion_while_revoked += a.motion_commands_while_revoked;
    for (const auto& [k, v] : a.limit_events) limits[k] += v;
    ++categories[a.category];
    latency_ms.insert(latency_ms.end(), a.obs_to_command_ms.begin(), a.obs_to_command_ms.end());
    if (a.success) time_to_success_s.push_back(a.time_to_success_s);
  }
  nlohmann::json to_json() const {
    const Interval ci = wilson_interval(successes, n);
    nlohmann::json j = {{"attempts", n},
                        {"successes", successes},
                        {"success_rate", n ? static_cast<double>(successes) / n : 0.0},
                        {"wilson95", {ci.low, ci.high}},
                        {"recorded_successes", recorded_successes},
                        {"recorded_successes_reproduced", recorded_successes_reproduced},
                        {"outcomes_reproduced", outcomes_reproduced},
                        {"interventions", interventions},
                        {"revokes", revokes},
                        {"aborts", aborts},
                        {"motion_commands", motion_commands},
                        {"motion_commands_while_revoked", motion_while_revoked},
                        {"limit_events", limits},
                        {"failure_categories", categories}};
    if (!latency_ms.empty()) j["obs_to_command_ms"] = {{"p50", percentile(latency_ms, 50)}, {"p99", percentile(latency_ms, 99)}};
    if (!time_to_success_s.empty()) j["time_to_success_s_median"] = percentile(time_to_success_s, 50);
    return j;
  }
};

std::string pct(double x) {
  char b[16];
  std::snprintf(b, sizeof b, "%.0f%%", 100 * x);
  return b;
}

std::string rate_cell(const Tally& t) {
  const Interval ci = wilson_interval(t.successes, t.n);
  return std::to_string(t.successes) + "/" + std::to_string(t.n) + " (" + pct(t.n ? double(t.successes) / t.n : 0) + ", 95% CI " +
         pct(ci.low) + "–" + pct(ci.high) + ")";
}

// The attempts tallied by baseline and by placement, and the shadow baseline pooled over seeds.
struct Tallies {
  std::map<std::string, Tally> by_mode;
  std::map<std::string, std::map<std::string, Tally>> by_condition;  // mode -> condition
  std::vector<std::string> conditions;                               // sorted
  Tally closed_loop, replay;
  double shadow_pos = 0, shadow_rot = 0, shadow_grip = 0;  // RMSEs and agreement, weighted by predictions
  int64_t shadow_n = 0;
};

Tallies tally(const EvalResult& r) {
  Tallies t;
  std::set<std::string> conditions;
  for (const auto& a : r.attempts) {
    t.by_mode[a.mode].add(a);
    t.by_condition[a.mode][a.condition].add(a);
    conditions.insert(a.condition);
  }
  t.conditions.assign(conditions.begin(), conditions.end());
  if (t.by_mode.count("closed_loop")) t.closed_loop = t.by_mode["closed_loop"];
  if (t.by_mode.count("replay")) t.replay = t.by_mode["replay"];
  for (const auto& s : r.shadow)
    if (s.predictions > 0) {
      t.shadow_pos += s.position_rmse_mm * s.position_rmse_mm * s.predictions;
      t.shadow_rot += s.rotation_rmse_deg * s.rotation_rmse_deg * s.predictions;
      t.shadow_grip += s.gripper_agreement * s.predictions;
      t.shadow_n += s.predictions;
    }
  if (t.shadow_n) {
    t.shadow_pos = std::sqrt(t.shadow_pos / t.shadow_n);
    t.shadow_rot = std::sqrt(t.shadow_rot / t.shadow_n);
    t.shadow_grip /= t.shadow_n;
  }
  return t;
}

nlohmann::json report_json(const EvalResult& r, Tallies& t) {
  nlohmann::json j;
  j["plan"] = r.plan.to_json();
  j["wall_s"] = r.wall_s;
  for (const auto& [mode, tm] : t.by_mode) {
    j["baselines"][mode] = tm.to_json();
    for (const auto& [c, tc] : t.by_condition[mode]) j["baselines"][mode]["by_placement"][c] = tc.to_json();
  }
  j["baselines"]["shadow"] = {{"predictions", t.shadow_n},
                              {"position_rmse_mm", t.shadow_pos},
                              {"rotation_rmse_deg", t.shadow_rot},
                              {"gripper_agreement", t.shadow_grip}};
  j["offline"] = {{"frames", r.offline_frames},
                  {"position_rmse_mm", r.offline_position_rmse_mm},
                  {"rotation_rmse_deg", r.offline_rotation_rmse_deg},
                  {"gripper_agreement", r.offline_gripper_agreement}};
  if (!r.inference_us.empty())
    j["inference_us"] = {
        {"p50", percentile(r.inference_us, 50)}, {"p99", percentile(r.inference_us, 99)}, {"n", r.inference_us.size()}};
  for (const auto& a : r.attempts)
    j["attempts"].push_back({{"mode", a.mode},
                             {"episode_id", a.episode_id},
                             {"seed", a.seed},
                             {"condition", a.condition},
                             {"attempt", a.attempt},
                             {"success", a.success},
                             {"category", a.category},
                             {"duration_s", a.duration_s},
                             {"time_to_success_s", a.time_to_success_s},
                             {"max_cube_displacement_m", a.max_cube_displacement_m},
                             {"revokes", a.revokes},
                             {"interventions", a.interventions},
                             {"aborted", a.aborted},
                             {"motion_commands_while_revoked", a.motion_commands_while_revoked}});
  return j;
}

// Success by placement, both baselines with Wilson intervals.
void write_placement_plot(Tallies& t, const std::string& png) {
  std::vector<plot::BarSeries> bars;
  for (const char* mode : {"closed_loop", "replay"}) {
    if (!t.by_condition.count(mode)) continue;
    plot::BarSeries b{mode == std::string("closed_loop") ? "closed loop (policy)" : "replay (recorded actions)", {}, {}, {}};
    for (const auto& c : t.conditions) {
      const Tally& tc = t.by_condition[mode][c];
      const Interval ci = wilson_interval(tc.successes, tc.n);
      b.y.push_back(tc.n ? double(tc.successes) / tc.n : 0);
      b.err_low.push_back(ci.low);
      b.err_high.push_back(ci.high);
    }
    bars.push_back(b);
  }
  plot::bars_png(png, "success by cube placement (Wilson 95% intervals)", "success rate", t.conditions, bars,
                 1.2);  // headroom: the legend sits above a 100 % bar
}

// printf into a string (the report's fixed-precision figures).
template <class... Args>
std::string format(const char* f, Args... args) {
  char buf[512];
  std::snprintf(buf, sizeof buf, f, args...);
  return buf;
}

void md_plan(std::ostream& md, const EvalResult& r) {
  md << "# Policy evaluation\n\n";
  md << "Checkpoint `" << r.plan.checkpoint << "` (model " << r.plan.model_hash << ", data " << r.plan.data_hash << ", split "
     << r.plan.split_hash << ", code " << r.plan.code_version << ").\n";
  md << "Plan: " << r.plan.seeds.size()
     << (r.plan.split == "eval" ? " held-out" : " validation (model selection, not the result)") << " seeds × "
     << r.plan.attempts_per_seed << " attempt(s), success = `" << r.plan.success_predicate << "` within " << r.plan.timeout_s
     << " s, at most " << r.plan.max_rearm_acks
     << " re-arm ACKs. Declared in `eval_plan.json` before the first attempt. Wall time " << static_cast<int>(r.wall_s)
     << " s.\n\n";
}

void md_baselines(std::ostream& md, Tallies& t) {
  const Tally &cl = t.closed_loop, &rp = t.replay;
  md << "| baseline | result | interventions | revokes | aborts | motion commands while REVOKED |\n|---|---|---|---|---|---|\n";
  if (cl.n)
    md << "| closed loop (policy through the limits) | " << rate_cell(cl) << " | " << cl.interventions << " | " << cl.revokes
       << " | " << cl.aborts << " | " << cl.motion_while_revoked << " |\n";
  if (rp.n) {
    const Interval ci = wilson_interval(rp.recorded_successes_reproduced, rp.recorded_successes);
    md << "| replay of the recorded actions | " << rate_cell(rp) << "; of the " << rp.recorded_successes << " recorded successes "
       << rp.recorded_successes_reproduced << " (95% CI " << pct(ci.low) << "–" << pct(ci.high)
       << "); recorded outcome reproduced " << rp.outcomes_reproduced << "/" << rp.n << " | " << rp.interventions << " | "
       << rp.revokes << " | " << rp.aborts << " | " << rp.motion_while_revoked << " |\n";
  }
  md << format(
      "| shadow (open-loop prediction beside the replay, no authority) | position RMSE %.1f mm, rotation RMSE %.1f°, "
      "gripper agreement %s over %lld predictions | – | – | – | – |\n\n",
      t.shadow_pos, t.shadow_rot, pct(t.shadow_grip).c_str(), static_cast<long long>(t.shadow_n));
  md << "![success by placement](success_by_placement.png)\n\n";
  md << "| placement | closed loop | replay |\n|---|---|---|\n";
  auto& cl_by = t.by_condition["closed_loop"];
  auto& rp_by = t.by_condition["replay"];
  for (const auto& c : t.conditions)
    md << "| " << c << " | " << (cl_by.count(c) ? rate_cell(cl_by[c]) : "–") << " | "
       << (rp_by.count(c) ? rate_cell(rp_by[c]) : "–") << " |\n";
}

void md_failure_categories(std::ostream& md, const Tallies& t) {
  md << "\n## Failure categories\n\n| category | closed loop | replay |\n|---|---|---|\n";
  std::set<std::string> all;
  for (const auto& [k, v] : t.closed_loop.categories) all.insert(k);
  for (const auto& [k, v] : t.replay.categories) all.insert(k);
  auto count = [](const Tally& x, const std::string& k) { return x.categories.count(k) ? x.categories.at(k) : 0; };
  for (const auto& k : all) md << "| " << k << " | " << count(t.closed_loop, k) << " | " << count(t.replay, k) << " |\n";
}

void md_limits_and_latency(std::ostream& md, const EvalResult& r, const Tally& cl) {
  md << "\n## Limits and latency (closed loop)\n\n";
  md << "Commands with a servo limit active, of " << cl.motion_commands << " motion commands:";
  if (cl.limits.empty()) md << " none";
  for (const auto& [k, v] : cl.limits)
    md << format(" %s %.1f%%;", k.c_str(), cl.motion_commands ? 100.0 * v / cl.motion_commands : 0.0);
  md << "\n\n";
  if (!cl.latency_ms.empty())
    md << format("Observation → servo command (simulated clock: policy period plus servo phase): p50 %.1f ms, p99 %.1f ms.\n",
                 percentile(cl.latency_ms, 50), percentile(cl.latency_ms, 99));
  if (!r.inference_us.empty())
    md << format("Model inference (wall clock, this machine, %zu calls): p50 %.0f µs, p99 %.0f µs.\n", r.inference_us.size(),
                 percentile(r.inference_us, 50), percentile(r.inference_us, 99));
}

void md_ladder(std::ostream& md, const EvalResult& r, const Tallies& t) {
  const Tally &cl = t.closed_loop, &rp = t.replay;
  md << "\n## Evaluation ladder\n\n| rung | evidence here | status |\n|---|---|---|\n";
  md << format(
      "| offline (held-out recorded frames) | position RMSE %.1f mm, rotation RMSE %.1f°, gripper agreement %s over "
      "%lld frames | measured |\n",
      r.offline_position_rmse_mm, r.offline_rotation_rmse_deg, pct(r.offline_gripper_agreement).c_str(),
      static_cast<long long>(r.offline_frames));
  md << "| simulation replay | recorded actions " << (rp.n ? rate_cell(rp) : "not run") << "; policy closed loop "
     << (cl.n ? rate_cell(cl) : "not run") << " | measured |\n";
  md << format(
      "| shadow mode | in simulation beside the replay: position RMSE %.1f mm, gripper agreement %s | simulated only: "
      "no operator sessions with a shadow policy yet |\n",
      t.shadow_pos, pct(t.shadow_grip).c_str());
  md << "| supervised deployment | the policy leads only after an operator ACK, through the same watchdog and servo limits; "
     << cl.motion_while_revoked
     << " motion commands while REVOKED | not available: needs a real robot and an operator (card: prohibited) |\n";
}

// Which baseline explains the failures: replay against closed loop.
void md_diagnosis(std::ostream& md, const Tallies& t) {
  const Tally &cl = t.closed_loop, &rp = t.replay;
  md << "\n## Diagnosis\n\n";
  if (!cl.n || !rp.n) return;
  const double cl_rate = double(cl.successes) / cl.n, rp_rate = double(rp.successes) / rp.n;
  if (rp_rate < 0.5)
    md << "The recorded actions themselves mostly fail when replayed open loop in the same reset: the task needs feedback, so "
          "the "
          "closed-loop figure is the one that counts, and replay is no upper bound.\n";
  else if (cl_rate + 0.2 < rp_rate)
    md << "Replay succeeds where the policy does not: the simulator and reset reproduce the demonstrations, so the gap is the "
          "policy's (compounding error or a missed phase: see the failure categories and the shadow error).\n";
  else
    md << "The policy is within 20 points of replaying the recorded actions: the remaining failures are shared with open-loop "
          "replay or are category-specific (see above).\n";
}

}  // namespace

void write_eval_report(const EvalResult& r, const std::string& dir) {
  fs::create_directories(dir);
  Tallies t = tally(r);
  std::ofstream(fs::path(dir) / "report.json") << report_json(r, t).dump(2) << "\n";
  write_placement_plot(t, (fs::path(dir) / "success_by_placement.png").string());
  std::ostringstream md;
  md_plan(md, r);
  md_baselines(md, t);
  md_failure_categories(md, t);
  md_limits_and_latency(md, r, t.closed_loop);
  md_ladder(md, r, t);
  md_diagnosis(md, t);
  std::ofstream(fs::path(dir) / "report.md") << md.str();
}

}  // namespace tether

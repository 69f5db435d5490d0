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
  int64_t motion_commands = 0, motion_while_revoked = 0;
  std::map<std::string, int64_t> limits;
  std::map<std::string, int> categories;
  std::vector<double> latency_ms, time_to_success_s;
  void add(const AttemptResult& a) {
    ++n;
    successes += a.success;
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

}  // namespace

void write_eval_report(const EvalResult& r, const std::string& dir) {
  fs::create_directories(dir);
  std::map<std::string, Tally> by_mode;
  std::map<std::string, std::map<std::string, Tally>> by_condition;  // mode -> condition
  std::set<std::string> conditions;
  for (const auto& a : r.attempts) {
    by_mode[a.mode].add(a);
    by_condition[a.mode][a.condition].add(a);
    conditions.insert(a.condition);
  }
  double shadow_pos = 0, shadow_rot = 0, shadow_grip = 0;
  int64_t shadow_n = 0;
  for (const auto& s : r.shadow)
    if (s.predictions > 0) {
      shadow_pos += s.position_rmse_mm * s.position_rmse_mm * s.predictions;
      shadow_rot += s.rotation_rmse_deg * s.rotation_rmse_deg * s.predictions;
      shadow_grip += s.gripper_agreement * s.predictions;
      shadow_n += s.predictions;
    }
  if (shadow_n) {
    shadow_pos = std::sqrt(shadow_pos / shadow_n);
    shadow_rot = std::sqrt(shadow_rot / shadow_n);
    shadow_grip /= shadow_n;
  }

  nlohmann::json j;
  j["plan"] = r.plan.to_json();
  j["wall_s"] = r.wall_s;
  for (const auto& [mode, t] : by_mode) {
    j["baselines"][mode] = t.to_json();
    for (const auto& [c, tc] : by_condition[mode]) j["baselines"][mode]["by_placement"][c] = tc.to_json();
  }
  j["baselines"]["shadow"] = {{"predictions", shadow_n},
                              {"position_rmse_mm", shadow_pos},
                              {"rotation_rmse_deg", shadow_rot},
                              {"gripper_agreement", shadow_grip}};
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
                             {"revokes", a.revokes},
                             {"interventions", a.interventions},
                             {"aborted", a.aborted},
                             {"motion_commands_while_revoked", a.motion_commands_while_revoked}});
  std::ofstream(fs::path(dir) / "report.json") << j.dump(2) << "\n";

  // Success by placement, both baselines with Wilson intervals.
  std::vector<std::string> cats(conditions.begin(), conditions.end());
  std::vector<plot::BarSeries> bars;
  for (const char* mode : {"closed_loop", "replay"}) {
    if (!by_condition.count(mode)) continue;
    plot::BarSeries b{mode == std::string("closed_loop") ? "closed loop (policy)" : "replay (recorded actions)", {}, {}, {}};
    for (const auto& c : cats) {
      const Tally& t = by_condition[mode][c];
      const Interval ci = wilson_interval(t.successes, t.n);
      b.y.push_back(t.n ? double(t.successes) / t.n : 0);
      b.err_low.push_back(ci.low);
      b.err_high.push_back(ci.high);
    }
    bars.push_back(b);
  }
  plot::bars_png((fs::path(dir) / "success_by_placement.png").string(), "success by cube placement (Wilson 95% intervals)",
                 "success rate", cats, bars, 1.2);  // headroom: the legend sits above a 100 % bar

  const Tally cl = by_mode.count("closed_loop") ? by_mode["closed_loop"] : Tally{};
  const Tally rp = by_mode.count("replay") ? by_mode["replay"] : Tally{};
  std::ostringstream md;
  md << "# Policy evaluation\n\n";
  md << "Checkpoint `" << r.plan.checkpoint << "` (model " << r.plan.model_hash << ", data " << r.plan.data_hash << ", split "
     << r.plan.split_hash << ", code " << r.plan.code_version << ").\n";
  md << "Plan: " << r.plan.seeds.size()
     << (r.plan.split == "eval" ? " held-out" : " validation (model selection, not the result)") << " seeds × "
     << r.plan.attempts_per_seed << " attempt(s), success = `" << r.plan.success_predicate << "` within " << r.plan.timeout_s
     << " s, at most " << r.plan.max_rearm_acks
     << " re-arm ACKs. Declared in `eval_plan.json` before the first attempt. Wall time " << static_cast<int>(r.wall_s)
     << " s.\n\n";
  md << "| baseline | result | interventions | revokes | aborts | motion commands while REVOKED |\n|---|---|---|---|---|---|\n";
  if (cl.n)
    md << "| closed loop (policy through the limits) | " << rate_cell(cl) << " | " << cl.interventions << " | " << cl.revokes
       << " | " << cl.aborts << " | " << cl.motion_while_revoked << " |\n";
  if (rp.n)
    md << "| replay of the recorded actions | " << rate_cell(rp) << " | " << rp.interventions << " | " << rp.revokes << " | "
       << rp.aborts << " | " << rp.motion_while_revoked << " |\n";
  char buf[512];
  std::snprintf(buf, sizeof buf,
                "| shadow (open-loop prediction beside the replay, no authority) | position RMSE %.1f mm, rotation RMSE %.1f°, "
                "gripper agreement %s over %lld predictions | – | – | – | – |\n\n",
                shadow_pos, shadow_rot, pct(shadow_grip).c_str(), static_cast<long long>(shadow_n));
  md << buf;
  md << "![success by placement](success_by_placement.png)\n\n";
  md << "| placement | closed loop | replay |\n|---|---|---|\n";
  for (const auto& c : cats)
    md << "| " << c << " | " << (by_condition["closed_loop"].count(c) ? rate_cell(by_condition["closed_loop"][c]) : "–") << " | "
       << (by_condition["replay"].count(c) ? rate_cell(by_condition["replay"][c]) : "–") << " |\n";
  md << "\n## Failure categories\n\n| category | closed loop | replay |\n|---|---|---|\n";
  std::set<std::string> all_cats;
  for (const auto& [k, v] : cl.categories) all_cats.insert(k);
  for (const auto& [k, v] : rp.categories) all_cats.insert(k);
  for (const auto& k : all_cats)
    md << "| " << k << " | " << (cl.categories.count(k) ? cl.categories.at(k) : 0) << " | "
       << (rp.categories.count(k) ? rp.categories.at(k) : 0) << " |\n";
  md << "\n## Limits and latency (closed loop)\n\n";
  md << "Commands with a servo limit active, of " << cl.motion_commands << " motion commands:";
  if (cl.limits.empty()) md << " none";
  for (const auto& [k, v] : cl.limits) {
    std::snprintf(buf, sizeof buf, " %s %.1f%%;", k.c_str(), cl.motion_commands ? 100.0 * v / cl.motion_commands : 0.0);
    md << buf;
  }
  md << "\n\n";
  if (!cl.latency_ms.empty()) {
    std::snprintf(buf, sizeof buf,
                  "Observation → servo command (simulated clock: policy period plus servo phase): p50 %.1f ms, p99 %.1f ms.\n",
                  percentile(cl.latency_ms, 50), percentile(cl.latency_ms, 99));
    md << buf;
  }
  if (!r.inference_us.empty()) {
    std::snprintf(buf, sizeof buf, "Model inference (wall clock, this machine, %zu calls): p50 %.0f µs, p99 %.0f µs.\n",
                  r.inference_us.size(), percentile(r.inference_us, 50), percentile(r.inference_us, 99));
    md << buf;
  }
  md << "\n## Evaluation ladder\n\n| rung | evidence here | status |\n|---|---|---|\n";
  std::snprintf(buf, sizeof buf,
                "| offline (held-out recorded frames) | position RMSE %.1f mm, rotation RMSE %.1f°, gripper agreement %s over "
                "%lld frames | measured |\n",
                r.offline_position_rmse_mm, r.offline_rotation_rmse_deg, pct(r.offline_gripper_agreement).c_str(),
                static_cast<long long>(r.offline_frames));
  md << buf;
  md << "| simulation replay | recorded actions " << (rp.n ? rate_cell(rp) : "not run") << "; policy closed loop "
     << (cl.n ? rate_cell(cl) : "not run") << " | measured |\n";
  std::snprintf(buf, sizeof buf,
                "| shadow mode | in simulation beside the replay: position RMSE %.1f mm, gripper agreement %s | simulated only: "
                "no operator sessions with a shadow policy yet |\n",
                shadow_pos, pct(shadow_grip).c_str());
  md << buf;
  md << "| supervised deployment | the policy leads only after an operator ACK, through the same watchdog and servo limits; "
     << cl.motion_while_revoked
     << " motion commands while REVOKED | not available: needs a real robot and an operator (card: prohibited) |\n";
  md << "\n## Diagnosis\n\n";
  const double cl_rate = cl.n ? double(cl.successes) / cl.n : 0, rp_rate = rp.n ? double(rp.successes) / rp.n : 0;
  if (cl.n && rp.n) {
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
  std::ofstream(fs::path(dir) / "report.md") << md.str();
}

}  // namespace tether

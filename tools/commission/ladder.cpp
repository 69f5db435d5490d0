#include "tools/commission/ladder.hpp"

#include <algorithm>
#include <chrono>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <stdexcept>

#include "common/data_dir.hpp"
#include "common/process_spawn.hpp"
#include "common/robot/robot_description.hpp"
#include "common/version.hpp"

namespace tether {
namespace fs = std::filesystem;

const char* verdict_name(Verdict v) {
  switch (v) {
    case Verdict::kPass:
      return "PASS";
    case Verdict::kNoGo:
      return "NO-GO";
    case Verdict::kNotRun:
      return "not run";
  }
  return "?";
}

const std::vector<GateInfo>& ladder_gates() {
  static const std::vector<GateInfo> gates = {
      {"device_time", "device and time: a collection, its loss and latency report; stale, repeated and invalid samples refused"},
      {"frames_mapping", "frames and mapping: the calibration rehearsal (known axis, clutch, recenter) and its record"},
      {"ik_limits",
       "IK and limits: the robot's checks (chain, limits, collision geometry, FK, reach, singularity) and planned motion"},
      {"watchdog", "watchdog: the authority drill; frozen, lost and slowed input revoke deterministically"},
      {"gripper_hand", "gripper and hand: stale and lost input while carrying keep the grasp; the gripper command saturates"},
      {"dataset", "dataset: the collection as the card's dataset, its schema and split audited"},
      {"real_free_space",
       "real free space: the model's follower beside the real arm (a stand-in here) on the same commands; divergence within "
       "budget, contract kept"},
      {"policy", "policy: closed-loop evaluation of a checkpoint through the same limits"},
  };
  return gates;
}

namespace {

std::string fixed(double v, int digits) {
  std::ostringstream o;
  o.setf(std::ios::fixed);
  o.precision(digits);
  o << v;
  return o.str();
}

std::string shell_quote(const std::string& s) {
  std::string q = "'";
  for (char c : s) q += c == '\'' ? std::string("'\\''") : std::string(1, c);
  return q + "'";
}

nlohmann::json read_json(const fs::path& p) {
  std::ifstream in(p);
  if (!in) throw std::runtime_error(p.string() + ": missing");
  return nlohmann::json::parse(in);
}

// Why a tool said no: its first FAIL line (a check's or a drill's row), else its last line.
std::string reason_line(const fs::path& log) {
  std::ifstream in(log);
  std::string line, last;
  while (std::getline(in, line)) {
    const auto text = line.find_first_not_of(" \t");
    if (text == std::string::npos) continue;
    if (line.compare(text, 5, "FAIL ") == 0 || (line.size() > 5 && line.compare(line.size() - 5, 5, " FAIL") == 0))
      return line.substr(text);
    last = line;
  }
  return last;
}

// One gate's run: its folder, its commands, what it found.
class Gate {
 public:
  Gate(const LadderOptions& o, GateResult& r, const fs::path& dir, const std::function<void(const std::string&)>& progress)
      : o_(o), r_(r), dir_(dir), progress_(progress) {
    fs::create_directories(dir_);
  }

  // Runs bin/<tool> args (stdout into stdout_file when given, else the gate's log); false with
  // the gate's NO-GO reason set when it exits non-zero.
  // accept_exit_1: the tool's exit 1 is a verdict the gate judges itself from the JSON (a
  // benchmark's unmet target that is not this gate's criterion).
  bool run(const std::string& tool, const std::vector<std::string>& args, const std::string& stdout_file = "",
           bool accept_exit_1 = false) {
    std::vector<std::string> argv{(fs::path(o_.bin_dir) / tool).string()};
    argv.insert(argv.end(), args.begin(), args.end());
    std::string shown;
    for (const auto& a : argv) shown += (shown.empty() ? "" : " ") + shell_quote(a);
    if (!stdout_file.empty()) {
      shown += " > " + shell_quote((dir_ / stdout_file).string());
      argv = {"/bin/sh", "-c", "exec " + shown + " 2>>" + shell_quote((dir_ / "log.txt").string())};
    }
    r_.commands.push_back(shown);
    progress_("  " + r_.name + ": " + tool + " " + (args.empty() ? "" : args.front()) + " ...");
    SpawnOptions so;
    so.log_path = (dir_ / "log.txt").string();
    so.stdin_from_dev_null = true;
    const int rc = wait_exit(spawn_process(argv, so), o_.gate_timeout_s * 1000);
    if (rc == 0 || (accept_exit_1 && rc == 1)) return true;
    const std::string why =
        rc == kTimedOut ? "timed out after " + std::to_string(o_.gate_timeout_s) + " s" : "exited " + std::to_string(rc);
    // A tool that writes its report to stdout says why there; its stderr is the log.
    std::string reason = stdout_file.empty() ? "" : reason_line(dir_ / stdout_file);
    if (reason.rfind("FAIL", 0) != 0) reason = reason_line(dir_ / "log.txt");
    return fail(tool + " " + why + ": " + reason);
  }
  bool fail(const std::string& why) {
    r_.verdict = Verdict::kNoGo;
    r_.summary = why;
    return false;
  }
  void pass(const std::string& summary) {
    r_.verdict = Verdict::kPass;
    r_.summary = summary;
  }
  const fs::path& dir() const { return dir_; }

 private:
  const LadderOptions& o_;
  GateResult& r_;
  fs::path dir_;
  const std::function<void(const std::string&)>& progress_;
};

// Replaces the value of the first line "key = ..." (its comment goes); false when there is none.
bool set_toml_value(std::string& toml, const std::string& key, const std::string& value) {
  size_t at = toml.rfind(key + " = ", 0) == 0 ? 0 : toml.find("\n" + key + " = ");
  if (at == std::string::npos) return false;
  if (toml[at] == '\n') ++at;
  const size_t end = toml.find('\n', at);
  toml.replace(at, (end == std::string::npos ? toml.size() : end) - at, key + " = " + value + "   # set by tether-commission");
  return true;
}

struct Context {
  LadderOptions o;
  fs::path out;
  std::string calibration = "none (the scene default)";
  fs::path episodes;  // the device_time gate's collection, reused by the dataset gate
};

// 1. A lockstep collection of the robot; the latency and loss report on its logs; the drills that
// tell valid from stale, repeated and invalid input.
void gate_device_time(Context& c, Gate& g) {
  const fs::path col = g.dir() / "collection";
  if (!g.run("tether-lockstep", {"--robot", c.o.robot, "--episodes", std::to_string(c.o.episodes), "--seed",
                                 std::to_string(c.o.seed), "--out", col.string()}))
    return;
  const nlohmann::json summary = read_json(col / "summary.json");
  c.episodes = summary.at("episodes_dir").get<std::string>();
  const int successes = summary.at("successes"), run = summary.at("episodes_run");
  if (successes < run)
    return (void)g.fail(std::to_string(run - successes) + " of " + std::to_string(run) + " scripted episodes failed");
  if (!g.run("tether-latency", {c.episodes.string(), "--json"}, "latency.json")) return;
  if (!g.run("tether-latency", {c.episodes.string(), "--png", g.dir().string()}, "latency.txt")) return;
  const nlohmann::json lat = read_json(g.dir() / "latency.json");
  const auto& dev = lat.at("channels").at("TETHER_DEVICE");
  if (lat.at("undecodable").get<int64_t>() > 0)
    return (void)g.fail(std::to_string(lat.at("undecodable").get<int64_t>()) + " undecodable messages");
  if (dev.at("seq_missing").get<int64_t>() > 0)
    return (void)g.fail(std::to_string(dev.at("seq_missing").get<int64_t>()) + " device samples missing (sequence gaps)");
  for (const std::string drill : {"frozen-stamp", "repeated-packets", "nan-sample"})
    if (!g.run("tether-fault", {"run", drill, "--robot", c.o.robot, "--json", (g.dir() / (drill + ".json")).string()})) return;
  const auto& stage = lat.at("stages").at("acquire->state").at("all");
  g.pass(std::to_string(run) + "/" + std::to_string(run) + " episodes, " + std::to_string(dev.at("events").get<int64_t>()) +
         " device samples, 0 missing, 0 undecodable; acquire->state p99 " + fixed(stage.at("p99_us").get<double>() / 1000, 2) +
         " ms (lockstep: simulated clock); stale, repeated and NaN samples revoke (3 drills)");
}

// 2. The calibration rehearsal in lockstep: a record, the known-axis step test.
void gate_frames_mapping(Context& c, Gate& g) {
  const fs::path record = g.dir() / "record.json";
  if (!g.run("tether-calibrate", {"--config", data_path("deploy/calibrate.toml"), "--lockstep", "--robot", c.o.robot, "--out",
                                  record.string(), "--report", g.dir().string()}))
    return;
  const nlohmann::json r = read_json(record);
  c.calibration = "epoch " + std::to_string(r.value("epoch", 0)) + " (" + r.value("device_id", std::string("?")) + ", " +
                  r.value("created_utc", std::string("?")) + ")";
  const nlohmann::json fit = r.value("fit", nlohmann::json::object());
  g.pass("record " + c.calibration + ", fit residual rms " + fixed(fit.value("residual_rms_m", 0.0) * 1000, 2) + " mm (max " +
         fixed(fit.value("residual_max_m", 0.0) * 1000, 2) + ") over " + std::to_string(fit.value("num_samples", 0)) +
         " samples; known-axis step test passed (report.txt, step_response.png)");
}

// 3. The robot's checks, and planned motions executed in lockstep and judged by MuJoCo.
void gate_ik_limits(Context& c, Gate& g) {
  if (!g.run("tether-robot", {"check", c.o.robot, "--json", (g.dir() / "check.json").string()})) return;
  const fs::path planner = g.dir() / "planner.json";
  // Judged on success and contacts; the bench's other targets (planning time, peak acceleration)
  // are reported, not gated.
  if (!g.run("tether-bench-planner",
             {"--robots", c.o.robot, "--pairs", std::to_string(c.o.planner_pairs), "--json", planner.string()}, "", true))
    return;
  const nlohmann::json p = read_json(planner).at("per_arm").at(0);
  const int pairs = p.at("pairs"), executed = p.at("executed"), contacts = p.at("contacts");
  if (executed < pairs)
    return (void)g.fail("planned motion: " + std::to_string(executed) + "/" + std::to_string(pairs) + " executed to the goal");
  if (contacts > 0) return (void)g.fail("planned motion: " + std::to_string(contacts) + " contacts found by MuJoCo");
  const nlohmann::json check = read_json(g.dir() / "check.json");
  std::string reach;
  for (const auto& k : check.at("checks"))
    if (k.at("name") == "reachability")
      reach = k.at("detail").get<std::string>().substr(0, k.at("detail").get<std::string>().find(';'));
  g.pass(std::to_string(check.at("checks").size()) + " robot checks pass (" + reach + "); " + std::to_string(pairs) +
         " planned motions executed, 0 contacts, clearance >= " + fixed(p.at("clearance_min_m").get<double>() * 1000, 1) +
         " mm, peak commanded acceleration " + fixed(p.at("peak_acceleration_rad_s2").get<double>(), 1) + " rad/s2");
}

bool run_drills(Context& c, Gate& g, const std::vector<std::string>& drills, int& checks) {
  for (const auto& drill : drills) {
    const fs::path json = g.dir() / (drill + ".json");
    if (!g.run("tether-fault", {"run", drill, "--robot", c.o.robot, "--json", json.string()})) return false;
    checks += static_cast<int>(read_json(json).at("checks").size());
  }
  return true;
}

// 4. The authority drill and the single-fault drills of lost and slowed input.
void gate_watchdog(Context& c, Gate& g) {
  int checks = 0;
  if (!run_drills(c, g, {"authority-drill", "tracking-lost", "rate-drop"}, checks)) return;
  g.pass("authority-drill, tracking-lost, rate-drop: " + std::to_string(checks) +
         " checks pass (exact transitions, hold output, no motion command while REVOKED, re-arm only by ACK)");
}

// 5. The gripper drill (this stack's arms carry a two-finger gripper; a dexterous hand has its own
// report, tether-hand-report, from deploy/hand.toml).
void gate_gripper_hand(Context& c, Gate& g) {
  int checks = 0;
  if (!run_drills(c, g, {"gripper-drill"}, checks)) return;
  g.pass("gripper-drill: " + std::to_string(checks) +
         " checks pass (stale and lost input while carrying: revoke, hold, opening kept within 0.02; command within [0, 1])");
}

// 6. The collection as the card's dataset (the card's robot set to this one), then the audit with
// the split.
void gate_dataset(Context& c, Gate& g) {
  if (c.episodes.empty()) return (void)g.fail("no collection (the device_time gate did not run)");
  const std::string card_in = c.o.card.empty() ? data_path("deploy/policy/pick-place-bc-adam.toml") : c.o.card;
  std::ifstream in(card_in);
  if (!in) return (void)g.fail(card_in + ": cannot read the card");
  std::stringstream text;
  text << in.rdbuf();
  // The card names its robot, the commissioned one replaces it (absolute: the card moves); its
  // held-out share is scaled to the collection (a third of it): this gate checks the data, the
  // policy gate the checkpoint trained on a full collection.
  std::string card = text.str();
  const std::string robot_abs = fs::is_directory(c.o.robot) ? fs::absolute(c.o.robot).string() : c.o.robot;
  if (!set_toml_value(card, "robot", "\"" + robot_abs + "\""))
    return (void)g.fail(card_in + ": the card names no task.robot line to replace");
  set_toml_value(card, "eval_episodes", std::to_string(std::max(1, c.o.episodes / 3)));
  const fs::path card_out = g.dir() / "card.toml";
  std::ofstream(card_out) << card;
  const fs::path ds = g.dir() / "dataset";
  if (!g.run("tether-dataset", {c.episodes.string(), "--card", card_out.string(), "--out", ds.string()})) return;
  if (!g.run("tether-audit",
             {c.episodes.string(), "--split", (ds / "split.json").string(), "--report", g.dir().string(), "--json"},
             "audit.json"))
    return;
  const nlohmann::json a = read_json(g.dir() / "audit.json");
  if (a.value("has_blockers", true)) return (void)g.fail("the audit found blockers (audit.json, collection_report.md)");
  if (a.value("retained", 0) == 0) return (void)g.fail("the audit retained no episode");
  g.pass("dataset.hdf5 written; audit: " + std::to_string(a.value("retained", 0)) + " of " +
         std::to_string(a.value("attempted", 0)) + " episodes retained, no blockers, split without leakage");
}

// 7. The twin: the model's follower beside the real arm (or its stand-in) on the same commands.
void gate_real_free_space(Context& c, Gate& g, GateResult& r) {
  if (c.o.twin_plant.empty()) {
    r.verdict = Verdict::kNotRun;
    r.summary = "no real arm connected: --twin-plant FILE runs its stand-in (deploy/twin/standin-arm7.toml)";
    return;
  }
  if (!g.run("tether-twin", {"--robot", c.o.robot, "--plant", c.o.twin_plant, "--json", (g.dir() / "twin.json").string()},
             "twin.txt"))
    return;
  const nlohmann::json t = read_json(g.dir() / "twin.json");
  g.pass("divergence within budget (settled TCP " + fixed(t.at("tcp_settled_m").get<double>() * 1000, 2) + " mm, state latency " +
         fixed(t.at("latency_p50_s").get<double>() * 1000, 1) + " ms), follower contract kept (twin.txt)");
}

// 8. Closed-loop evaluation of a checkpoint for this robot.
void gate_policy(Context& c, Gate& g, GateResult& r) {
  if (c.o.checkpoint.empty()) {
    r.verdict = Verdict::kNotRun;
    r.summary = "no --checkpoint for this robot: train one (deploy/policy-cycle --card <a card with task.robot = this robot>)";
    return;
  }
  if (c.o.policy_dataset.empty()) return (void)g.fail("--checkpoint needs --policy-dataset (the dataset it was trained on)");
  if (!g.run("tether-eval", {"--checkpoint", c.o.checkpoint, "--dataset", c.o.policy_dataset, "--out", g.dir().string(),
                             "--baselines", "closed_loop"}))
    return;
  const nlohmann::json rep = read_json(g.dir() / "report.json");
  const auto& cl = rep.at("baselines").at("closed_loop");
  const double low = cl.at("wilson95").at(0), high = cl.at("wilson95").at(1);
  const int64_t revoked = cl.at("motion_commands_while_revoked");
  const std::string figures = std::to_string(cl.at("successes").get<int>()) + "/" + std::to_string(cl.at("attempts").get<int>()) +
                              " closed-loop successes, Wilson 95 % [" + fixed(low, 2) + ", " + fixed(high, 2) + "]";
  if (revoked > 0) return (void)g.fail(figures + "; " + std::to_string(revoked) + " motion commands while REVOKED");
  if (low < c.o.policy_min_success)
    return (void)g.fail(figures + ": the lower bound is under " + fixed(c.o.policy_min_success, 2));
  g.pass(figures + ", 0 motion commands while REVOKED");
}

std::string utc_now() {
  char buf[32];
  const std::time_t now = std::time(nullptr);
  std::strftime(buf, sizeof buf, "%Y-%m-%dT%H:%M:%SZ", std::gmtime(&now));
  return buf;
}

}  // namespace

bool LadderReport::pass() const {
  bool any = false;
  for (const auto& g : gates) {
    if (g.verdict == Verdict::kNoGo) return false;
    any = any || g.verdict == Verdict::kPass;
  }
  return any;
}

nlohmann::json LadderReport::to_json() const {
  nlohmann::json j{{"format", "tether.commission/1"},
                   {"robot", robot},
                   {"robot_name", robot_name},
                   {"software", software},
                   {"calibration", calibration},
                   {"started_utc", started_utc},
                   {"pass", pass()},
                   {"gates", nlohmann::json::array()}};
  for (const auto& g : gates)
    j["gates"].push_back({{"gate", g.name},
                          {"title", g.title},
                          {"verdict", verdict_name(g.verdict)},
                          {"artifact", g.artifact},
                          {"summary", g.summary},
                          {"wall_s", g.wall_s},
                          {"commands", g.commands}});
  return j;
}

std::string LadderReport::markdown() const {
  std::ostringstream m;
  m << "# Commissioning checkpoint: " << robot_name << "\n\n"
    << "| | |\n|---|---|\n| robot | `" << robot << "` |\n| software | `" << software << "` |\n| calibration | " << calibration
    << " |\n| started | " << started_utc << " |\n| verdict | **" << (pass() ? "PASS" : "NO-GO") << "** |\n\n"
    << "| # | gate | verdict | PASS artifact or NO-GO reason | wall |\n|---|---|---|---|---|\n";
  int k = 1;
  for (const auto& g : gates) {
    std::string text = g.summary;
    for (auto& ch : text)
      if (ch == '|' || ch == '\n') ch = ch == '|' ? '/' : ' ';
    m << "| " << k++ << " | " << g.name << " | " << verdict_name(g.verdict) << " | "
      << (g.verdict == Verdict::kPass ? "[`" + g.artifact + "/`](" + g.artifact + "/): " : "") << text << " | "
      << fixed(g.wall_s, 0) << " s |\n";
  }
  m << "\nEach gate's folder holds its artifacts and `log.txt`; `checkpoint.json` has the commands each gate ran.\n";
  return m.str();
}

LadderReport run_ladder(const LadderOptions& options, const std::function<void(const std::string&)>& progress) {
  Context c;
  c.o = options;
  if (c.o.bin_dir.empty()) c.o.bin_dir = executable_dir();
  c.out = c.o.out;
  fs::create_directories(c.out);
  for (const auto& name : c.o.only) {
    bool known = false;
    for (const auto& g : ladder_gates()) known = known || g.name == name;
    if (!known) throw std::runtime_error("--only: no gate '" + name + "'");
  }
  LadderReport rep;
  rep.robot = c.o.robot;
  rep.robot_name = robot_files(c.o.robot).name;
  rep.software = software_version();
  rep.started_utc = utc_now();
  bool stopped = false;
  int k = 1;
  for (const auto& info : ladder_gates()) {
    GateResult r;
    r.name = info.name;
    r.title = info.title;
    r.artifact = std::to_string(k++) + "-" + info.name;
    const bool selected = c.o.only.empty() || std::find(c.o.only.begin(), c.o.only.end(), info.name) != c.o.only.end();
    if (stopped || !selected) {
      r.summary = stopped ? "not reached: the ladder stopped at the first NO-GO" : "not selected (--only)";
      rep.gates.push_back(r);
      continue;
    }
    progress("gate " + r.artifact + ": " + info.title);
    const auto t0 = std::chrono::steady_clock::now();
    fs::remove_all(c.out / r.artifact);  // a gate's folder holds this run's artifacts only
    Gate g(c.o, r, c.out / r.artifact, progress);
    try {
      if (info.name == "device_time") gate_device_time(c, g);
      if (info.name == "frames_mapping") gate_frames_mapping(c, g);
      if (info.name == "ik_limits") gate_ik_limits(c, g);
      if (info.name == "watchdog") gate_watchdog(c, g);
      if (info.name == "gripper_hand") gate_gripper_hand(c, g);
      if (info.name == "dataset") gate_dataset(c, g);
      if (info.name == "real_free_space") gate_real_free_space(c, g, r);
      if (info.name == "policy") gate_policy(c, g, r);
    } catch (const std::exception& e) {
      g.fail(std::string("the gate's artifacts do not read: ") + e.what());
    }
    r.wall_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    progress("gate " + r.artifact + ": " + verdict_name(r.verdict) + " (" + fixed(r.wall_s, 0) + " s): " + r.summary);
    stopped = r.verdict == Verdict::kNoGo;
    rep.gates.push_back(r);
  }
  rep.calibration = c.calibration;
  std::ofstream(c.out / "checkpoint.json") << rep.to_json().dump(2) << "\n";
  std::ofstream(c.out / "checkpoint.md") << rep.markdown();
  return rep;
}

}  // namespace tether

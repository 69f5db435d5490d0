#pragma once
// tether-commission's acceptance ladder: gates run in order, each by the project's own tools as
// child processes (the same binaries a person would run), each writing its PASS artifacts into its
// own folder; the first NO-GO stops the ladder. The checkpoint table (gate, verdict, artifact or
// reason, software version, calibration id, robot) is written as Markdown and JSON.
#include <functional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

namespace tether {

struct LadderOptions {
  std::string robot = "arm7";  // a shipped arm or a robot folder
  std::string out = "commission-out";
  std::string bin_dir;  // the tether-* binaries ("" = this binary's folder)
  int episodes = 6;     // collection for the device/time and dataset gates
  int64_t seed = 1;
  int planner_pairs = 10;           // ik_limits: planned motions executed in lockstep
  std::string card;                 // dataset gate: the policy card ("" = <data>/deploy/policy/pick-place-bc-adam.toml)
  std::string checkpoint;           // policy gate: a checkpoint for this robot ("" = the gate is not run)
  std::string policy_dataset;       // policy gate: the checkpoint's dataset folder (its held-out seeds)
  double policy_min_success = 0.5;  // policy gate: Wilson 95 % lower bound of the closed-loop rate
  std::string twin_plant;           // real_free_space: the stand-in's differences ("" = no real arm: not run)
  std::vector<std::string> only;    // run only these gates (names), in ladder order
  int gate_timeout_s = 900;         // per command
};

enum class Verdict { kPass, kNoGo, kNotRun };
const char* verdict_name(Verdict v);

struct GateResult {
  std::string name, title;
  Verdict verdict = Verdict::kNotRun;
  std::string artifact;  // the gate's folder (its PASS artifacts) relative to out
  std::string summary;   // what it measured (PASS) or why not (NO-GO, not run)
  double wall_s = 0;
  std::vector<std::string> commands;  // as run, for a person to repeat
};

struct LadderReport {
  std::string robot, robot_name, software, calibration, started_utc;
  std::vector<GateResult> gates;
  bool pass() const;  // every gate that ran passed and none is NO-GO
  nlohmann::json to_json() const;
  std::string markdown() const;
};

// The gates, in ladder order, with what each proves (for --help and the README).
struct GateInfo {
  std::string name, title;
};
const std::vector<GateInfo>& ladder_gates();

// Runs the ladder; progress lines go to progress (one per command and per verdict).
LadderReport run_ladder(const LadderOptions& options, const std::function<void(const std::string&)>& progress);

}  // namespace tether

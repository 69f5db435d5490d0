#pragma once
// tether-eval: a predeclared plan on the held-out seeds, run in lockstep through the same
// authority, watchdog and servo limits as teleoperation. Per seed, three baselines:
//   replay       the recorded demonstration's targets at the card's control rate, re-timed from
//                the first ACTIVE grant, in the same reset: how far open-loop actions carry in
//                this simulator (a low figure says the task needs feedback, not a better model);
//   shadow       the policy predicting beside that replay without authority (TETHER_POLICY_SHADOW):
//                its open-loop action error against the recorded actions;
//   closed_loop  the policy leading, after an operator ACK, until the success predicate holds or
//                the card's timeout.
// The supervising operator is scripted: one ACK to grant, at most max_rearm_acks more after a
// revoke (each counted as an intervention).
#include <functional>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "services/policy/experiment_card.hpp"
#include "tools/eval/eval_stats.hpp"

namespace tether {

struct PlannedSeed {
  std::string episode_id, log_file, condition, recorded_outcome;
  int64_t seed = 0;
};

struct EvalPlan {
  std::string checkpoint, model_hash, data_hash, split_hash, card_hash, code_version;
  std::string success_predicate;
  double timeout_s = 30;
  int attempts_per_seed = 1;
  int max_rearm_acks = 2;
  std::vector<std::string> baselines = {"replay", "shadow", "closed_loop"};
  std::vector<PlannedSeed> seeds;
  std::string split = "eval";  // which split the seeds come from
  nlohmann::json to_json() const;
  static EvalPlan from_json(const nlohmann::json& j);
};

// The plan for a checkpoint and the dataset it was trained on: the split's eval episodes (all of
// them, or the first `limit` when limit > 0). Refuses a checkpoint whose data hash is not the
// dataset's, or a split where an eval seed also appears in train/valid.
// split = "valid" plans on the validation episodes instead: closed-loop model selection that
// leaves the eval seeds untouched (their demonstrations were not trained on either).
EvalPlan make_plan(const std::string& checkpoint_dir, const std::string& dataset_dir, int limit,
                   const std::string& split = "eval");

struct AttemptResult {
  std::string mode, episode_id, condition, category;
  std::string recorded_outcome;  // the demonstration's own outcome ("success", "failure": a labelled scripted failure)
  int64_t seed = 0;
  int attempt = 0;
  bool success = false;
  double duration_s = 0, time_to_success_s = -1;
  double max_cube_displacement_m = 0;  // [m] farthest the cube got from its start in this attempt
  int revokes = 0, interventions = 0;
  bool aborted = false;
  int64_t commands = 0, motion_commands = 0, motion_commands_while_revoked = 0;
  std::map<std::string, int64_t> limit_events;  // commands with each LIMIT_* bit set (filled at the end)
  std::vector<double> obs_to_command_ms;        // observation stamp -> servo command, sim clock
};

struct ShadowResult {
  std::string episode_id;
  int64_t seed = 0;
  int64_t predictions = 0;
  double position_rmse_mm = 0, rotation_rmse_deg = 0, gripper_agreement = 0;
};

struct EvalResult {
  EvalPlan plan;
  std::vector<AttemptResult> attempts;  // replay and closed_loop
  std::vector<ShadowResult> shadow;
  std::vector<double> inference_us;  // wall-clock time of one model call on recorded inputs
  // Offline rung: the model on the eval episodes' recorded engaged frames against their actions.
  int64_t offline_frames = 0;
  double offline_position_rmse_mm = 0, offline_rotation_rmse_deg = 0, offline_gripper_agreement = 0;
  double wall_s = 0;
};

// log_dir: record every attempt with tether-logger there (LOG/replay/..., LOG/closed_loop/...); "" = none.
EvalResult run_evaluation(const EvalPlan& plan, const std::function<void(const std::string&)>& progress,
                          const std::string& log_dir = "");

// DIR/report.md, DIR/report.json, DIR/success_by_placement.png.
void write_eval_report(const EvalResult& r, const std::string& dir);

}  // namespace tether

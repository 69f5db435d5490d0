#pragma once
// tether-dataset: episode logs -> splits -> normalization -> robomimic-compatible HDF5.
//
// Splits are by episode and by placement condition (the start-region cell of the cube), never by
// frame. Per condition, in an order fixed by the card's split seed:
//   eval      the first ceil(eval_episodes / conditions) usable episodes, whatever their outcome
//             (choosing by outcome would bias the held-out seeds). They are NOT written to the
//             HDF5: tether-train cannot see them, tether-eval reads only their seeds and logs.
//   valid     valid_fraction of the remaining demonstrations (outcome per card.train_on)
//   train     the rest of the demonstrations
//   failures  remaining labelled failures: kept on disk and listed, never trained on
//   excluded  audit blockers/exclusions, another calibration epoch, a start outside the region
// The split file (split.json) is the audit's format: {"train": [ids], "valid": [...], ...}.
//
// HDF5 (robomimic's layout): data/demo_N/{obs/<field>, actions, rewards, dones}, data attributes
// total and env_args (JSON), demo attribute num_samples, mask/train and mask/valid. `actions` is
// the mapped target relative to the TCP, normalized into [-1, 1] (normalization.json
// "hdf5_actions"). Tether adds data/demo_N/{engaged, timestamps, actions_raw,
// actions_target_step(_raw), step_valid} and demo attributes episode_id, seed, condition.
#include <functional>
#include <map>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "services/policy/experiment_card.hpp"
#include "services/policy/policy_model.hpp"
#include "tools/audit/audit.hpp"
#include "tools/dataset/episode_frames.hpp"

namespace tether {

struct EpisodeEntry {
  std::string id, file, outcome, failure_reason, condition, split, excluded_reason;
  int64_t seed = -1;
  int frames = 0, engaged_frames = 0;
};

struct DatasetBuild {
  std::vector<EpisodeEntry> entries;
  std::map<std::string, std::vector<std::string>> splits;  // split -> episode ids
  Normalization norm;                                      // inputs + the card's action (what tether-train and the policy use)
  Normalization hdf5_actions;                              // the robomimic `actions` (tcp_delta) statistics
  Normalization step_actions;                              // actions_target_step statistics
  int num_joints = 0;
  std::string hdf5_path, split_path, normalization_path, manifest_path, data_hash;
  int64_t train_samples = 0, valid_samples = 0;
  nlohmann::json manifest() const;
};

// Pure: assigns e.split for every entry (excluded_reason already set where it applies).
void assign_splits(std::vector<EpisodeEntry>& entries, const ExperimentCard& card);

// Statistics over the trained-on frames (trains_on) of the given episodes: z-score of the stacked
// input, 99.5th percentile of |action| per dimension (gripper: offset 0.5, scale 0.5), for the
// action kind given ("target_step", "tcp_delta", or "target_ahead": over every chunk position).
Normalization compute_normalization(const std::vector<const RecordedEpisode*>& episodes, const ExperimentCard& card,
                                    const std::string& action);

// The card's gripper_lookahead_s in frames at its control rate.
size_t gripper_ahead_frames(const ExperimentCard& card);

// Stacked inputs of frame k of an episode (the oldest frame repeats at the start, as in the policy).
std::vector<double> frame_input(const RecordedEpisode& ep, size_t k, const ExperimentCard& card);

// The whole build into out_dir: dataset.hdf5, split.json, normalization.json, dataset.json.
// progress(line) gets a line per episode. Throws std::runtime_error on a folder without episodes
// or with audit blockers in every episode.
DatasetBuild build_dataset(const std::string& episodes_dir, const std::string& out_dir, const ExperimentCard& card,
                           const AuditRules& rules, const std::function<void(const std::string&)>& progress);

// Reads back what build_dataset wrote, for tether-train: per demo, inputs (stacked, raw) and
// normalized actions of the engaged frames, grouped by mask.
struct TrainingSet {
  std::vector<std::vector<double>> inputs, actions;  // rows
  std::vector<std::string> demo;                     // which demo each row came from
};
std::map<std::string, TrainingSet> read_training_sets(const std::string& hdf5_path, const ExperimentCard& card, int num_joints);

}  // namespace tether

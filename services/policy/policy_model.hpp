#pragma once
// A policy checkpoint: a folder with checkpoint.json (the experiment card, input fields and
// horizon, normalization, hashes, training history) and the network file it names. Two backends
// read the same layout:
//   "opencv_ann_mlp"  the project's own checkpoints (tether-train, OpenCV ml::ANN_MLP .yml)
//   "onnx"            bring your own policy: an ONNX model run with OpenCV's dnn module; input
//                     float32 [1, input_dim] of normalized features, output [1, 7] normalized action.
// Normalization: input (x - mean) / std; action a = offset + scale * y with y clamped to [-1, 1].
#include <memory>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "services/policy/experiment_card.hpp"
#include "services/policy/observation.hpp"

namespace tether {

struct Normalization {
  std::vector<double> input_mean, input_std;        // per stacked input value
  std::vector<double> action_offset, action_scale;  // 7 each
  std::vector<double> normalize_input(const std::vector<double>& x) const;
  std::vector<double> normalize_action(const Action& a) const;  // into [-1, 1] (clamped)
  Action denormalize_action(std::vector<double> y) const;       // clamps y to [-1, 1] first
  nlohmann::json to_json() const;
  static Normalization from_json(const nlohmann::json& j);
};

struct CheckpointInfo {
  std::string backend = "opencv_ann_mlp";  // or "onnx"
  std::string model_file;                  // relative to the checkpoint folder
  // A deep ensemble's further networks (card model.members > 1, backend "mlp" only), relative
  // like model_file, which is member 0.
  std::vector<std::string> member_files;
  ExperimentCard card;
  std::vector<std::string> input_fields;  // = card.observations
  int input_horizon = 1;
  int num_joints = 7;
  int input_dim = 0;
  Normalization norm;
  nlohmann::json extra;  // hashes, history, chosen epoch (written by tether-train)
};

// Stacks the newest `horizon` observations (newest first; the oldest repeats when there are
// fewer) into one input vector.
std::vector<double> stacked_input(const std::vector<const Observation*>& newest_first, const std::vector<std::string>& fields,
                                  int horizon);

class PolicyModel {
 public:
  virtual ~PolicyModel() = default;
  // Loads DIR/checkpoint.json (or a checkpoint.json path). Throws std::runtime_error with the
  // reason (missing file, wrong backend, input size that does not match the fields).
  static std::unique_ptr<PolicyModel> load(const std::string& checkpoint);
  const CheckpointInfo& info() const { return info_; }
  // Raw stacked input -> action (normalization both ways, output clamped). A chunking model's
  // first action.
  Action act(const std::vector<double>& raw_input) const;
  // Raw stacked input -> the next chunk_steps() actions.
  std::vector<Action> act_chunk(const std::vector<double>& raw_input) const;
  int chunk_steps() const { return std::max(1, info_.card.chunk_steps); }
  // The network alone: normalized input -> normalized output.
  virtual std::vector<double> forward(const std::vector<double>& normalized_input) const = 0;

 protected:
  CheckpointInfo info_;
};

CheckpointInfo read_checkpoint_info(const std::string& checkpoint_json);
void write_checkpoint_info(const CheckpointInfo& info, const std::string& checkpoint_json);

// FNV-1a 64 of a file's bytes as 16 hex digits: a content id for data and model files.
std::string file_hash(const std::string& path);
// The content id of a checkpoint's networks: model_file's file_hash, or for a deep ensemble the
// FNV-1a 64 of every member's file_hash in order. `dir` is the checkpoint's folder.
std::string model_hash(const CheckpointInfo& info, const std::string& dir);

}  // namespace tether

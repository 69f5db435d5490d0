#pragma once
// tether-train: behavior cloning of the card's MLP on tether-dataset's HDF5 with OpenCV's
// ml::ANN_MLP (backprop, symmetric sigmoid; OpenCV is already a dependency). Inputs are
// z-scored with the dataset's statistics, targets are the HDF5's normalized actions in [-1, 1].
// Every `epochs_per_validation` epochs it measures train and validation MSE and keeps the
// network with the lowest validation MSE: validation picks the checkpoint, never the eval seeds
// (which are not in the HDF5 at all).
#include <functional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "services/policy/experiment_card.hpp"

namespace tether {

struct TrainOptions {
  std::string dataset_dir;  // tether-dataset's output (dataset.hdf5, normalization.json, dataset.json)
  std::string out_dir;      // the checkpoint folder
  std::string card_path;    // copied into the checkpoint with its hash
  ExperimentCard card;
  int max_train_rows_for_loss = 5000;  // train MSE on a fixed subsample (speed)
};

struct EpochStats {
  int epoch;
  double train_mse, valid_mse, seconds;
  int member = 0;  // which network of a deep ensemble (model.members); -1 = their mean
};

struct TrainResult {
  std::vector<EpochStats> history;
  int best_epoch = 0;                                // member 0's
  double best_valid_mse = 0;                         // a deep ensemble's: of the members' mean output
  nlohmann::json members = nlohmann::json::array();  // per member: seed, file, best epoch and MSE
  int64_t train_rows = 0, valid_rows = 0;
  std::string checkpoint_json;
  // The last train.keep_last_checkpoints validated epochs as checkpoints of their own, oldest first.
  std::vector<std::string> last_checkpoint_jsons;
  std::vector<int> last_epochs;  // their epochs (filled by the learner, written after the main checkpoint)
};

TrainResult train_policy(const TrainOptions& o, const std::function<void(const EpochStats&, bool best)>& progress);

}  // namespace tether

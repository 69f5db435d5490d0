#pragma once
// The LibTorch learner behind train.method = "adam": an MLP (ReLU hidden layers, dropout, linear
// output) trained by minibatch AdamW on MSE, deterministic for a seed (single-threaded; several
// may train at once on their own threads when dropout is 0, the only use of torch's global
// generator after the initial weights). The
// interface has no torch types, so torch/torch.h stays in torch_mlp.cpp alone (the 2-core build).
#include <cstdint>
#include <functional>
#include <string>
#include <utility>
#include <vector>

#include "services/policy/mlp_weights.hpp"

namespace tether {

struct TorchMlpSpec {
  std::vector<int> hidden = {256, 256};
  MlpActivation activation = MlpActivation::kTanh;  // of the hidden layers
  double learning_rate = 1e-3;                      // AdamW
  // "constant", or "cosine": from learning_rate down to learning_rate * final_lr_fraction over
  // the epochs (half a cosine), so the last epochs move little and agree with each other.
  std::string lr_schedule = "constant";
  double final_lr_fraction = 0.01;
  double weight_decay = 1e-4;  // AdamW's decoupled decay
  double dropout = 0.0;        // after each hidden ReLU, training only
  int batch_size = 256;
  int epochs = 100;
  int epochs_per_validation = 1;
  uint64_t seed = 1;
  int max_rows_for_train_loss = 5000;  // the train MSE is measured on this many rows (speed)
  int keep_last = 0;                   // validated epochs kept at the end (TorchMlpResult::tail)
};

// Row-major samples: rows x width.
struct Rows {
  std::vector<float> values;
  int width = 0;
  size_t rows() const { return width ? values.size() / static_cast<size_t>(width) : 0; }
};

struct TorchEpoch {
  int epoch = 0;
  double train_mse = 0, valid_mse = 0, seconds = 0;
};

struct TorchMlpResult {
  MlpWeights best;  // the weights at the lowest validation MSE
  MlpWeights last;  // the weights after the last epoch
  // The weights of the last spec.keep_last validated epochs, oldest first, with their epoch.
  std::vector<std::pair<int, MlpWeights>> tail;
  int best_epoch = 0;
  double best_valid_mse = 0;
  std::vector<TorchEpoch> history;
};

// The learning rate of an epoch (1-based) under the spec's schedule.
double learning_rate_at(const TorchMlpSpec& spec, int epoch);

TorchMlpResult train_torch_mlp(const Rows& x, const Rows& y, const Rows& x_valid, const Rows& y_valid, const TorchMlpSpec& spec,
                               const std::function<void(const TorchEpoch&, bool best)>& progress);

// "LibTorch 1.13.1, 1 thread" and what BLAS it runs on, for the checkpoint and the README.
std::string torch_library_description();

}  // namespace tether

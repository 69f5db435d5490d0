#pragma once
// The exported form of a LibTorch-trained MLP (tether-train, train.method = "adam"): its layers'
// weights in a small binary file the policy runs with Eigen, so tether-policy and tether-eval
// need no LibTorch (torch/torch.h stays in tools/train/torch_mlp.cpp). Hidden layers are ReLU or
// tanh, the output layer is linear (normalized actions; the policy clamps to [-1, 1]).
// File: "TETHER-MLP-1\n", int32 hidden activation (0 relu, 1 tanh), int32 layer count, then per layer int32 rows (out), int32
// cols (in), rows*cols float32 weights (row-major, out x in), rows float32 biases; little-endian.
#include <Eigen/Core>

#include <cstdint>

#include <string>
#include <vector>

namespace tether {

struct MlpLayer {
  Eigen::MatrixXf weight;  // out x in
  Eigen::VectorXf bias;    // out
};

enum class MlpActivation : int32_t { kRelu = 0, kTanh = 1 };
// "relu" or "tanh" (the card's model.activation); throws std::invalid_argument for anything else.
MlpActivation mlp_activation_from_name(const std::string& name);

struct MlpWeights {
  MlpActivation activation = MlpActivation::kRelu;  // of the hidden layers
  std::vector<MlpLayer> layers;
  int input_dim() const { return layers.empty() ? 0 : static_cast<int>(layers.front().weight.cols()); }
  int output_dim() const { return layers.empty() ? 0 : static_cast<int>(layers.back().weight.rows()); }
  // Throws std::runtime_error naming the problem (layer sizes that do not chain, a non-finite value).
  void check(const std::string& what) const;
  Eigen::VectorXf forward(const Eigen::VectorXf& x) const;
  void save(const std::string& path) const;
  // Throws std::runtime_error with a one-line reason: missing, truncated, wrong magic, sizes that
  // do not chain, NaN or Inf weights, trailing bytes.
  static MlpWeights load(const std::string& path);
};

}  // namespace tether

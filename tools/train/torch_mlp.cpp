#include "tools/train/torch_mlp.hpp"

#include <torch/torch.h>

#include <dlfcn.h>

#include <chrono>
#include <fstream>
#include <limits>
#include <mutex>
#include <numeric>
#include <stdexcept>

#include "common/random.hpp"

namespace tether {

namespace {

torch::Tensor to_tensor(const Rows& r) {
  return torch::from_blob(const_cast<float*>(r.values.data()), {static_cast<int64_t>(r.rows()), r.width}, torch::kFloat32)
      .clone();
}

struct MlpNet : torch::nn::Module {
  MlpNet(int in, const std::vector<int>& hidden, int out, double dropout, MlpActivation act) : activation(act) {
    int width = in;
    for (size_t i = 0; i < hidden.size(); ++i) {
      layers.push_back(register_module("hidden" + std::to_string(i), torch::nn::Linear(width, hidden[i])));
      width = hidden[i];
    }
    layers.push_back(register_module("out", torch::nn::Linear(width, out)));
    drop = register_module("dropout", torch::nn::Dropout(dropout));
  }
  torch::Tensor forward(torch::Tensor x) {
    for (size_t i = 0; i + 1 < layers.size(); ++i)
      x = drop(activation == MlpActivation::kTanh ? torch::tanh(layers[i](x)) : torch::relu(layers[i](x)));
    return layers.back()(x);
  }
  std::vector<torch::nn::Linear> layers;
  torch::nn::Dropout drop{nullptr};
  MlpActivation activation;
};

// OpenBLAS (the libblas.so.3 deploy/packages.txt installs) starts a thread per core for every
// sgemm; on a shared 2-core host those threads fight the rest of the machine (an epoch measured
// 0.4 s alone and 3-10 s beside a build). One thread, when the loaded BLAS is OpenBLAS.
void single_threaded_blas() {
  using SetThreads = void (*)(int);
  if (auto set = reinterpret_cast<SetThreads>(dlsym(RTLD_DEFAULT, "openblas_set_num_threads"))) set(1);
}

MlpWeights export_weights(MlpNet& net) {
  torch::NoGradGuard no_grad;
  MlpWeights w;
  w.activation = net.activation;
  for (auto& l : net.layers) {
    const torch::Tensor W = l->weight.contiguous(), b = l->bias.contiguous();
    MlpLayer out;
    out.weight = Eigen::Map<const Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>>(W.data_ptr<float>(),
                                                                                                         W.size(0), W.size(1));
    out.bias = Eigen::Map<const Eigen::VectorXf>(b.data_ptr<float>(), b.size(0));
    w.layers.push_back(std::move(out));
  }
  return w;
}

double mse(MlpNet& net, const torch::Tensor& x, const torch::Tensor& y) {
  if (x.size(0) == 0) return 0;
  torch::NoGradGuard no_grad;
  net.eval();
  const double v = torch::mse_loss(net.forward(x), y).item<double>();
  net.train();
  return v;
}

}  // namespace

double learning_rate_at(const TorchMlpSpec& spec, int epoch) {
  if (spec.lr_schedule != "cosine" || spec.epochs <= 1) return spec.learning_rate;
  const double progress = static_cast<double>(epoch - 1) / (spec.epochs - 1);  // 0 at the first epoch, 1 at the last
  const double f = spec.final_lr_fraction + (1 - spec.final_lr_fraction) * 0.5 * (1 + std::cos(M_PI * progress));
  return spec.learning_rate * f;
}

TorchMlpResult train_torch_mlp(const Rows& x, const Rows& y, const Rows& x_valid, const Rows& y_valid, const TorchMlpSpec& spec,
                               const std::function<void(const TorchEpoch&, bool)>& progress) {
  if (x.rows() == 0 || x.rows() != y.rows()) throw std::runtime_error("train_torch_mlp: no rows, or inputs and targets differ");
  if (x_valid.rows() != y_valid.rows()) throw std::runtime_error("train_torch_mlp: validation inputs and targets differ");
  if (spec.batch_size < 1 || spec.epochs < 1) throw std::runtime_error("train_torch_mlp: batch_size and epochs must be >= 1");
  // Deterministic for the seed: one thread (intra-op parallel reductions change the sums' order).
  // (OpenMP's thread count is per thread: every caller's thread sets it.)
  torch::set_num_threads(1);
  single_threaded_blas();
  // The initial weights come from torch's global generator: seeding and drawing them is one step
  // even when several members train at once on their own threads (tools/train/train.cpp).
  static std::mutex init_mutex;
  std::unique_lock<std::mutex> init_lock(init_mutex);
  torch::manual_seed(spec.seed);
  MlpNet net(x.width, spec.hidden, y.width, spec.dropout, spec.activation);
  init_lock.unlock();
  torch::optim::AdamW opt(net.parameters(), torch::optim::AdamWOptions(spec.learning_rate).weight_decay(spec.weight_decay));
  const torch::Tensor X = to_tensor(x), Y = to_tensor(y), XV = to_tensor(x_valid), YV = to_tensor(y_valid);
  const int64_t n = X.size(0), sub = std::min<int64_t>(n, spec.max_rows_for_train_loss);
  std::vector<int64_t> order(static_cast<size_t>(n));
  std::iota(order.begin(), order.end(), 0);
  uint64_t rng = spec.seed ^ 0x7e7e7e7eull;
  for (size_t i = order.size(); i > 1; --i) std::swap(order[i - 1], order[splitmix64(rng) % i]);
  // The train MSE is measured on a fixed random subsample (the rows come in demo order).
  const torch::Tensor sub_idx = torch::from_blob(order.data(), {sub}, torch::kInt64).clone();
  const torch::Tensor XS = X.index_select(0, sub_idx), YS = Y.index_select(0, sub_idx);

  TorchMlpResult r;
  r.best_valid_mse = std::numeric_limits<double>::infinity();
  net.train();
  for (int epoch = 1; epoch <= spec.epochs; ++epoch) {
    const auto t0 = std::chrono::steady_clock::now();
    for (auto& group : opt.param_groups())
      static_cast<torch::optim::AdamWOptions&>(group.options()).lr(learning_rate_at(spec, epoch));
    for (size_t i = order.size(); i > 1; --i) std::swap(order[i - 1], order[splitmix64(rng) % i]);
    const torch::Tensor perm = torch::from_blob(order.data(), {n}, torch::kInt64);
    for (int64_t at = 0; at < n; at += spec.batch_size) {
      const torch::Tensor idx = perm.slice(0, at, std::min<int64_t>(at + spec.batch_size, n));
      opt.zero_grad();
      torch::Tensor loss = torch::mse_loss(net.forward(X.index_select(0, idx)), Y.index_select(0, idx));
      loss.backward();
      opt.step();
    }
    if (epoch % spec.epochs_per_validation != 0 && epoch != spec.epochs) continue;
    TorchEpoch e{epoch, mse(net, XS, YS), mse(net, XV, YV),
                 std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count()};
    if (!std::isfinite(e.train_mse))
      throw std::runtime_error("training diverged at epoch " + std::to_string(epoch) + " (NaN loss)");
    const bool best = e.valid_mse < r.best_valid_mse;
    if (best) {
      r.best_valid_mse = e.valid_mse;
      r.best_epoch = epoch;
      r.best = export_weights(net);
    }
    r.history.push_back(e);
    if (spec.keep_last > 0) {
      r.tail.emplace_back(epoch, export_weights(net));
      if (static_cast<int>(r.tail.size()) > spec.keep_last) r.tail.erase(r.tail.begin());
    }
    if (progress) progress(e, best);
  }
  r.last = export_weights(net);
  return r;
}

std::string torch_library_description() {
  // Which BLAS this process really loaded (the libblas.so.3 alternative), not which one should be.
  std::string blas = "no BLAS library mapped";
  std::ifstream maps("/proc/self/maps");
  for (std::string line; std::getline(maps, line);)
    if (line.find("libblas") != std::string::npos || line.find("libopenblas") != std::string::npos) {
      blas = line.substr(line.find('/'));
      break;
    }
  return "LibTorch " TORCH_VERSION ", " + std::to_string(torch::get_num_threads()) + " thread(s), BLAS " + blas;
}

}  // namespace tether

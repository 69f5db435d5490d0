#include "services/policy/mlp_weights.hpp"

#include <cstdint>
#include <cstring>
#include <fstream>
#include <iterator>
#include <stdexcept>

namespace tether {

namespace {

constexpr char kMagic[] = "TETHER-MLP-1\n";
constexpr size_t kMagicSize = sizeof(kMagic) - 1;
constexpr int32_t kMaxWidth = 1 << 16;

struct Reader {
  const std::vector<char>& bytes;
  const std::string& path;
  size_t at = 0;
  void take(void* out, size_t n) {
    if (at + n > bytes.size())
      throw std::runtime_error(path + ": truncated MLP file (" + std::to_string(bytes.size()) + " bytes)");
    std::memcpy(out, bytes.data() + at, n);
    at += n;
  }
  int32_t int32() {
    int32_t v;
    take(&v, sizeof v);
    return v;
  }
};

}  // namespace

MlpActivation mlp_activation_from_name(const std::string& name) {
  if (name == "relu") return MlpActivation::kRelu;
  if (name == "tanh") return MlpActivation::kTanh;
  throw std::invalid_argument("activation '" + name + "' (relu, tanh)");
}

void MlpWeights::check(const std::string& what) const {
  if (layers.empty()) throw std::runtime_error(what + ": an MLP with no layers");
  for (size_t i = 0; i < layers.size(); ++i) {
    const MlpLayer& l = layers[i];
    if (l.bias.size() != l.weight.rows())
      throw std::runtime_error(what + ": layer " + std::to_string(i) + " has " + std::to_string(l.weight.rows()) +
                               " outputs but " + std::to_string(l.bias.size()) + " biases");
    if (i > 0 && l.weight.cols() != layers[i - 1].weight.rows())
      throw std::runtime_error(what + ": layer " + std::to_string(i) + " takes " + std::to_string(l.weight.cols()) +
                               " inputs, the layer before gives " + std::to_string(layers[i - 1].weight.rows()));
    if (!l.weight.allFinite() || !l.bias.allFinite())
      throw std::runtime_error(what + ": layer " + std::to_string(i) + " has a NaN or infinite weight");
  }
}

Eigen::VectorXf MlpWeights::forward(const Eigen::VectorXf& x) const {
  Eigen::VectorXf h = x;
  for (size_t i = 0; i < layers.size(); ++i) {
    h = layers[i].weight * h + layers[i].bias;
    if (i + 1 == layers.size()) break;  // the output layer is linear
    if (activation == MlpActivation::kTanh)
      h = h.array().tanh().matrix();
    else
      h = h.cwiseMax(0.0f);
  }
  return h;
}

void MlpWeights::save(const std::string& path) const {
  check(path);
  std::ofstream f(path, std::ios::binary | std::ios::trunc);
  if (!f) throw std::runtime_error(path + ": cannot write");
  f.write(kMagic, static_cast<std::streamsize>(kMagicSize));
  const int32_t act = static_cast<int32_t>(activation);
  f.write(reinterpret_cast<const char*>(&act), sizeof act);
  const int32_t n = static_cast<int32_t>(layers.size());
  f.write(reinterpret_cast<const char*>(&n), sizeof n);
  for (const auto& l : layers) {
    const int32_t rows = static_cast<int32_t>(l.weight.rows()), cols = static_cast<int32_t>(l.weight.cols());
    f.write(reinterpret_cast<const char*>(&rows), sizeof rows);
    f.write(reinterpret_cast<const char*>(&cols), sizeof cols);
    // Row-major on disk whatever Eigen's storage order.
    const Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor> w = l.weight;
    f.write(reinterpret_cast<const char*>(w.data()), static_cast<std::streamsize>(sizeof(float) * w.size()));
    f.write(reinterpret_cast<const char*>(l.bias.data()), static_cast<std::streamsize>(sizeof(float) * l.bias.size()));
  }
  if (!f.flush()) throw std::runtime_error(path + ": write failed");
}

MlpWeights MlpWeights::load(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  if (!f) throw std::runtime_error(path + ": cannot read the MLP file");
  const std::vector<char> bytes((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
  if (bytes.size() < kMagicSize || std::memcmp(bytes.data(), kMagic, kMagicSize) != 0)
    throw std::runtime_error(path + ": not a Tether MLP file (no TETHER-MLP-1 header)");
  Reader r{bytes, path, kMagicSize};
  MlpWeights m;
  const int32_t act = r.int32();
  if (act != static_cast<int32_t>(MlpActivation::kRelu) && act != static_cast<int32_t>(MlpActivation::kTanh))
    throw std::runtime_error(path + ": unknown activation code " + std::to_string(act) + " (0 relu, 1 tanh)");
  m.activation = static_cast<MlpActivation>(act);
  const int32_t n = r.int32();
  if (n < 1 || n > 64) throw std::runtime_error(path + ": " + std::to_string(n) + " layers is not a plausible MLP");
  for (int32_t i = 0; i < n; ++i) {
    const int32_t rows = r.int32(), cols = r.int32();
    if (rows < 1 || cols < 1 || rows > kMaxWidth || cols > kMaxWidth)
      throw std::runtime_error(path + ": layer " + std::to_string(i) + " is " + std::to_string(rows) + "x" +
                               std::to_string(cols));
    Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor> w(rows, cols);
    r.take(w.data(), sizeof(float) * static_cast<size_t>(w.size()));
    MlpLayer l;
    l.weight = w;
    l.bias.resize(rows);
    r.take(l.bias.data(), sizeof(float) * static_cast<size_t>(rows));
    m.layers.push_back(std::move(l));
  }
  if (r.at != bytes.size())
    throw std::runtime_error(path + ": " + std::to_string(bytes.size() - r.at) + " trailing bytes after the last layer");
  m.check(path);
  return m;
}

}  // namespace tether

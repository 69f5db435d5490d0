#include "services/policy/policy_model.hpp"

#include <opencv2/dnn.hpp>
#include <opencv2/ml.hpp>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <stdexcept>

#include "services/policy/mlp_weights.hpp"

namespace tether {

std::vector<double> Normalization::normalize_input(const std::vector<double>& x) const {
  if (x.size() != input_mean.size())
    throw std::invalid_argument("input has " + std::to_string(x.size()) + " values, the normalization " +
                                std::to_string(input_mean.size()));
  std::vector<double> y(x.size());
  for (size_t i = 0; i < x.size(); ++i) y[i] = (x[i] - input_mean[i]) / input_std[i];
  return y;
}

std::vector<double> Normalization::normalize_action(const Action& a) const {
  const auto v = a.to_vector();
  std::vector<double> y(kActionWidth);
  for (int i = 0; i < kActionWidth; ++i) y[i] = std::clamp((v[i] - action_offset[i]) / action_scale[i], -1.0, 1.0);
  return y;
}

Action Normalization::denormalize_action(std::vector<double> y) const {
  if (y.size() != kActionWidth) throw std::invalid_argument("the model gave " + std::to_string(y.size()) + " outputs, not 7");
  for (int i = 0; i < kActionWidth; ++i) y[i] = action_offset[i] + action_scale[i] * std::clamp(y[i], -1.0, 1.0);
  return Action::from_vector(y);
}

nlohmann::json Normalization::to_json() const {
  return {{"input_mean", input_mean}, {"input_std", input_std}, {"action_offset", action_offset}, {"action_scale", action_scale}};
}

Normalization Normalization::from_json(const nlohmann::json& j) {
  Normalization n;
  n.input_mean = j.at("input_mean").get<std::vector<double>>();
  n.input_std = j.at("input_std").get<std::vector<double>>();
  n.action_offset = j.at("action_offset").get<std::vector<double>>();
  n.action_scale = j.at("action_scale").get<std::vector<double>>();
  if (n.input_mean.size() != n.input_std.size() || n.action_offset.size() != kActionWidth ||
      n.action_scale.size() != kActionWidth)
    throw std::runtime_error("normalization sizes do not match (input mean/std, 7 action offsets/scales)");
  for (double s : n.input_std)
    if (!(s > 0)) throw std::runtime_error("normalization has a non-positive input std");
  for (double s : n.action_scale)
    if (!(s > 0)) throw std::runtime_error("normalization has a non-positive action scale");
  return n;
}

std::vector<double> stacked_input(const std::vector<const Observation*>& newest_first, const std::vector<std::string>& fields,
                                  int horizon) {
  if (newest_first.empty()) throw std::invalid_argument("no observation to stack");
  std::vector<double> out;
  for (int h = 0; h < horizon; ++h) {
    const Observation& o = *newest_first[std::min<size_t>(h, newest_first.size() - 1)];
    const auto v = feature_vector(o, fields);
    out.insert(out.end(), v.begin(), v.end());
  }
  return out;
}

CheckpointInfo read_checkpoint_info(const std::string& path) {
  std::ifstream f(path);
  if (!f) throw std::runtime_error(path + ": cannot read the checkpoint");
  const auto j = nlohmann::json::parse(f, nullptr, false);
  if (j.is_discarded()) throw std::runtime_error(path + ": not JSON");
  try {
    CheckpointInfo c;
    c.backend = j.at("backend");
    if (c.backend != "opencv_ann_mlp" && c.backend != "onnx" && c.backend != "mlp")
      throw std::runtime_error("unknown backend '" + c.backend + "' (opencv_ann_mlp, mlp, onnx)");
    c.model_file = j.at("model_file");
    c.member_files = j.value("member_files", std::vector<std::string>{});
    c.card = ExperimentCard::from_json(j.at("card"));
    c.input_fields = j.at("input_fields").get<std::vector<std::string>>();
    c.input_horizon = j.at("input_horizon");
    c.num_joints = j.at("num_joints");
    c.input_dim = j.at("input_dim");
    c.norm = Normalization::from_json(j.at("normalization"));
    c.extra = j.value("extra", nlohmann::json::object());
    if (static_cast<int>(c.member_files.size()) + 1 != c.card.members)
      throw std::runtime_error("the card's model.members is " + std::to_string(c.card.members) + " but the checkpoint names " +
                               std::to_string(c.member_files.size() + 1) + " network file(s)");
    if (c.card.members > 1 && c.backend != "mlp")
      throw std::runtime_error("model.members > 1 (a deep ensemble) needs the \"mlp\" backend, not '" + c.backend + "'");
    int per_frame = 0;
    for (const auto& name : c.input_fields) per_frame += field_width(name, c.num_joints);
    if (per_frame * c.input_horizon != c.input_dim || static_cast<int>(c.norm.input_mean.size()) != c.input_dim)
      throw std::runtime_error("input_dim " + std::to_string(c.input_dim) + " does not match the fields x horizon (" +
                               std::to_string(per_frame * c.input_horizon) + ") or the normalization");
    return c;
  } catch (const nlohmann::json::exception& e) {
    throw std::runtime_error(path + ": " + e.what());
  } catch (const std::invalid_argument& e) {
    throw std::runtime_error(path + ": " + e.what());
  }
}

void write_checkpoint_info(const CheckpointInfo& c, const std::string& path) {
  nlohmann::json j = {{"format", "tether-policy-checkpoint-v1"},
                      {"backend", c.backend},
                      {"model_file", c.model_file},
                      {"card", c.card.to_json()},
                      {"input_fields", c.input_fields},
                      {"input_horizon", c.input_horizon},
                      {"num_joints", c.num_joints},
                      {"input_dim", c.input_dim},
                      {"normalization", c.norm.to_json()},
                      {"action_names", std::vector<std::string>(kActionNames, kActionNames + kActionWidth)},
                      {"extra", c.extra}};
  if (!c.member_files.empty()) j["member_files"] = c.member_files;
  std::ofstream(path) << j.dump(2) << "\n";
}

namespace {

// FNV-1a 64: the one content hash behind file_hash and model_hash.
constexpr uint64_t kFnvOffset = 1469598103934665603ull;
uint64_t fnv1a(uint64_t h, const char* data, size_t n) {
  for (size_t i = 0; i < n; ++i) {
    h ^= static_cast<unsigned char>(data[i]);
    h *= 1099511628211ull;
  }
  return h;
}

std::string hex16(uint64_t h) {
  char out[17];
  std::snprintf(out, sizeof out, "%016llx", static_cast<unsigned long long>(h));
  return out;
}

}  // namespace

std::string file_hash(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  if (!f) throw std::runtime_error(path + ": cannot read to hash");
  uint64_t h = kFnvOffset;
  char buf[1 << 16];
  while (f.read(buf, sizeof buf) || f.gcount() > 0) h = fnv1a(h, buf, static_cast<size_t>(f.gcount()));
  return hex16(h);
}

std::string model_hash(const CheckpointInfo& info, const std::string& dir) {
  const std::string first = file_hash((std::filesystem::path(dir) / info.model_file).string());
  if (info.member_files.empty()) return first;
  uint64_t h = fnv1a(kFnvOffset, first.data(), first.size());
  for (const auto& f : info.member_files) {
    const std::string member = file_hash((std::filesystem::path(dir) / f).string());
    h = fnv1a(h, member.data(), member.size());
  }
  return hex16(h);
}

Action PolicyModel::act(const std::vector<double>& raw_input) const {
  return act_chunk(raw_input).front();
}

std::vector<Action> PolicyModel::act_chunk(const std::vector<double>& raw_input) const {
  const std::vector<double> y = forward(info_.norm.normalize_input(raw_input));
  const size_t k = static_cast<size_t>(chunk_steps());
  if (y.size() != k * kActionWidth)
    throw std::runtime_error("the model gave " + std::to_string(y.size()) + " outputs, not " + std::to_string(k * kActionWidth));
  std::vector<Action> out;
  for (size_t j = 0; j < k; ++j)
    out.push_back(
        info_.norm.denormalize_action(std::vector<double>(y.begin() + j * kActionWidth, y.begin() + (j + 1) * kActionWidth)));
  return out;
}

namespace {

class AnnMlpModel final : public PolicyModel {
 public:
  AnnMlpModel(CheckpointInfo info, const std::string& file) {
    info_ = std::move(info);
    mlp_ = cv::ml::ANN_MLP::load(file);
    if (mlp_.empty() || !mlp_->isTrained()) throw std::runtime_error(file + ": not a trained OpenCV ANN_MLP");
    const cv::Mat sizes = mlp_->getLayerSizes();
    if (sizes.at<int>(0) != info_.input_dim || sizes.at<int>(static_cast<int>(sizes.total()) - 1) != kActionWidth)
      throw std::runtime_error(file + ": layer sizes do not match the checkpoint (input " + std::to_string(info_.input_dim) +
                               ", 7 out)");
  }
  std::vector<double> forward(const std::vector<double>& x) const override {
    cv::Mat in(1, static_cast<int>(x.size()), CV_32F), out;
    for (size_t i = 0; i < x.size(); ++i) in.at<float>(0, static_cast<int>(i)) = static_cast<float>(x[i]);
    mlp_->predict(in, out);
    std::vector<double> y(kActionWidth);
    for (int i = 0; i < kActionWidth; ++i) y[i] = out.at<float>(0, i);
    return y;
  }

 private:
  cv::Ptr<cv::ml::ANN_MLP> mlp_;
};

// tether-train's LibTorch MLP in its exported form (services/policy/mlp_weights.hpp), run with
// Eigen; a deep ensemble (model.members > 1) is several such networks whose outputs are averaged.
class MlpModel final : public PolicyModel {
 public:
  MlpModel(CheckpointInfo info, const std::vector<std::string>& files) {
    info_ = std::move(info);
    const int outputs = kActionWidth * chunk_steps();
    for (const auto& file : files) {
      members_.push_back(MlpWeights::load(file));
      const MlpWeights& w = members_.back();
      if (w.activation != mlp_activation_from_name(info_.card.activation))
        throw std::runtime_error(file + ": the network's activation is not the card's model.activation (" +
                                 info_.card.activation + ")");
      if (w.input_dim() != info_.input_dim || w.output_dim() != outputs)
        throw std::runtime_error(file + ": the network takes " + std::to_string(w.input_dim()) + " inputs and gives " +
                                 std::to_string(w.output_dim()) + " outputs; the checkpoint's card needs " +
                                 std::to_string(info_.input_dim) + " and " + std::to_string(outputs));
    }
  }
  std::vector<double> forward(const std::vector<double>& x) const override {
    Eigen::VectorXf in(static_cast<Eigen::Index>(x.size()));
    for (size_t i = 0; i < x.size(); ++i) in[static_cast<Eigen::Index>(i)] = static_cast<float>(x[i]);
    Eigen::VectorXf out = members_.front().forward(in);
    for (size_t m = 1; m < members_.size(); ++m) out += members_[m].forward(in);
    out /= static_cast<float>(members_.size());
    return std::vector<double>(out.data(), out.data() + out.size());
  }

 private:
  std::vector<MlpWeights> members_;
};

class OnnxModel final : public PolicyModel {
 public:
  OnnxModel(CheckpointInfo info, const std::string& file) {
    info_ = std::move(info);
    try {
      net_ = cv::dnn::readNetFromONNX(file);
    } catch (const cv::Exception& e) {
      throw std::runtime_error(file + ": OpenCV dnn cannot read it: " + e.what());
    }
    if (net_.empty()) throw std::runtime_error(file + ": empty ONNX network");
    net_.setPreferableBackend(cv::dnn::DNN_BACKEND_OPENCV);
    net_.setPreferableTarget(cv::dnn::DNN_TARGET_CPU);
  }
  std::vector<double> forward(const std::vector<double>& x) const override {
    cv::Mat in(1, static_cast<int>(x.size()), CV_32F);
    for (size_t i = 0; i < x.size(); ++i) in.at<float>(0, static_cast<int>(i)) = static_cast<float>(x[i]);
    net_.setInput(in);
    const cv::Mat out = net_.forward();
    if (out.total() != kActionWidth)
      throw std::runtime_error("ONNX model gave " + std::to_string(out.total()) + " outputs, not 7");
    const cv::Mat flat = out.reshape(1, 1);
    std::vector<double> y(kActionWidth);
    for (int i = 0; i < kActionWidth; ++i) y[i] = flat.at<float>(0, i);
    return y;
  }

 private:
  mutable cv::dnn::Net net_;  // forward() is not const in OpenCV
};

}  // namespace

std::unique_ptr<PolicyModel> PolicyModel::load(const std::string& checkpoint) {
  std::filesystem::path p(checkpoint);
  if (std::filesystem::is_directory(p)) p /= "checkpoint.json";
  CheckpointInfo info = read_checkpoint_info(p.string());
  std::vector<std::string> files = {(p.parent_path() / info.model_file).string()};
  for (const auto& f : info.member_files) files.push_back((p.parent_path() / f).string());
  for (const auto& f : files)
    if (!std::filesystem::exists(f)) throw std::runtime_error(f + ": model file named by the checkpoint is missing");
  const std::string& file = files.front();
  if (info.backend == "onnx") return std::make_unique<OnnxModel>(std::move(info), file);
  if (info.backend == "mlp") return std::make_unique<MlpModel>(std::move(info), files);
  return std::make_unique<AnnMlpModel>(std::move(info), file);
}

}  // namespace tether

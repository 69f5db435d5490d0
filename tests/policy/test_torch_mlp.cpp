// The LibTorch learner and its exported form: AdamW learns a known function, the same seed gives
// the same bytes, the exported weights compute what the trained network computes, and a
// damaged, truncated, NaN or mis-sized MLP file is refused with a reason.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <thread>

#include "common/random.hpp"
#include "services/policy/mlp_weights.hpp"
#include "services/policy/policy_model.hpp"
#include "tools/train/torch_mlp.hpp"

namespace tether {
namespace {

namespace fs = std::filesystem;

// y = (sin(x0) + x1 * x2, x0 - 0.5 * x2) on x in [-1, 1]^3.
void make_rows(size_t n, uint64_t seed, Rows& x, Rows& y) {
  x.width = 3;
  y.width = 2;
  uint64_t rng = seed;
  for (size_t i = 0; i < n; ++i) {
    float v[3];
    for (float& a : v) a = static_cast<float>(static_cast<double>(splitmix64(rng) % 20001) / 10000.0 - 1.0);
    x.values.insert(x.values.end(), v, v + 3);
    y.values.push_back(std::sin(v[0]) + v[1] * v[2]);
    y.values.push_back(v[0] - 0.5f * v[2]);
  }
}

TorchMlpSpec small_spec() {
  TorchMlpSpec s;
  s.hidden = {32, 32};
  s.learning_rate = 3e-3;
  s.weight_decay = 1e-4;
  s.batch_size = 64;
  s.epochs = 25;
  s.seed = 5;
  return s;
}

std::string bytes_of(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(f), {});
}

fs::path temp_dir(const std::string& name) {
  const fs::path d = fs::temp_directory_path() / ("tether-mlp-" + name + "-" + std::to_string(::getpid()));
  fs::create_directories(d);
  return d;
}

class TorchMlpByActivation : public ::testing::TestWithParam<MlpActivation> {};

TEST_P(TorchMlpByActivation, AdamWLearnsAKnownFunctionAndTheExportComputesTheSame) {
  Rows x, y, xv, yv;
  make_rows(4000, 1, x, y);
  make_rows(500, 2, xv, yv);
  double variance = 0;
  for (float v : yv.values) variance += v * v;
  variance /= static_cast<double>(yv.values.size());
  TorchMlpSpec spec = small_spec();
  spec.activation = GetParam();
  const TorchMlpResult r = train_torch_mlp(x, y, xv, yv, spec, nullptr);
  EXPECT_EQ(r.best.activation, GetParam());
  ASSERT_EQ(r.history.size(), 25u);
  EXPECT_LT(r.best_valid_mse, 0.02 * variance) << "the network did not learn the function";
  EXPECT_LT(r.history.back().train_mse, r.history.front().train_mse / 3);
  // The exported weights (what tether-policy runs with Eigen) give the validation MSE it reported.
  const MlpWeights& w = r.best;
  ASSERT_EQ(w.input_dim(), 3);
  ASSERT_EQ(w.output_dim(), 2);
  double sq = 0;
  for (size_t i = 0; i < xv.rows(); ++i) {
    const Eigen::VectorXf out = w.forward(Eigen::Map<const Eigen::VectorXf>(&xv.values[3 * i], 3));
    for (int k = 0; k < 2; ++k) sq += std::pow(out[k] - yv.values[2 * i + k], 2);
  }
  EXPECT_NEAR(sq / static_cast<double>(yv.values.size()), r.best_valid_mse, 1e-5 + 1e-3 * r.best_valid_mse);
}

INSTANTIATE_TEST_SUITE_P(Activations, TorchMlpByActivation, ::testing::Values(MlpActivation::kRelu, MlpActivation::kTanh));

TEST(TorchMlp, TheSameSeedGivesTheSameBytesAndAnotherSeedDoesNot) {
  Rows x, y, xv, yv;
  make_rows(1000, 3, x, y);
  make_rows(200, 4, xv, yv);
  TorchMlpSpec s = small_spec();
  s.epochs = 4;
  s.dropout = 0.2;  // dropout masks come from torch's generator: seeded too
  const fs::path d = temp_dir("seed");
  train_torch_mlp(x, y, xv, yv, s, nullptr).best.save((d / "a.bin").string());
  train_torch_mlp(x, y, xv, yv, s, nullptr).best.save((d / "b.bin").string());
  s.seed = 6;
  train_torch_mlp(x, y, xv, yv, s, nullptr).best.save((d / "c.bin").string());
  EXPECT_EQ(bytes_of((d / "a.bin").string()), bytes_of((d / "b.bin").string()));
  EXPECT_NE(bytes_of((d / "a.bin").string()), bytes_of((d / "c.bin").string()));
  // Saved and loaded: the same numbers.
  const MlpWeights a = MlpWeights::load((d / "a.bin").string());
  a.save((d / "a2.bin").string());
  EXPECT_EQ(bytes_of((d / "a.bin").string()), bytes_of((d / "a2.bin").string()));
  fs::remove_all(d);
}

TEST(MlpWeightsFile, DamagedFilesAreRefusedWithAReason) {
  MlpWeights w;
  w.layers.push_back({Eigen::MatrixXf::Constant(4, 3, 0.5f), Eigen::VectorXf::Zero(4)});
  w.layers.push_back({Eigen::MatrixXf::Constant(2, 4, -0.25f), Eigen::VectorXf::Ones(2)});
  const fs::path d = temp_dir("bad");
  const std::string good = (d / "good.bin").string();
  w.save(good);
  const std::string bytes = bytes_of(good);
  auto write = [&](const std::string& name, const std::string& content) {
    const std::string p = (d / name).string();
    std::ofstream(p, std::ios::binary) << content;
    return p;
  };
  auto refusal = [](const std::string& path) {
    try {
      MlpWeights::load(path);
    } catch (const std::runtime_error& e) {
      return std::string(e.what());
    }
    return std::string("accepted");
  };
  EXPECT_NE(refusal(write("truncated.bin", bytes.substr(0, bytes.size() - 3))).find("truncated"), std::string::npos);
  EXPECT_NE(refusal(write("trailing.bin", bytes + "xx")).find("trailing"), std::string::npos);
  EXPECT_NE(refusal(write("magic.bin", "PK" + bytes.substr(2))).find("not a Tether MLP"), std::string::npos);
  std::string nan = bytes;
  const float q = std::nanf("");
  std::memcpy(&nan[13 + 4 + 4 + 8], &q, sizeof q);  // the first weight of the first layer
  EXPECT_NE(refusal(write("nan.bin", nan)).find("NaN"), std::string::npos);
  EXPECT_NE(refusal((d / "missing.bin").string()).find("cannot read"), std::string::npos);
  std::string act = bytes;
  act[13] = 7;  // an activation code that does not exist
  EXPECT_NE(refusal(write("activation.bin", act)).find("unknown activation"), std::string::npos);
  // Layers that do not chain cannot even be saved.
  MlpWeights broken = w;
  broken.layers[1].weight = Eigen::MatrixXf::Zero(2, 5);
  EXPECT_THROW(broken.save((d / "broken.bin").string()), std::runtime_error);
  fs::remove_all(d);
}

// A checkpoint whose network does not fit its card's inputs is refused when it loads, naming both.
TEST(MlpWeightsFile, ACheckpointWhoseNetworkDoesNotFitItsCardIsRefused) {
  const fs::path d = temp_dir("fit");
  CheckpointInfo info;
  info.backend = "mlp";
  info.model_file = "mlp.bin";
  info.input_fields = info.card.observations;
  info.input_dim = 14;  // the default card's observations: tcp_pos 3, rot6d 6, gripper 1, cube 3, yaw 1
  info.norm.input_mean.assign(14, 0.0);
  info.norm.input_std.assign(14, 1.0);
  info.norm.action_offset.assign(kActionWidth, 0.0);
  info.norm.action_scale.assign(kActionWidth, 1.0);
  write_checkpoint_info(info, (d / "checkpoint.json").string());
  MlpActivation act = MlpActivation::kTanh;  // the card's default model.activation
  auto net = [&](int in) {
    MlpWeights w;
    w.activation = act;
    w.layers.push_back({Eigen::MatrixXf::Constant(8, in, 0.1f), Eigen::VectorXf::Zero(8)});
    w.layers.push_back({Eigen::MatrixXf::Constant(kActionWidth, 8, 0.1f), Eigen::VectorXf::Zero(kActionWidth)});
    w.save((d / "mlp.bin").string());
  };
  net(14);
  EXPECT_EQ(PolicyModel::load(d.string())->forward(std::vector<double>(14, 0.0)).size(), static_cast<size_t>(kActionWidth));
  net(3);  // another card's network in this checkpoint
  try {
    PolicyModel::load(d.string());
    ADD_FAILURE() << "a network with 3 inputs loaded for a card with 14";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("takes 3 inputs"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("needs 14"), std::string::npos) << e.what();
  }
  act = MlpActivation::kRelu;  // the right sizes, another activation than the card's
  net(14);
  try {
    PolicyModel::load(d.string());
    ADD_FAILURE() << "a relu network loaded for a tanh card";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("activation"), std::string::npos) << e.what();
  }
  fs::remove_all(d);
}

// model.members > 1: the checkpoint names every member's file, the policy runs their mean, and a
// checkpoint whose files do not match its card's member count (or one whose member is missing)
// is refused naming the problem.
TEST(MlpWeightsFile, ADeepEnsembleRunsItsMembersMeanAndRefusesAMissingMember) {
  const fs::path d = temp_dir("members");
  CheckpointInfo info;
  info.backend = "mlp";
  info.model_file = "mlp.bin";
  info.member_files = {"mlp-member-1.bin"};
  info.card.members = 2;
  info.input_fields = info.card.observations;
  info.input_dim = 14;
  info.norm.input_mean.assign(14, 0.0);
  info.norm.input_std.assign(14, 1.0);
  info.norm.action_offset.assign(kActionWidth, 0.0);
  info.norm.action_scale.assign(kActionWidth, 1.0);
  write_checkpoint_info(info, (d / "checkpoint.json").string());
  auto net = [&](float weight, float bias, const std::string& file) {
    MlpWeights w;
    w.activation = MlpActivation::kTanh;
    w.layers.push_back({Eigen::MatrixXf::Constant(8, 14, weight), Eigen::VectorXf::Zero(8)});
    w.layers.push_back({Eigen::MatrixXf::Constant(kActionWidth, 8, 0.1f), Eigen::VectorXf::Constant(kActionWidth, bias)});
    w.save((d / file).string());
    return w;
  };
  const MlpWeights a = net(0.05f, 0.2f, "mlp.bin"), b = net(-0.03f, -0.1f, "mlp-member-1.bin");
  std::vector<double> x(14);
  for (size_t i = 0; i < x.size(); ++i) x[i] = 0.1 * static_cast<double>(i) - 0.5;
  Eigen::VectorXf in(14);
  for (int i = 0; i < 14; ++i) in[i] = static_cast<float>(x[static_cast<size_t>(i)]);
  const Eigen::VectorXf want = (a.forward(in) + b.forward(in)) / 2;
  const auto model = PolicyModel::load(d.string());
  const std::vector<double> got = model->forward(x);
  ASSERT_EQ(got.size(), static_cast<size_t>(kActionWidth));
  for (int k = 0; k < kActionWidth; ++k) {
    EXPECT_NEAR(got[static_cast<size_t>(k)], want[k], 1e-6) << "output " << k;
    EXPECT_GT(std::abs(got[static_cast<size_t>(k)] - a.forward(in)[k]), 0.05) << "member 0 alone, not the mean";
  }
  // The hash covers every member: another member 1 is another model.
  const std::string hash = model_hash(info, d.string());
  EXPECT_NE(hash, file_hash((d / "mlp.bin").string()));
  net(-0.03f, -0.2f, "mlp-member-1.bin");
  EXPECT_NE(model_hash(info, d.string()), hash);

  auto refusal = [&] {
    try {
      PolicyModel::load(d.string());
    } catch (const std::runtime_error& e) {
      return std::string(e.what());
    }
    return std::string("accepted");
  };
  fs::remove(d / "mlp-member-1.bin");
  EXPECT_NE(refusal().find("mlp-member-1.bin: model file named by the checkpoint is missing"), std::string::npos) << refusal();
  net(-0.03f, -0.1f, "mlp-member-1.bin");
  info.card.members = 3;  // the card says three, the checkpoint names two
  write_checkpoint_info(info, (d / "checkpoint.json").string());
  EXPECT_NE(refusal().find("model.members is 3 but the checkpoint names 2"), std::string::npos) << refusal();
  info.card.members = 2;
  info.backend = "onnx";  // only the project's own MLPs form ensembles
  write_checkpoint_info(info, (d / "checkpoint.json").string());
  EXPECT_NE(refusal().find("needs the \"mlp\" backend"), std::string::npos) << refusal();
  fs::remove_all(d);
}

// Members of a deep ensemble train side by side on their own threads (tools/train/train.cpp):
// each must be the same bytes as when it trains alone, whatever the other thread does.
TEST(TorchMlp, MembersTrainedSideBySideAreTheBytesOfEachTrainedAlone) {
  Rows x, y, xv, yv;
  make_rows(1500, 7, x, y);
  make_rows(200, 8, xv, yv);
  TorchMlpSpec s5 = small_spec(), s6 = small_spec();
  s5.epochs = s6.epochs = 5;
  s6.seed = 6;
  const fs::path d = temp_dir("side");
  train_torch_mlp(x, y, xv, yv, s5, nullptr).best.save((d / "alone5.bin").string());
  train_torch_mlp(x, y, xv, yv, s6, nullptr).best.save((d / "alone6.bin").string());
  TorchMlpResult r5, r6;
  std::thread t([&] { r6 = train_torch_mlp(x, y, xv, yv, s6, nullptr); });
  r5 = train_torch_mlp(x, y, xv, yv, s5, nullptr);
  t.join();
  r5.best.save((d / "side5.bin").string());
  r6.best.save((d / "side6.bin").string());
  EXPECT_EQ(bytes_of((d / "alone5.bin").string()), bytes_of((d / "side5.bin").string()));
  EXPECT_EQ(bytes_of((d / "alone6.bin").string()), bytes_of((d / "side6.bin").string()));
  EXPECT_NE(bytes_of((d / "side5.bin").string()), bytes_of((d / "side6.bin").string()));
  fs::remove_all(d);
}

}  // namespace
}  // namespace tether

// train.lr_schedule = "cosine": half a cosine from the card's rate at the first epoch to
// rate x final_lr_fraction at the last, never rising; "constant" stays at the rate.
TEST(TorchMlp, TheCosineScheduleFallsFromTheRateToItsFractionAndConstantStays) {
  tether::TorchMlpSpec spec;
  spec.learning_rate = 1e-3;
  spec.epochs = 101;
  EXPECT_EQ(tether::learning_rate_at(spec, 1), 1e-3);
  EXPECT_EQ(tether::learning_rate_at(spec, 101), 1e-3);
  spec.lr_schedule = "cosine";
  spec.final_lr_fraction = 0.01;
  EXPECT_NEAR(tether::learning_rate_at(spec, 1), 1e-3, 1e-15);
  EXPECT_NEAR(tether::learning_rate_at(spec, 51), 1e-3 * (0.01 + 0.99 * 0.5), 1e-15);
  EXPECT_NEAR(tether::learning_rate_at(spec, 101), 1e-5, 1e-15);
  for (int e = 2; e <= 101; ++e)
    EXPECT_LE(tether::learning_rate_at(spec, e), tether::learning_rate_at(spec, e - 1)) << "epoch " << e;
}

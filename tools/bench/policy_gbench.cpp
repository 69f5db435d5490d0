// tether-bench-policy: the cost of one policy step on this machine, with Google Benchmark:
// the network alone for both backends on the same architecture (the ONNX fixture's 14-32-32-7
// through OpenCV dnn, and an OpenCV ml::ANN_MLP of the same sizes), the shipped card's size
// (14-128-128-7, ANN_MLP), and a whole PolicyCore::tick (features, normalization, network,
// limits, messages) beside them. Standard Google Benchmark flags apply.
#include <benchmark/benchmark.h>

#include <opencv2/ml.hpp>

#include <filesystem>
#include <memory>

#include "common/frames.hpp"
#include "services/policy/policy.hpp"

namespace {

using namespace tether;
const std::string kFixture = std::string(TETHER_SOURCE_DIR) + "/tests/fixtures/policy";

// An ANN_MLP checkpoint with random weights and the fixture's inputs, in a temporary folder.
std::string mlp_checkpoint(const std::vector<int>& hidden) {
  std::string tag = "tether-bench-policy";
  for (int h : hidden) {
    tag += '-';  // (GCC 12's -Wrestrict misfires on "-" + std::to_string(h))
    tag += std::to_string(h);
  }
  const auto dir = std::filesystem::temp_directory_path() / tag;
  std::filesystem::create_directories(dir);
  CheckpointInfo info = read_checkpoint_info(kFixture + "/checkpoint.json");
  info.backend = "opencv_ann_mlp";
  info.model_file = "model.yml.gz";
  auto mlp = cv::ml::ANN_MLP::create();
  std::vector<int> layers = {info.input_dim};
  layers.insert(layers.end(), hidden.begin(), hidden.end());
  layers.push_back(kActionWidth);
  mlp->setLayerSizes(layers);
  mlp->setActivationFunction(cv::ml::ANN_MLP::SIGMOID_SYM, 0, 0);
  mlp->setTermCriteria(cv::TermCriteria(cv::TermCriteria::MAX_ITER, 1, 0));
  cv::Mat x(64, info.input_dim, CV_32F), y(64, kActionWidth, CV_32F);
  cv::randu(x, -1, 1);
  cv::randu(y, -1, 1);
  mlp->train(cv::ml::TrainData::create(x, cv::ml::ROW_SAMPLE, y));
  mlp->save((dir / info.model_file).string());
  write_checkpoint_info(info, (dir / "checkpoint.json").string());
  return dir.string();
}

PolicyModel& model(const std::string& which) {
  static std::map<std::string, std::unique_ptr<PolicyModel>> models;
  auto& m = models[which];
  if (!m)
    m = PolicyModel::load(which == "onnx" ? kFixture : which == "mlp32" ? mlp_checkpoint({32, 32}) : mlp_checkpoint({128, 128}));
  return *m;
}

void forward(benchmark::State& state, const std::string& which) {
  PolicyModel& m = model(which);
  std::vector<double> x(m.info().input_dim, 0.1);
  for (auto _ : state) benchmark::DoNotOptimize(m.forward(x));
}

void tick(benchmark::State& state, const std::string& which) {
  PolicyModel& m = model(which);
  PolicyCore core(m, PolicyConfig{});
  follower_state_t s{};
  s.num_joints = 7;
  s.joint_names.assign(7, "j");
  s.position.assign(7, 0.1);
  s.velocity.assign(7, 0);
  s.effort.assign(7, 0);
  s.gripper_opening = 1;
  Eigen::Isometry3d tcp(Eigen::AngleAxisd(M_PI, Eigen::Vector3d::UnitX()));
  tcp.translation() = Eigen::Vector3d(0.5, 0, 0.2);
  s.tcp_pose = to_pose(tcp);
  task_state_t t{};
  t.object_pose = to_pose(Eigen::Isometry3d(Eigen::Translation3d(0.5, 0.1, 0.02)));
  t.goal_pose = identity_pose();
  authority_t a{};
  a.state = authority_t::STATE_ACTIVE;
  core.on_authority(a);
  Micros now = 1'000'000;
  for (auto _ : state) {
    s.trace.utime_state = now;
    t.trace.utime_state = now;
    core.on_state(s);
    core.on_task(t);
    benchmark::DoNotOptimize(core.tick(now));
    now += 50'000;
  }
}

}  // namespace

BENCHMARK_CAPTURE(forward, onnx_dnn_14_32_32_7, std::string("onnx"));
BENCHMARK_CAPTURE(forward, ann_mlp_14_32_32_7, std::string("mlp32"));
BENCHMARK_CAPTURE(forward, ann_mlp_14_128_128_7_shipped, std::string("mlp128"));
BENCHMARK_CAPTURE(tick, policy_tick_ann_mlp_128_128, std::string("mlp128"));
BENCHMARK_CAPTURE(tick, policy_tick_onnx_32_32, std::string("onnx"));
BENCHMARK_MAIN();

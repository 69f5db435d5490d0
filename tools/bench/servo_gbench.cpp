// tether-bench-servo-cycle: one servo cycle (differential IK + every limit + collision over every
// checked pair) for both shipped arms, with Google Benchmark, beside a bare KDL
// ChainIkSolverVel_wdls solve of the same arm in the same run. The servo tracks a 5 cm circle so
// every limit is evaluated. The collision checker alone (every pair by FCL, and bounded as the
// servo asks it) is measured beside it, with how many pairs each call sent to FCL. Standard
// Google Benchmark flags apply (--benchmark_format=json, --benchmark_out=FILE,
// --benchmark_repetitions=N).
#include <benchmark/benchmark.h>

#include <cmath>
#include <map>
#include <memory>
#include <set>

#include <kdl/chainiksolvervel_wdls.hpp>
#include <mujoco/mujoco.h>

#include "common/frames.hpp"
#include "services/servo/servo.hpp"
#include "sim/follower/follower.hpp"
#include "sim/follower/scene_obstacles.hpp"
#include "common/data_dir.hpp"

namespace {

using namespace tether;

struct Arm {
  RobotDescription desc;
  std::unique_ptr<RobotModel> model;
  std::unique_ptr<CollisionChecker> checker;
  Eigen::VectorXd home;
};

Arm& arm(const std::string& name) {
  static std::map<std::string, std::unique_ptr<Arm>> arms;
  auto& a = arms[name];
  if (a) return *a;
  a = std::make_unique<Arm>();
  a->desc = RobotDescription::load(tether::robot_files(name).config);
  a->model = std::make_unique<RobotModel>(RobotModel::load_urdf_file(a->desc.urdf, {a->desc.base_link, a->desc.tip_link}));
  char err[1000] = "";
  mjModel* m = mj_loadXML(tether::robot_files(name).scene.c_str(), nullptr, err, sizeof err);
  if (!m) throw std::runtime_error(err);
  mjData* d = mj_makeData(m);
  mj_forward(m, d);
  std::set<std::string> bodies(a->model->segment_links().begin(), a->model->segment_links().end());
  bodies.insert(a->model->base_link());
  a->checker = std::make_unique<CollisionChecker>(*a->model, static_obstacles(m, d, a->desc.base_link, bodies));
  mj_deleteData(d);
  mj_deleteModel(m);
  a->home = Eigen::Map<const Eigen::VectorXd>(a->desc.home.data(), static_cast<Eigen::Index>(a->desc.home.size()));
  return *a;
}

void servo_cycle(benchmark::State& state, const std::string& name, bool collision) {
  Arm& a = arm(name);
  Servo servo(*a.model, collision ? a.checker.get() : nullptr, {}, "bench", 1);
  follower_state_t s{};
  s.num_joints = static_cast<int16_t>(a.model->num_joints());
  s.joint_names = a.model->joint_names();
  s.position.assign(a.home.data(), a.home.data() + a.home.size());
  Micros now = 1'000'000;
  s.trace.utime_state = now;  // the servo follows one stream of freshly stamped states
  servo.on_state(s, now);
  authority_t au{};
  au.state = authority_t::STATE_ACTIVE;
  au.scale = 1;
  au.grant_epoch = 1;
  au.since_utime = now;
  const Eigen::Isometry3d home = a.model->forward_kinematics(a.home);
  target_t t{};
  for (int i = 0; i < 500; ++i) {  // past the ramp-in
    now += 2000;
    au.utime = now;
    servo.on_authority(au, now);
    t.trace.utime_mapped = now;
    t.tcp_target = to_pose(home);
    servo.on_target(t, now);
    servo.step(now);
  }
  int i = 0;
  for (auto _ : state) {
    now += 2000;
    Eigen::Isometry3d T = home;
    T.translation() += 0.05 * Eigen::Vector3d(std::cos(i * 0.004), std::sin(i * 0.004), 0);
    ++i;
    t.trace.utime_mapped = now;
    t.tcp_target = to_pose(T);
    servo.on_target(t, now);
    au.utime = now;
    servo.on_authority(au, now);
    const auto c = servo.step(now);
    s.position = c->position;
    ++s.seq;
    s.trace.utime_state = now;
    servo.on_state(s, now);
    benchmark::DoNotOptimize(c);
  }
  state.counters["pairs"] = collision ? static_cast<double>(a.checker->pairs().size()) : 0;
}

void kdl_wdls(benchmark::State& state, const std::string& name) {
  Arm& a = arm(name);
  KDL::ChainIkSolverVel_wdls solver(a.model->chain());
  solver.setLambda(0.01);
  KDL::JntArray q(a.model->num_joints()), qdot(a.model->num_joints());
  q.data = a.home;
  int i = 0;
  for (auto _ : state) {
    const KDL::Twist v(KDL::Vector(0.01 * std::cos(i * 0.004), 0.01 * std::sin(i * 0.004), 0), KDL::Vector(0, 0, 0));
    ++i;
    benchmark::DoNotOptimize(solver.CartToJnt(q, v, qdot));
  }
}

// The checker alone at home: every pair by FCL (the reference), or bounded at the servo's band
// (stop 0.02 + slow band 0.05 + margin 0.01 m), counting how each pair was answered per call.
void collision_distances(benchmark::State& state, const std::string& name, bool bounded) {
  Arm& a = arm(name);
  CollisionChecker::QueryStats stats;
  for (auto _ : state)
    benchmark::DoNotOptimize(a.checker->distances(a.home, bounded ? 0.08 : std::numeric_limits<double>::infinity(), &stats));
  const double calls = static_cast<double>(state.iterations());
  state.counters["pairs"] = static_cast<double>(a.checker->pairs().size());
  state.counters["fcl_per_call"] = static_cast<double>(stats.fcl) / calls;
  state.counters["closed_form_per_call"] = static_cast<double>(stats.closed_form) / calls;
}

// What the servo asks each cycle: the distances at q and after this cycle's step, at its band.
void collision_now_and_next(benchmark::State& state, const std::string& name) {
  Arm& a = arm(name);
  CollisionChecker::QueryStats stats;
  const Eigen::VectorXd step = Eigen::VectorXd::Constant(a.home.size(), 1e-4);
  const double band = 0.08 + 1.5 * step.cwiseAbs().sum();
  for (auto _ : state) benchmark::DoNotOptimize(a.checker->distances_now_and_next(a.home, a.home + step, band, &stats));
  const double calls = static_cast<double>(state.iterations());
  state.counters["pairs"] = static_cast<double>(a.checker->pairs().size());
  state.counters["fcl_per_call"] = static_cast<double>(stats.fcl) / calls;
  state.counters["closed_form_per_call"] = static_cast<double>(stats.closed_form) / calls;
}

const bool registered = [] {
  for (const std::string name : {"arm7", "arm6"}) {
    benchmark::RegisterBenchmark(("kdl_wdls_solve/" + name).c_str(), kdl_wdls, name)->Unit(benchmark::kMicrosecond);
    benchmark::RegisterBenchmark(("servo_cycle/" + name + "/no_collision").c_str(), servo_cycle, name, false)
        ->Unit(benchmark::kMicrosecond);
    benchmark::RegisterBenchmark(("servo_cycle/" + name + "/collision").c_str(), servo_cycle, name, true)
        ->Unit(benchmark::kMicrosecond);
    benchmark::RegisterBenchmark(("collision_distances/" + name + "/all_exact").c_str(), collision_distances, name, false)
        ->Unit(benchmark::kMicrosecond);
    benchmark::RegisterBenchmark(("collision_distances/" + name + "/exact_below_band").c_str(), collision_distances, name, true)
        ->Unit(benchmark::kMicrosecond);
    benchmark::RegisterBenchmark(("collision_now_and_next/" + name).c_str(), collision_now_and_next, name)
        ->Unit(benchmark::kMicrosecond);
  }
  return true;
}();

}  // namespace

BENCHMARK_MAIN();

// tether-bench-servo: the servo's cost per 2 ms cycle, side by side in one run: KDL's FK and
// Jacobian alone, the servo step without collision checking, with self + scene collision, and
// the collision distances alone. Prints a table (and --json): microseconds per call, and the
// share of one core the servo takes at 500 Hz.
#include <chrono>
#include <iostream>
#include <nlohmann/json.hpp>
#include <set>

#include <kdl/chainjnttojacsolver.hpp>
#include <mujoco/mujoco.h>

#include "common/cli.hpp"
#include "common/frames.hpp"
#include "services/servo/servo.hpp"
#include "sim/follower/follower.hpp"
#include "sim/follower/scene_obstacles.hpp"

using Steady = std::chrono::steady_clock;

namespace {
template <class F>
double us_per_call(int n, F&& f) {
  const auto t0 = Steady::now();
  for (int i = 0; i < n; ++i) f(i);
  return std::chrono::duration<double, std::micro>(Steady::now() - t0).count() / n;
}
}  // namespace

int main(int argc, char** argv) {
  CLI::App app("Servo cycle cost: KDL baseline, step without and with collision, collision distances alone.", "tether-bench-servo");
  std::string robot = "arm7";
  int n = 20000;
  bool json = false;
  app.add_option("--robot", robot)->check(CLI::IsMember({"arm7", "arm6"}));
  app.add_option("-n", n, "calls per figure");
  app.add_flag("--json", json);
  return tether::run_main(app, argc, argv, [&] {
    using namespace tether;
    const std::string root = TETHER_SOURCE_DIR;
    const RobotDescription desc = RobotDescription::load(root + "/sim/models/" + robot + "/" + robot + ".toml");
    const RobotModel model = RobotModel::load_urdf_file(desc.urdf, {desc.base_link, desc.tip_link});
    char err[1000] = "";
    mjModel* m = mj_loadXML((root + "/sim/scenes/pick_place_" + robot + ".xml").c_str(), nullptr, err, sizeof err);
    if (!m) throw std::runtime_error(err);
    mjData* d = mj_makeData(m);
    mj_forward(m, d);
    std::set<std::string> bodies(model.segment_links().begin(), model.segment_links().end());
    bodies.insert(model.base_link());
    const CollisionChecker checker(model, static_obstacles(m, d, desc.base_link, bodies));
    mj_deleteData(d);
    mj_deleteModel(m);

    Eigen::VectorXd q = Eigen::Map<const Eigen::VectorXd>(desc.home.data(), static_cast<Eigen::Index>(desc.home.size()));
    KDL::ChainJntToJacSolver jac(model.chain());
    KDL::JntArray jq(model.num_joints());
    jq.data = q;
    KDL::Jacobian J(model.num_joints());
    const double fk_us = us_per_call(n, [&](int) { (void)model.forward_kinematics(q); });
    const double jac_us = us_per_call(n, [&](int) { jac.JntToJac(jq, J); });
    const double dist_us = us_per_call(n / 4, [&](int) { (void)checker.distances(q); });

    // The servo tracking a moving target (a 5 cm circle), so every limit is evaluated.
    auto run = [&](const CollisionChecker* c) {
      Servo servo(model, c, {}, "bench", 1);
      follower_state_t s{};
      s.num_joints = static_cast<int16_t>(model.num_joints());
      s.joint_names = model.joint_names();
      s.position.assign(q.data(), q.data() + q.size());
      Micros now = 1'000'000;
      servo.on_state(s, now);
      authority_t a{};
      a.state = authority_t::STATE_ACTIVE;
      a.scale = 1;
      a.grant_epoch = 1;
      a.since_utime = now;
      const Eigen::Isometry3d home = model.forward_kinematics(q);
      target_t t{};
      for (int i = 0; i < 500; ++i) {  // past the ramp-in
        now += 2000;
        servo.on_authority(a, now);
        t.trace.utime_mapped = now;
        t.tcp_target = to_pose(home);
        servo.on_target(t, now);
        servo.step(now);
      }
      return us_per_call(n / 4, [&](int i) {
        now += 2000;
        Eigen::Isometry3d T = home;
        T.translation() += 0.05 * Eigen::Vector3d(std::cos(i * 0.004), std::sin(i * 0.004), 0);
        t.trace.utime_mapped = now;
        t.tcp_target = to_pose(T);
        servo.on_target(t, now);
        servo.on_authority(a, now);
        const auto c = servo.step(now);
        s.position = c->position;
        servo.on_state(s, now);
      });
    };
    const double step_plain_us = run(nullptr);
    const double step_collision_us = run(&checker);
    nlohmann::json out = {{"robot", robot},
                          {"collision_pairs", checker.pairs().size()},
                          {"kdl_fk_us", fk_us},
                          {"kdl_jacobian_us", jac_us},
                          {"collision_distances_us", dist_us},
                          {"servo_step_no_collision_us", step_plain_us},
                          {"servo_step_with_collision_us", step_collision_us},
                          {"core_share_at_500hz_with_collision", step_collision_us * 500 / 1e6}};
    if (json) {
      std::cout << out.dump(2) << "\n";
      return 0;
    }
    std::printf("servo bench (%s, %zu collision pairs, one run)\n", robot.c_str(), checker.pairs().size());
    std::printf("  KDL forward kinematics          %8.2f us\n", fk_us);
    std::printf("  KDL Jacobian                    %8.2f us\n", jac_us);
    std::printf("  collision distances (all pairs) %8.2f us\n", dist_us);
    std::printf("  servo step, no collision        %8.2f us\n", step_plain_us);
    std::printf("  servo step, self + scene        %8.2f us  (%.1f%% of one core at 500 Hz)\n", step_collision_us,
                step_collision_us * 500 / 1e4);
    return 0;
  });
}

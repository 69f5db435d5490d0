// tether-bench-planner: planned motion over random start/goal pairs in the pillar scene, for each
// arm, planned and executed through the whole loop in lockstep (planner -> servo -> MuJoCo), and
// judged on what was executed: MuJoCo's own contacts, and the commanded positions against the
// joint velocity and acceleration limits. Goals are random TCP poses in the task region solved by
// IK, alternately on the goal-zone side of the pillar and on the home side, so the pillar stands
// between start and goal of every pair (each start is the previous goal; the first is home). Prints a table and writes
// bench-planner.json (rows judged against the targets).
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <fstream>
#include <map>
#include <sstream>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "common/cli.hpp"
#include "common/random.hpp"
#include "common/version.hpp"
#include "session/planned_motion_rig.hpp"

using namespace tether;

namespace {

struct ArmResult {
  std::string robot;
  int pairs = 0, executed = 0, blocked = 0;
  std::vector<double> plan_ms, length_ratio, waypoints, clearance;
  std::map<std::string, int> failures;
  int contacts = 0;
  std::string first_contact;
  PlannedMotionRig::CommandPeaks peaks;
  double accel_limit = 0;
  double sim_s = 0, wall_s = 0;
};

double quantile(std::vector<double> v, double q) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  const double pos = q * static_cast<double>(v.size() - 1);
  const size_t i = static_cast<size_t>(pos);
  const double f = pos - static_cast<double>(i);
  return i + 1 < v.size() ? v[i] * (1 - f) + v[i + 1] * f : v.back();
}

// A random goal as a user asks for one: a TCP pose pointing down (yaw within +-0.8 rad) on the
// wanted side of the pillar (y in [-0.45, -0.28]: the goal zone's side; [-0.08, 0.25]: the home
// side), x in [0.32, 0.62], z in [0.10, 0.35], solved by the planner's IK from home (the nearest
// collision-free solution: the branch an operator works in, not a wrist wound two turns).
Eigen::VectorXd random_goal(const MotionPlanner& planner, const Eigen::VectorXd& home, uint64_t& rng, bool goal_side) {
  for (int attempt = 0; attempt < 1000; ++attempt) {
    const double x = 0.32 + 0.30 * uniform01(rng);
    const double y = goal_side ? -0.45 + 0.17 * uniform01(rng) : -0.08 + 0.33 * uniform01(rng);
    const double z = 0.10 + 0.25 * uniform01(rng);
    const double yaw = 0.8 * (2 * uniform01(rng) - 1);
    Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
    T.linear() =
        (Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()) * Eigen::AngleAxisd(M_PI, Eigen::Vector3d::UnitY())).toRotationMatrix();
    T.translation() = Eigen::Vector3d(x, y, z);
    if (auto q = planner.solve_ik(home, T)) return *q;
  }
  throw std::runtime_error("no reachable random goal in 1000 draws");
}

ArmResult run_arm(const std::string& robot, int pairs, uint64_t seed, const MotionPlannerConfig& motion) {
  ArmResult r;
  r.robot = robot;
  PlannedMotionRig::Options o;
  o.robot = robot;
  o.planner.motion = motion;
  PlannedMotionRig rig(o);
  r.accel_limit = rig.options.servo.servo.max_joint_accel_rad_s2;
  rig.reset_judge();
  uint64_t rng = seed;
  const auto wall0 = std::chrono::steady_clock::now();
  const Micros sim0 = rig.session->lockstep().now_us();
  Eigen::VectorXd start = rig.home();
  for (int i = 0; i < pairs; ++i) {
    const Eigen::VectorXd goal = random_goal(rig.motion(), rig.home(), rng, i % 2 == 0);
    r.blocked += !rig.motion().segment_valid(start, goal);
    rig.request_joints(goal, "pair " + std::to_string(i));
    ++r.pairs;
    const bool done = rig.run(60, [&] { return rig.new_plan_finished(); });
    const PlanOutcome& p = rig.core().last_plan();
    if (p.ok()) {
      r.plan_ms.push_back(p.planning_time_s * 1000);
      r.length_ratio.push_back(p.straight_length_rad > 0 ? p.path_length_rad / p.straight_length_rad : 1.0);
      r.waypoints.push_back(static_cast<double>(p.waypoints.size()));
      r.clearance.push_back(p.min_clearance_m);
    }
    if (done && rig.core().state() == plan_status_t::STATE_SUCCEEDED) {
      ++r.executed;
      start = rig.measured();
    } else {
      const std::string why = p.ok() ? "execution: " + rig.core().reason() : plan_failure_name(p.failure);
      ++r.failures[why];
      std::fprintf(stderr, "%s pair %d: %s\n", robot.c_str(), i, rig.core().reason().c_str());
      start = rig.measured();
    }
    if ((i + 1) % 20 == 0)
      std::fprintf(stderr, "%s: %d/%d pairs, %d executed, plan p50 %.1f ms, %d contacts\n", robot.c_str(), i + 1, pairs,
                   r.executed, quantile(r.plan_ms, 0.5), rig.contacts);
  }
  r.contacts = rig.contacts;
  r.first_contact = rig.first_contact;
  r.peaks = rig.command_peaks();
  r.sim_s = to_seconds(rig.session->lockstep().now_us() - sim0);
  r.wall_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - wall0).count();
  return r;
}

std::string fmt(const char* f, double a) {
  char b[64];
  std::snprintf(b, sizeof b, f, a);
  return b;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app("Planned motion over random start/goal pairs around the pillar, executed in lockstep and judged by MuJoCo.",
               "tether-bench-planner");
  int pairs = 200;
  uint64_t seed = 1;
  std::string robots = "arm7,arm6", json_path;
  app.add_option("--pairs", pairs, "start/goal pairs per arm (each start is the previous goal)")->check(CLI::Range(1, 100000));
  app.add_option("--seed", seed, "the goals' random seed");
  app.add_option("--robots", robots, "comma-separated robots: shipped arms (arm7, arm6) or robot folders");
  MotionPlannerConfig motion;
  app.add_option("--algorithm", motion.algorithm, "OMPL planner: rrtconnect, rrt, bitrrt")
      ->check(CLI::IsMember({"rrtconnect", "rrt", "bitrrt"}));
  app.add_option("--range", motion.range_rad, "the tree's step [rad] (0 = OMPL's default)");
  app.add_option("--json", json_path, "write the figures here (tools/bench/run-all: bench-planner.json)");
  CLI11_PARSE(app, argc, argv);
  std::vector<ArmResult> results;
  std::stringstream list(robots);
  for (std::string robot; std::getline(list, robot, ',');) results.push_back(run_arm(robot, pairs, seed, motion));

  nlohmann::json rows = nlohmann::json::array(), per_arm = nlohmann::json::array();
  auto row = [&](const std::string& figure, const std::string& value, const std::string& target, nlohmann::json met) {
    rows.push_back({{"figure", figure}, {"value", value}, {"target", target}, {"met", met}});
  };
  std::printf("%-5s %6s %9s %9s %9s %8s %8s %9s %9s %8s %8s\n", "arm", "pairs", "success", "plan p50", "plan p99", "len p50",
              "len p90", "vertices", "clear min", "contacts", "accel");
  for (const auto& r : results) {
    const double success = r.pairs ? 100.0 * r.executed / r.pairs : 0;
    const double clear_min = r.clearance.empty() ? 0 : *std::min_element(r.clearance.begin(), r.clearance.end());
    std::printf("%-5s %6d %8.1f%% %7.1fms %7.1fms %8.2fx %8.2fx %9.0f %7.1fmm %8d %6.1f\n", r.robot.c_str(), r.pairs, success,
                quantile(r.plan_ms, 0.5), quantile(r.plan_ms, 0.99), quantile(r.length_ratio, 0.5), quantile(r.length_ratio, 0.9),
                quantile(r.waypoints, 0.5), clear_min * 1000, r.contacts, r.peaks.acceleration);
    row(r.robot + ": pairs planned and executed to the goal (" + std::to_string(r.blocked) + " of " + std::to_string(r.pairs) +
            " with the straight line blocked)",
        fmt("%.1f %%", success) + " (" + std::to_string(r.executed) + "/" + std::to_string(r.pairs) + ")", ">= 99 %",
        success >= 99);
    row(r.robot + ": planning time p50 / p99 (wall, search + shortcutting + timing)",
        fmt("%.1f", quantile(r.plan_ms, 0.5)) + " / " + fmt("%.1f ms", quantile(r.plan_ms, 0.99)), "p50 <= 50 ms",
        quantile(r.plan_ms, 0.5) <= 50);
    row(r.robot + ": path length / straight joint-space line, p50 / p90",
        fmt("%.2f", quantile(r.length_ratio, 0.5)) + " / " + fmt("%.2f", quantile(r.length_ratio, 0.9)), "-", nullptr);
    row(r.robot + ": vertices per path p50 / max (the arm rests at each)",
        fmt("%.0f", quantile(r.waypoints, 0.5)) + " / " + fmt("%.0f", quantile(r.waypoints, 1.0)), "-", nullptr);
    row(r.robot + ": certified clearance of the planned paths, smallest over every pair (scene and self)",
        fmt("%.1f mm", clear_min * 1000),
        "clearance - 3 mm: 27 mm to the scene, 12 mm between links (a start closer may keep its own)", nullptr);
    row(r.robot + ": contacts MuJoCo found along the executed motion (robot with anything else)",
        std::to_string(r.contacts) + (r.contacts ? " (first: " + r.first_contact + ")" : ""), "0", r.contacts == 0);
    row(r.robot + ": executed commands, peak joint velocity / its limit", fmt("%.2f", r.peaks.velocity_ratio), "<= 1",
        r.peaks.velocity_ratio <= 1.0 + 1e-6);
    row(r.robot + ": executed commands, peak joint acceleration (10 ms differences)", fmt("%.1f rad/s²", r.peaks.acceleration),
        fmt("<= %.0f rad/s² (the servo's limit, 2 % reading margin)", r.accel_limit),
        r.peaks.acceleration <= r.accel_limit * 1.02);
    nlohmann::json failures = nlohmann::json::object();
    for (const auto& [k, v] : r.failures) failures[k] = v;
    per_arm.push_back({{"robot", r.robot},
                       {"pairs", r.pairs},
                       {"executed", r.executed},
                       {"blocked_straight", r.blocked},
                       {"plan_ms_p50", quantile(r.plan_ms, 0.5)},
                       {"plan_ms_p99", quantile(r.plan_ms, 0.99)},
                       {"length_ratio_p50", quantile(r.length_ratio, 0.5)},
                       {"length_ratio_p90", quantile(r.length_ratio, 0.9)},
                       {"clearance_min_m", clear_min},
                       {"contacts", r.contacts},
                       {"peak_velocity_ratio", r.peaks.velocity_ratio},
                       {"peak_acceleration_rad_s2", r.peaks.acceleration},
                       {"failures", failures},
                       {"sim_s", r.sim_s},
                       {"wall_s", r.wall_s}});
    std::fprintf(stderr, "%s: %.0f s simulated in %.0f s; acceleration peak at %.3f s, servo limits %d; targets' peak %.1f\n",
                 r.robot.c_str(), r.sim_s, r.wall_s, to_seconds(r.peaks.peak_at_us), r.peaks.limiting_at_peak,
                 r.peaks.target_acceleration);
  }
  if (!json_path.empty()) {
    char date[32];
    const std::time_t now = std::time(nullptr);
    std::strftime(date, sizeof date, "%Y-%m-%d", std::gmtime(&now));
    nlohmann::json out = {{"date", date}, {"pairs", pairs},    {"seed", seed}, {"software", software_version()},
                          {"rows", rows}, {"per_arm", per_arm}};
    std::ofstream(json_path) << out.dump(2) << "\n";
  }
  bool all = true;
  for (const auto& r : rows)
    if (r["met"].is_boolean() && !r["met"].get<bool>()) all = false;
  return all ? 0 : 1;
}

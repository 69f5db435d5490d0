// tether-planner's pure parts: the trajectory's limits, the certified motion check's bounds, the
// plans around the pillar (exact FCL distances along the whole path, not the planner's own
// samples), and every failure a request can meet, with nothing planned.
#include <gtest/gtest.h>

#include <cmath>
#include <set>

#include "common/random.hpp"
#include "common/robot/robot_description.hpp"
#include "services/planner/motion_planner.hpp"
#include "services/planner/planner.hpp"
#include "sim/follower/scene_obstacles.hpp"

namespace tether {
namespace {

std::string pillar_scene(const std::string& robot) {
  return std::string(TETHER_SOURCE_DIR) + "/sim/scenes/pick_place_" + robot + "_pillar.xml";
}

struct Arm {
  RobotDescription robot;
  RobotModel model;
  CollisionChecker collision;
  explicit Arm(const std::string& name)
      : robot(RobotDescription::load(std::string(TETHER_SOURCE_DIR) + "/sim/models/" + name + "/" + name + ".toml")),
        model(RobotModel::load_urdf_file(robot.urdf, {robot.base_link, robot.tip_link, Eigen::Isometry3d::Identity(), true})),
        collision(model, obstacles(model, robot, pillar_scene(name))) {}
  static std::vector<Obstacle> obstacles(const RobotModel& m, const RobotDescription& r, const std::string& scene) {
    std::set<std::string> bodies(m.segment_links().begin(), m.segment_links().end());
    bodies.insert(m.base_link());
    return read_scene_obstacles(scene, r.base_link, bodies);
  }
  Eigen::VectorXd home() const { return Eigen::Map<const Eigen::VectorXd>(robot.home.data(), model.num_joints()); }
};

Eigen::Isometry3d tcp_down_at(double x, double y, double z) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = Eigen::AngleAxisd(M_PI, Eigen::Vector3d::UnitY()).toRotationMatrix();  // z down, as at home
  T.translation() = Eigen::Vector3d(x, y, z);
  return T;
}

TEST(Trajectory, EveryJointStaysWithinItsLimitsAndTheArmRestsAtEveryVertex) {
  uint64_t rng = 7;
  for (int trial = 0; trial < 20; ++trial) {
    const int n = 6;
    std::vector<Eigen::VectorXd> points;
    for (int k = 0; k < 4; ++k) {
      Eigen::VectorXd p(n);
      for (int j = 0; j < n; ++j) p[j] = 2 * uniform01(rng) - 1;
      points.push_back(p);
    }
    Eigen::VectorXd vmax(n), amax(n);
    for (int j = 0; j < n; ++j) {
      vmax[j] = 0.3 + uniform01(rng);
      amax[j] = 0.5 + 2 * uniform01(rng);
    }
    const Trajectory traj(points, vmax, amax);
    const double dt = 1e-3;
    double peak_ratio = 0;
    Eigen::VectorXd prev_v = traj.at(0).velocity;
    for (double t = dt; t <= traj.duration(); t += dt) {
      const auto s = traj.at(t);
      for (int j = 0; j < n; ++j) {
        EXPECT_LE(std::abs(s.velocity[j]), vmax[j] * (1 + 1e-9));
        EXPECT_LE(std::abs(s.velocity[j] - prev_v[j]) / dt, amax[j] * (1 + 1e-6) + 1e-9);
        peak_ratio = std::max(peak_ratio, std::abs(s.velocity[j]) / vmax[j]);
      }
      prev_v = s.velocity;
    }
    for (int i = 0; i < traj.segments(); ++i) {
      const auto end = traj.at(traj.segment_end(i));
      EXPECT_LT((end.position - points[static_cast<size_t>(i) + 1]).norm(), 1e-9);
      EXPECT_LT(end.velocity.norm(), 1e-9) << "the arm must rest at vertex " << i + 1;
    }
    EXPECT_LT(traj.at(0).velocity.norm(), 1e-12);
    // Not slack: some joint reaches its velocity limit, or is accelerating all the time (triangle).
    EXPECT_GT(peak_ratio, 0.3);
  }
}

// The certification rests on one inequality: a pair's distance changes by at most
// sum_j |dq_j| w_j. Exact FCL distances over random postures and small moves must obey it.
class PlannerArms : public ::testing::TestWithParam<std::string> {};

TEST_P(PlannerArms, PairDistancesNeverChangeFasterThanTheirMotionBounds) {
  Arm arm(GetParam());
  MotionPlanner planner(arm.model, arm.collision, {});
  const auto& w = planner.pair_motion_bounds();
  ASSERT_EQ(w.size(), arm.collision.pairs().size());
  uint64_t rng = 11;
  const int n = arm.model.num_joints();
  double tightest = 0;  // the largest observed change / bound: a bound that is never approached would be loose
  for (int trial = 0; trial < 300; ++trial) {
    Eigen::VectorXd q(n), dq(n);
    for (int j = 0; j < n; ++j) {
      const auto& l = arm.model.joint_limits()[static_cast<size_t>(j)];
      q[j] = l.lower + (l.upper - l.lower) * uniform01(rng);
      dq[j] = 0.04 * (2 * uniform01(rng) - 1);
    }
    const auto d0 = arm.collision.distances(q);
    const auto d1 = arm.collision.distances(q + dq);
    for (size_t p = 0; p < w.size(); ++p) {
      if (d0[p] < 0 || d1[p] < 0) continue;  // penetration depth is not a distance the bound speaks of
      const double bound = dq.cwiseAbs().dot(w[p]);
      EXPECT_LE(std::abs(d1[p] - d0[p]), bound + 1e-6) << arm.collision.pair_name(arm.collision.pairs()[p]);
      if (bound > 0) tightest = std::max(tightest, std::abs(d1[p] - d0[p]) / bound);
    }
  }
  EXPECT_GT(tightest, 0.2) << "the bounds are sound but far too loose to be useful";
}

TEST_P(PlannerArms, GoesAroundThePillarAndKeepsItsClearanceAlongTheWholePath) {
  Arm arm(GetParam());
  MotionPlannerConfig cfg;
  MotionPlanner planner(arm.model, arm.collision, cfg);
  const auto far = planner.solve_ik(arm.home(), tcp_down_at(0.40, -0.36, 0.12));
  ASSERT_TRUE(far.has_value()) << "no collision-free IK solution beyond the pillar";
  ASSERT_FALSE(planner.segment_valid(*far, arm.home())) << "the pillar must block the straight line (else nothing is searched)";
  const PlanOutcome plan = planner.plan(*far, arm.home());
  ASSERT_TRUE(plan.ok()) << plan.reason;
  EXPECT_GE(plan.waypoints.size(), 3u);
  EXPECT_GT(plan.path_length_rad, plan.straight_length_rad);
  EXPECT_LT(plan.planning_time_s, cfg.time_budget_s);
  // Dense resampling (0.002 rad steps), exact FCL distances: every pair keeps clearance - tolerance.
  double dense_min = std::numeric_limits<double>::infinity();
  for (size_t i = 0; i + 1 < plan.waypoints.size(); ++i) {
    const Eigen::VectorXd a = plan.waypoints[i], b = plan.waypoints[i + 1];
    const int steps = std::max(1, static_cast<int>(std::ceil((b - a).cwiseAbs().maxCoeff() / 0.002)));
    for (int k = 0; k <= steps; ++k) {
      const Eigen::VectorXd q = a + (b - a) * (static_cast<double>(k) / steps);
      const auto d = arm.collision.distances(q);
      for (size_t p = 0; p < d.size(); ++p) {
        const double c = arm.collision.pairs()[p].scene ? cfg.scene_clearance_m : cfg.self_clearance_m;
        ASSERT_GE(d[p], c - cfg.certify_tolerance_m - 1e-6)
            << arm.collision.pair_name(arm.collision.pairs()[p]) << " on segment " << i << " at " << k << "/" << steps;
        dense_min = std::min(dense_min, d[p]);
      }
    }
  }
  EXPECT_LE(plan.min_clearance_m, dense_min + 1e-9) << "the reported clearance must be a lower bound";
  const auto end = plan.trajectory->at(plan.trajectory->duration());
  EXPECT_LT((end.position - arm.home()).norm(), 1e-12);
}

TEST_P(PlannerArms, RefusesAGoalInCollisionAndNamesThePair) {
  Arm arm(GetParam());
  MotionPlanner planner(arm.model, arm.collision, {});
  // A posture whose hand is inside the pillar or the table: random, until one collides.
  uint64_t rng = 5;
  const int n = arm.model.num_joints();
  Eigen::VectorXd bad(n);
  for (int trial = 0; trial < 5000; ++trial) {
    for (int j = 0; j < n; ++j) {
      const auto& l = arm.model.joint_limits()[static_cast<size_t>(j)];
      bad[j] = l.lower + (l.upper - l.lower) * uniform01(rng);
    }
    if (arm.collision.check(bad).min_distance_m < 0) break;
  }
  ASSERT_LT(arm.collision.check(bad).min_distance_m, 0);
  const PlanOutcome plan = planner.plan(arm.home(), bad);
  EXPECT_EQ(plan.failure, PlanOutcome::Failure::kGoalInCollision);
  EXPECT_NE(plan.reason.find(arm.collision.check(bad).nearest_a), std::string::npos) << plan.reason;
  EXPECT_FALSE(plan.trajectory.has_value());
  EXPECT_TRUE(plan.waypoints.empty());
}

TEST_P(PlannerArms, RefusesAGoalOutsideTheJointLimits) {
  Arm arm(GetParam());
  MotionPlanner planner(arm.model, arm.collision, {});
  Eigen::VectorXd goal = arm.home();
  goal[1] = arm.model.joint_limits()[1].upper + 0.2;
  const PlanOutcome plan = planner.plan(arm.home(), goal);
  EXPECT_EQ(plan.failure, PlanOutcome::Failure::kGoalOutsideLimits);
  EXPECT_NE(plan.reason.find(arm.model.joint_limits()[1].name), std::string::npos) << plan.reason;
  EXPECT_FALSE(plan.trajectory.has_value());
}

TEST_P(PlannerArms, APoseGoalIsSolvedCollisionFreeAndAnUnreachableOneRefused) {
  Arm arm(GetParam());
  MotionPlanner planner(arm.model, arm.collision, {});
  const Eigen::Isometry3d pre_grasp = tcp_down_at(0.55, 0.1, 0.12);
  const PlanOutcome plan = planner.plan_to_pose(arm.home(), pre_grasp);
  ASSERT_TRUE(plan.ok()) << plan.reason;
  const Eigen::Isometry3d reached = arm.model.forward_kinematics(plan.waypoints.back());
  EXPECT_LT((reached.translation() - pre_grasp.translation()).norm(), 1e-4);
  EXPECT_TRUE(planner.valid(plan.waypoints.back()));
  const PlanOutcome far = planner.plan_to_pose(arm.home(), tcp_down_at(2.5, 0, 0.3));
  EXPECT_EQ(far.failure, PlanOutcome::Failure::kNoIk);
  EXPECT_NE(far.reason.find("not reachable"), std::string::npos) << far.reason;
}

TEST_P(PlannerArms, NoPathWithinTheBudgetIsAFailureNotAPartialPath) {
  Arm arm(GetParam());
  MotionPlannerConfig cfg;
  cfg.time_budget_s = 0;  // no time for a single iteration (a fast search may connect in 10 us)
  MotionPlanner planner(arm.model, arm.collision, cfg);
  const auto far = MotionPlanner(arm.model, arm.collision, {}).solve_ik(arm.home(), tcp_down_at(0.40, -0.36, 0.12));
  ASSERT_TRUE(far.has_value());
  const PlanOutcome plan = planner.plan(*far, arm.home());
  EXPECT_EQ(plan.failure, PlanOutcome::Failure::kNoPath);
  EXPECT_NE(plan.reason.find("no collision-free path"), std::string::npos) << plan.reason;
  EXPECT_FALSE(plan.trajectory.has_value());
}

INSTANTIATE_TEST_SUITE_P(Shipped, PlannerArms, ::testing::Values("arm7", "arm6"));

// The executor, on a perfect follower (measured = target) and hand-made authority.
struct ExecutorRig {
  Arm arm{"arm7"};
  MotionPlanner motion{arm.model, arm.collision, {}};
  PlannerConfig cfg;
  std::unique_ptr<Planner> planner;
  Micros now = 1'000'000;
  Eigen::VectorXd q;
  int64_t auth_seq = 0, state_seq = 0;
  bool follow = true;  // the measured state takes each target (false: the arm is stuck)

  ExecutorRig() {
    planner = std::make_unique<Planner>(motion, cfg, arm.robot.home);
    const auto far = motion.solve_ik(arm.home(), tcp_down_at(0.40, -0.36, 0.12));
    if (!far) throw std::runtime_error("no IK solution beyond the pillar");
    q = *far;
  }
  void authority(int8_t state) {
    authority_t a{};
    a.seq = auth_seq++;
    a.utime = now;
    a.state = state;
    a.scale = 1.0;
    planner->on_authority(a, now);
  }
  void state() {
    follower_state_t s{};
    s.seq = state_seq++;
    s.trace.utime_state = now;
    s.num_joints = static_cast<int16_t>(q.size());
    s.joint_names = arm.model.joint_names();
    s.position.assign(q.data(), q.data() + q.size());
    s.gripper_opening = 1.0;
    planner->on_state(s, now);
  }
  // A copy of what step() returned (its message is reused by the next step).
  std::optional<joint_target_t> tick(int8_t auth) {
    now += 10'000;
    authority(auth);
    state();
    const joint_target_t* t = planner->step(now);
    if (!t) return std::nullopt;
    if (follow)
      for (int i = 0; i < q.size(); ++i) q[i] = t->position[static_cast<size_t>(i)];
    return *t;
  }
  // Asks for home under ACTIVE authority and ticks until the plan is no longer executing.
  void run_home() {
    authority(authority_t::STATE_ACTIVE);
    state();
    request_home();
    for (int ticks = 0; planner->state() == plan_status_t::STATE_EXECUTING && ticks < 3000; ++ticks)
      tick(authority_t::STATE_ACTIVE);
  }
  void request_home() {
    plan_request_t r{};
    r.seq = 1;
    r.utime = now;
    r.source = "test";
    r.kind = plan_request_t::KIND_HOME;
    planner->on_request(r, now);
  }
};

TEST(PlanExecutor, PausesOnHoldResumesFromRestAndAbortsOnRevoke) {
  ExecutorRig rig;
  rig.authority(authority_t::STATE_ACTIVE);
  rig.state();
  rig.request_home();
  ASSERT_EQ(+rig.planner->state(), +plan_status_t::STATE_EXECUTING) << rig.planner->reason();
  for (int i = 0; i < 80; ++i) ASSERT_TRUE(rig.tick(authority_t::STATE_ACTIVE));
  const double tau = rig.planner->trajectory_time_s();
  EXPECT_GT(tau, 0.3);
  // HOLD: paused, the target stands still.
  auto held = rig.tick(authority_t::STATE_HOLD);
  ASSERT_TRUE(held);
  EXPECT_EQ(+rig.planner->state(), +plan_status_t::STATE_PAUSED);
  for (int i = 0; i < 30; ++i) {
    auto t = rig.tick(authority_t::STATE_HOLD);
    ASSERT_TRUE(t);
    EXPECT_EQ(t->position, held->position);
  }
  EXPECT_NEAR(rig.planner->trajectory_time_s(), tau, 0.011);
  // ACTIVE again: resumes, its speed ramping up from rest (not the paused trajectory's speed at once).
  std::vector<double> steps;
  std::vector<double> prev = held->position;
  for (int i = 0; i < 40; ++i) {
    auto t = rig.tick(authority_t::STATE_ACTIVE);
    ASSERT_TRUE(t);
    double d = 0;
    for (size_t j = 0; j < prev.size(); ++j) d = std::max(d, std::abs(t->position[j] - prev[j]));
    steps.push_back(d);
    prev = t->position;
  }
  EXPECT_EQ(+rig.planner->state(), +plan_status_t::STATE_EXECUTING);
  EXPECT_LT(steps[0], 0.2 * *std::max_element(steps.begin(), steps.end()) + 1e-12) << "resumed at speed, not from rest";
  // REVOKED: aborted, and nothing more is sent.
  EXPECT_FALSE(rig.tick(authority_t::STATE_REVOKED));
  EXPECT_EQ(+rig.planner->state(), +plan_status_t::STATE_ABORTED);
  EXPECT_FALSE(rig.tick(authority_t::STATE_ACTIVE)) << "an aborted plan never resumes by itself";
  EXPECT_EQ(+rig.planner->status(rig.now).failure, +plan_status_t::FAILURE_REVOKED);
}

TEST(PlanExecutor, RunsToTheGoalAndSucceedsOnlyWhenTheArmIsThere) {
  ExecutorRig rig;
  rig.run_home();
  EXPECT_EQ(+rig.planner->state(), +plan_status_t::STATE_SUCCEEDED) << rig.planner->reason();
  EXPECT_LT((rig.q - rig.arm.home()).cwiseAbs().maxCoeff(), rig.cfg.goal_tolerance_rad);
  EXPECT_FALSE(rig.tick(authority_t::STATE_ACTIVE)) << "after success the planner no longer leads";
}

TEST(PlanExecutor, APlanRightAfterASuccessStartsAtThatGoalNotAMilliradBehindIt) {
  ExecutorRig rig;
  rig.run_home();
  ASSERT_EQ(+rig.planner->state(), +plan_status_t::STATE_SUCCEEDED);
  // The arm settles within the goal tolerance, not onto the goal: start from the goal (the
  // servo's last target), so the first target does not step back.
  rig.q += Eigen::VectorXd::Constant(rig.q.size(), 0.5 * rig.cfg.goal_tolerance_rad);
  rig.state();
  plan_request_t r{};
  r.seq = 2;
  r.source = "test";
  r.kind = plan_request_t::KIND_JOINTS;
  r.joint_names = rig.arm.model.joint_names();
  r.num_joints = static_cast<int16_t>(r.joint_names.size());
  const Eigen::VectorXd goal = rig.arm.home() + Eigen::VectorXd::Constant(rig.q.size(), 0.05);
  r.position.assign(goal.data(), goal.data() + goal.size());
  rig.planner->on_request(r, rig.now);
  ASSERT_TRUE(rig.planner->leading()) << rig.planner->reason();
  EXPECT_EQ((rig.planner->last_plan().waypoints.front() - rig.arm.home()).norm(), 0.0);
  // Farther than the tolerance (the arm was pushed): from the measured posture.
  plan_request_t cancel{};
  cancel.seq = 3;
  cancel.source = "test";
  cancel.kind = plan_request_t::KIND_CANCEL;
  rig.planner->on_request(cancel, rig.now);
  rig.q = rig.arm.home() + Eigen::VectorXd::Constant(rig.q.size(), 0.02);
  rig.state();
  r.seq = 4;
  rig.planner->on_request(r, rig.now);
  ASSERT_TRUE(rig.planner->leading()) << rig.planner->reason();
  EXPECT_LT((rig.planner->last_plan().waypoints.front() - rig.q).norm(), 1e-12);
}

TEST(PlanExecutor, NeverRunsAheadOfAStuckArmAndFailsAfterTheStallTimeout) {
  ExecutorRig rig;
  rig.follow = false;
  const Eigen::VectorXd stuck = rig.q;
  rig.authority(authority_t::STATE_ACTIVE);
  rig.state();
  rig.request_home();
  int ticks = 0;
  Micros last_advance = rig.now;
  double tau = 0;
  while (rig.planner->state() == plan_status_t::STATE_EXECUTING && ticks++ < 1000) {
    auto t = rig.tick(authority_t::STATE_ACTIVE);
    if (!t) break;
    if (rig.planner->trajectory_time_s() > tau) last_advance = rig.now;
    tau = rig.planner->trajectory_time_s();
    const Eigen::VectorXd target = Eigen::Map<const Eigen::VectorXd>(t->position.data(), stuck.size());
    EXPECT_LE((target - stuck).cwiseAbs().maxCoeff(), rig.cfg.track_bound_rad + 1e-9);
  }
  EXPECT_EQ(+rig.planner->state(), +plan_status_t::STATE_FAILED);
  EXPECT_EQ(+rig.planner->status(rig.now).failure, +plan_status_t::FAILURE_TRACKING);
  EXPECT_GT(tau, 0) << "the clock moved until the target was the track bound ahead";
  EXPECT_NEAR(to_seconds(rig.now - last_advance), rig.cfg.stall_timeout_s, 0.02);
}

TEST(PlanExecutor, ARequestUnderRevokedAuthorityOrWithoutAStateMovesNothing) {
  ExecutorRig rig;
  rig.request_home();  // no state, no authority
  EXPECT_EQ(+rig.planner->state(), +plan_status_t::STATE_FAILED);
  EXPECT_EQ(+rig.planner->status(rig.now).failure, +plan_status_t::FAILURE_NO_STATE);
  EXPECT_FALSE(rig.planner->step(rig.now));
  rig.state();
  rig.authority(authority_t::STATE_REVOKED);
  rig.request_home();
  EXPECT_EQ(+rig.planner->status(rig.now).failure, +plan_status_t::FAILURE_REVOKED);
  EXPECT_FALSE(rig.tick(authority_t::STATE_ACTIVE));
  // HOLD at request time: planned, waiting (paused) until the operator holds the clutch.
  rig.authority(authority_t::STATE_HOLD);
  rig.state();
  rig.request_home();
  EXPECT_EQ(+rig.planner->state(), +plan_status_t::STATE_PAUSED);
  const Eigen::VectorXd before = rig.q;
  for (int i = 0; i < 20; ++i) rig.tick(authority_t::STATE_HOLD);
  EXPECT_EQ((rig.q - before).norm(), 0.0);
}

}  // namespace
}  // namespace tether

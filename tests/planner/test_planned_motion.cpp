// Planned motion through the whole loop, in lockstep: tether-planner's joint targets pass the real
// servo (its limits), the real authority and the MuJoCo follower in the pillar scene. MuJoCo's own
// collision detection judges the executed motion, not the planner's model of it.
#include <gtest/gtest.h>

#include <cmath>

#include "common/channels.hpp"
#include "common/frames.hpp"
#include "common/random.hpp"
#include "session/planned_motion_rig.hpp"
#include "sim/follower/follower.hpp"
#include "tests/runtime/recorder.hpp"

using namespace tether;
using namespace tether::testing;

namespace {

std::string pillar_scene(const std::string& robot) {
  return std::string(TETHER_SOURCE_DIR) + "/sim/scenes/pick_place_" + robot + "_pillar.xml";
}

Eigen::Isometry3d tcp_down_at(double x, double y, double z) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = Eigen::AngleAxisd(M_PI, Eigen::Vector3d::UnitY()).toRotationMatrix();
  T.translation() = Eigen::Vector3d(x, y, z);
  return T;
}

// The rig (session/planned_motion_rig.hpp) plus a recorder of the channels the tests read.
struct PlannedLoop : PlannedMotionRig {
  std::unique_ptr<BusRecorder> rec;
  explicit PlannedLoop(const std::string& robot, bool with_mapper = false)
      : PlannedMotionRig(Options{robot, pillar_scene(robot), with_mapper, {}, nullptr}) {
    rec = std::make_unique<BusRecorder>(session->lockstep().bus(), "TETHER_(COMMAND|STATE|TARGET|JOINT_TARGET|PLAN|AUTHORITY)");
  }
  ~PlannedLoop() { session->lockstep().shutdown(); }  // its last deliveries reach rec while it lives
  Eigen::VectorXd far_posture() const {
    const auto q = motion().solve_ik(home(), tcp_down_at(0.40, -0.36, 0.12));
    if (!q) throw std::runtime_error("no IK solution beyond the pillar");
    return *q;
  }
};

// The executed commands against the limits (the rig's judge). 2 %: the servo limits each step's
// speed-up exactly; a 10 ms second difference across uneven steps reads a little above it.
void expect_commands_within_limits(const PlannedLoop& loop, double* peak_velocity_ratio, double* peak_accel) {
  const auto peaks = loop.command_peaks();
  *peak_velocity_ratio = peaks.velocity_ratio;
  *peak_accel = peaks.acceleration;
  EXPECT_GT(peaks.motion_commands, 100);
  EXPECT_LE(peaks.velocity_ratio, 1.0 + 1e-6);
  EXPECT_LE(peaks.acceleration, loop.options.servo.servo.max_joint_accel_rad_s2 * 1.02);
}

class PlannedMotion : public ::testing::TestWithParam<std::string> {};

TEST_P(PlannedMotion, GoesBeyondThePillarAndHomeAgainWithNoContactAndWithinTheLimits) {
  PlannedLoop loop(GetParam());
  const Eigen::VectorXd far = loop.far_posture();
  loop.request_joints(far, "beyond the pillar");
  ASSERT_TRUE(loop.run_until_state(plan_status_t::STATE_SUCCEEDED, 30))
      << "state " << int(loop.core().state()) << " progress " << loop.core().status(0).progress << ": " << loop.core().reason();
  const int detour = static_cast<int>(loop.core().last_plan().waypoints.size());
  EXPECT_LT((loop.measured() - far).cwiseAbs().maxCoeff(), 0.01);

  loop.request_home();
  ASSERT_TRUE(loop.run_until_state(plan_status_t::STATE_SUCCEEDED, 30)) << loop.core().reason();
  EXPECT_LT((loop.measured() - loop.home()).cwiseAbs().maxCoeff(), 0.01);
  EXPECT_GE(std::max(detour, static_cast<int>(loop.core().last_plan().waypoints.size())), 3)
      << "the pillar should have forced a detour on at least one of the two moves";
  EXPECT_EQ(loop.contacts, 0) << "MuJoCo found the arm touching " << loop.first_contact;
  double v = 0, a = 0;
  expect_commands_within_limits(loop, &v, &a);
  std::printf("[ measured ] %s: peak joint velocity %.2f of its limit, peak acceleration %.2f rad/s^2\n", GetParam().c_str(), v,
              a);
}

INSTANTIATE_TEST_SUITE_P(Shipped, PlannedMotion, ::testing::Values("arm7", "arm6"));

TEST(PlannedMotionAuthority, AClutchReleaseHoldsAReengageResumesAndARevokeAborts) {
  PlannedLoop loop("arm7");
  loop.request_joints(loop.far_posture(), "beyond the pillar");
  ASSERT_TRUE(loop.run(10, [&] { return loop.progress_of_new_plan() > 0.4; }));
  // Release: PAUSED, and the arm comes to rest and stays.
  loop.op.set_clutch(false);
  ASSERT_TRUE(loop.run_until_state(plan_status_t::STATE_PAUSED, 0.2)) << loop.core().reason();
  loop.run(0.4);
  const Eigen::VectorXd rest = loop.measured();
  const double tau = loop.core().trajectory_time_s();
  loop.run(1.0);
  EXPECT_LT((loop.measured() - rest).cwiseAbs().maxCoeff(), 1e-3) << "the arm moved while paused";
  EXPECT_EQ(loop.core().trajectory_time_s(), tau);
  // Engage again: resumes and finishes.
  loop.op.set_clutch(true);
  ASSERT_TRUE(loop.run_until_state(plan_status_t::STATE_EXECUTING, 0.3));
  ASSERT_TRUE(loop.run_until_state(plan_status_t::STATE_SUCCEEDED, 30)) << loop.core().reason();

  // Home, stopped by the operator at 30 %: REVOKED aborts, and nothing moves after it.
  loop.request_home();
  ASSERT_TRUE(loop.run(10, [&] { return loop.progress_of_new_plan() > 0.3; }));
  const size_t before = loop.rec->messages().size();
  loop.op.send_event(operator_event_t::KIND_STOP, "test stop");
  ASSERT_TRUE(loop.run_until_state(plan_status_t::STATE_ABORTED, 0.2)) << loop.core().reason();
  EXPECT_EQ(+loop.core().status(0).failure, +plan_status_t::FAILURE_REVOKED);
  loop.run(1.0);
  // From the first REVOKED verdict on: no motion command, no joint target.
  bool revoked = false;
  int motion_after = 0, targets_after = 0;
  for (size_t i = before; i < loop.rec->messages().size(); ++i) {
    const auto& m = loop.rec->messages()[i];
    if (m.channel == channel::kAuthority) {
      authority_t a;
      if (!decode_only(m.bytes.data(), m.bytes.size(), a) && a.state == authority_t::STATE_REVOKED) revoked = true;
    } else if (revoked && m.channel == channel::kCommand) {
      joint_command_t c;
      if (!decode_only(m.bytes.data(), m.bytes.size(), c) && c.mode == joint_command_t::MODE_POSITION) ++motion_after;
    } else if (revoked && m.channel == channel::kJointTarget) {
      ++targets_after;
    }
  }
  EXPECT_TRUE(revoked);
  EXPECT_EQ(motion_after, 0);
  EXPECT_EQ(targets_after, 0);
  EXPECT_EQ(loop.contacts, 0) << loop.first_contact;
  // A revoked plan does not come back by itself: ACK and clutch, and the arm still stays.
  const Eigen::VectorXd stopped = loop.measured();
  loop.op.set_clutch(false);
  loop.op.send_event(operator_event_t::KIND_ACK);
  loop.run(0.5);
  loop.op.set_clutch(true);
  loop.run(1.0);
  EXPECT_EQ(+loop.core().state(), +plan_status_t::STATE_ABORTED);
  EXPECT_LT((loop.measured() - stopped).cwiseAbs().maxCoeff(), 2e-3);
}

TEST(PlannedMotionHandOver, TeleoperationAfterThePlanStartsWhereTheArmIsWithoutAJump) {
  PlannedLoop loop("arm7", /*with_mapper=*/true);
  // Teleoperate a little first (the mapper's target moves off home), then plan.
  const Eigen::Matrix3d R = loop.options.mapper.base_from_device.linear();
  loop.op.set_offset(R.transpose() * Eigen::Vector3d(0, 0.03, 0));
  loop.run(1.0);
  loop.request_joints(loop.far_posture(), "beyond the pillar");
  ASSERT_TRUE(loop.run_until_state(plan_status_t::STATE_SUCCEEDED, 30)) << loop.core().reason();
  const size_t after_plan = loop.rec->messages().size();
  const Eigen::VectorXd there = loop.measured();
  // Still holding the deadman: the arm stays where the plan left it (it settles within the goal
  // tolerance it was declared done at).
  loop.run(0.5);
  EXPECT_LT((loop.measured() - there).cwiseAbs().maxCoeff(), loop.core().config().goal_tolerance_rad);
  // Release, engage again: a new mapping epoch from the measured TCP.
  loop.op.set_clutch(false);
  loop.run(0.3);
  loop.op.set_clutch(true);
  loop.run(0.3);
  const Eigen::Vector3d tcp_before = loop.motion().model().forward_kinematics(loop.measured()).translation();
  // Then move the hand 5 cm along the base's x over a second: teleoperation works from here.
  for (int i = 1; i <= 50; ++i) {
    loop.op.set_offset(R.transpose() * Eigen::Vector3d(0.05 * i / 50.0, 0.03, 0));
    loop.run(0.02);
  }
  loop.run(1.0);
  const Eigen::Vector3d tcp_after = loop.motion().model().forward_kinematics(loop.measured()).translation();
  EXPECT_NEAR(tcp_after.x() - tcp_before.x(), 0.05, 0.005);
  EXPECT_NEAR(tcp_after.y() - tcp_before.y(), 0.0, 0.005);

  // The targets after the plan: every one near where the arm is (never the pre-plan target), and
  // no jump at the clutch edges.
  std::vector<target_t> targets;
  std::vector<follower_state_t> states;
  for (size_t i = after_plan; i < loop.rec->messages().size(); ++i) {
    const auto& m = loop.rec->messages()[i];
    if (m.channel == channel::kTarget) {
      target_t t;
      if (!decode_only(m.bytes.data(), m.bytes.size(), t)) targets.push_back(t);
    }
  }
  ASSERT_GT(targets.size(), 50u);
  const Eigen::Vector3d plan_end = loop.motion().model().forward_kinematics(there).translation();
  EXPECT_LT((to_isometry(targets.front().tcp_target).translation() - plan_end).norm(), 0.003)
      << "the first target after the plan is not where the plan left the arm";
  double edge_jump = 0;
  int edges = 0;
  for (size_t i = 1; i < targets.size(); ++i)
    if (targets[i].clutch_engaged != targets[i - 1].clutch_engaged || targets[i].mapping_epoch != targets[i - 1].mapping_epoch) {
      ++edges;
      edge_jump = std::max(
          edge_jump,
          (to_isometry(targets[i].tcp_target).translation() - to_isometry(targets[i - 1].tcp_target).translation()).norm());
    }
  EXPECT_GE(edges, 1);
  EXPECT_LE(edge_jump, 1e-9);
  // And the commands never step faster than the velocity limits allow across the hand-overs.
  double v = 0, a = 0;
  expect_commands_within_limits(loop, &v, &a);
  EXPECT_EQ(loop.contacts, 0) << loop.first_contact;
}

TEST(PlannedMotionRefusal, AGoalInCollisionIsRefusedAndNothingMoves) {
  PlannedLoop loop("arm7");
  const auto& model = loop.motion().model();
  const CollisionChecker& checker = loop.motion().collision();
  uint64_t rng = 5;
  Eigen::VectorXd bad(model.num_joints());
  for (int trial = 0; trial < 5000; ++trial) {
    for (int j = 0; j < bad.size(); ++j) {
      const auto& l = model.joint_limits()[static_cast<size_t>(j)];
      bad[j] = l.lower + (l.upper - l.lower) * uniform01(rng);
    }
    if (checker.check(bad).min_distance_m < 0) break;
  }
  const Eigen::VectorXd start = loop.measured();
  const size_t before = loop.rec->messages().size();
  loop.request_joints(bad, "into the table");
  ASSERT_TRUE(loop.run_until_state(plan_status_t::STATE_FAILED, 0.1));
  EXPECT_EQ(+loop.core().status(0).failure, +plan_status_t::FAILURE_GOAL_IN_COLLISION);
  EXPECT_NE(loop.core().reason().find("goal:"), std::string::npos) << loop.core().reason();
  loop.run(1.0);
  int joint_targets = 0, failed_status = 0;
  for (size_t i = before; i < loop.rec->messages().size(); ++i) {
    const auto& m = loop.rec->messages()[i];
    joint_targets += m.channel == channel::kJointTarget;
    if (m.channel == channel::kPlan) {
      plan_status_t s;
      if (!decode_only(m.bytes.data(), m.bytes.size(), s) && s.state == plan_status_t::STATE_FAILED) ++failed_status;
    }
  }
  EXPECT_EQ(joint_targets, 0);
  EXPECT_GE(failed_status, 1) << "the failure must be on the bus (TETHER_PLAN), not only in the planner";
  EXPECT_LT((loop.measured() - start).cwiseAbs().maxCoeff(), 1e-4);
}

}  // namespace

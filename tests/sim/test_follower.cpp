// The MuJoCo follower core: who may command it, what it does when commands stop, determinism,
// and the task's success predicate.
#include <gtest/gtest.h>
#include <mujoco/mujoco.h>

#include "common/decode.hpp"
#include "tests/sim/follower_fixture.hpp"

using namespace tether;
using namespace tether::testing;

namespace {
joint_command_t gate_cmd(const std::string& owner, int64_t lease, int64_t seq, int64_t expiry = 0) {
  joint_command_t c{};
  c.owner = owner;
  c.lease_id = lease;
  c.seq = seq;
  c.lease_expiry_utime = expiry;
  c.joint_names = {"a", "b"};
  c.num_joints = 2;
  return c;
}
using V = CommandGate::Verdict;
}  // namespace

TEST(CommandGate, OneOwnerAtATimeUntilItsLeaseLapses) {
  CommandGate g({"a", "b"});
  const Micros stale = 6000;
  EXPECT_EQ(g.check(gate_cmd("servo1", 7, 0), 1000, stale, "servo1"), V::kTakeover);
  EXPECT_EQ(g.check(gate_cmd("servo1", 7, 1), 2000, stale, "servo1"), V::kAccepted);
  EXPECT_EQ(g.check(gate_cmd("servo2", 9, 0), 3000, stale, "servo1"), V::kNotAnnounced);
  EXPECT_EQ(g.check(gate_cmd("servo1", 8, 0), 3000, stale, "servo1"), V::kNotOwner);  // same name, new lease
  EXPECT_EQ(g.check(gate_cmd("servo1", 7, 1), 3000, stale, "servo1"), V::kSeqNotIncreasing);
  EXPECT_EQ(g.check(gate_cmd("servo1", 8, 1), 2000 + stale, stale, "servo1"), V::kNotOwner);  // still alive at the edge
  EXPECT_EQ(g.check(gate_cmd("servo1", 8, 2), 2001 + stale, stale, "servo1"), V::kTakeover);  // lapsed: take over
  EXPECT_EQ(g.lease_id(), 8);
}

TEST(CommandGate, OnlyTheAnnouncedHolderTakesTheLeaseAndANewAnnouncementMovesItAtOnce) {
  CommandGate g({"a", "b"});
  const Micros stale = 6000;
  EXPECT_EQ(g.check(gate_cmd("servo1", 7, 0), 1000, stale, ""), V::kNotAnnounced);  // nothing announced
  EXPECT_FALSE(g.has_owner());
  EXPECT_EQ(g.check(gate_cmd("servo1", 7, 0), 1000, stale, "servo1"), V::kTakeover);
  // A lapse does not hand the arm to whoever publishes next: servo2 is not announced.
  EXPECT_EQ(g.check(gate_cmd("servo2", 9, 0), 1000 + 10 * stale, stale, "servo1"), V::kNotAnnounced);
  EXPECT_EQ(g.owner(), "servo1");
  // The authority names servo2 (servo1 restarted as servo2): servo1's commands stop counting,
  // servo2's first command takes the lease without waiting for servo1's to go stale.
  EXPECT_EQ(g.check(gate_cmd("servo2", 9, 0), 1000 + 10 * stale + 1, stale, "servo2"), V::kTakeover);
  EXPECT_EQ(g.check(gate_cmd("servo1", 7, 1), 1000 + 10 * stale + 2, stale, "servo2"), V::kNotAnnounced);
}

TEST(CommandGate, ACopiedLeaseWithAHugeSeqIsRefusedAndDoesNotLockTheServoOut) {
  CommandGate g({"a", "b"});
  const Micros stale = 6000;
  Micros t = 1000;
  for (int64_t k = 0; k < 10; ++k, t += 2000) ASSERT_NE(g.check(gate_cmd("servo1", 7, k), t, stale, "servo1"), V::kNotAnnounced);
  // A forger copies owner and lease from the bus and numbers its command past everything.
  EXPECT_EQ(g.check(gate_cmd("servo1", 7, INT64_MAX), t, stale, "servo1"), V::kSeqJump);
  EXPECT_EQ(g.check(gate_cmd("servo1", 7, 10 + 1000), t + 1, stale, "servo1"), V::kSeqJump);
  EXPECT_EQ(g.last_seq(), 9);
  // The real servo goes on as before.
  EXPECT_EQ(g.check(gate_cmd("servo1", 7, 10), t + 2000, stale, "servo1"), V::kAccepted);
  // A real gap (lost packets over 40 ms at 500 Hz) is within what the owner could have sent.
  EXPECT_EQ(g.check(gate_cmd("servo1", 7, 30), t + 42000, stale, "servo1"), V::kAccepted);
}

TEST(CommandGate, ExpiredLeasesAndWrongJointsAreRejected) {
  CommandGate g({"a", "b"});
  EXPECT_EQ(g.check(gate_cmd("s", 1, 0, 500), 1000, 6000, "s"), V::kExpired);
  auto c = gate_cmd("s", 1, 0);
  c.joint_names = {"b", "a"};
  EXPECT_EQ(g.check(c, 1000, 6000, "s"), V::kJointMismatch);
  EXPECT_FALSE(g.has_owner());
  EXPECT_EQ(g.check(gate_cmd("s", 1, 0, 5000), 1000, 6000, "s"), V::kTakeover);
  EXPECT_EQ(g.check(gate_cmd("t", 2, 0), 5001, 60000, "t"), V::kTakeover);  // s's lease expired at 5000
}

TEST(Follower, HoldsHomeWithoutCommands) {
  MujocoFollower f(shipped_follower_config());
  const auto home = f.measured_positions();
  f.advance_to(1'000'000);
  EXPECT_EQ(f.steps(), 1000);
  const auto q = f.measured_positions();
  for (size_t i = 0; i < q.size(); ++i) EXPECT_NEAR(q[i], home[i], 2e-3) << f.joint_names()[i];
  EXPECT_EQ(f.mode(), +follower_state_t::MODE_IDLE);
  const follower_state_t s = f.state(1'000'000);
  EXPECT_FALSE(validate(s)) << validate(s)->text;
  EXPECT_NEAR(s.tcp_pose.position[0], 0.45, 5e-3);
  EXPECT_NEAR(s.tcp_pose.position[2], 0.25, 5e-3);
}

TEST(Follower, RejectsASecondOwnerAndCountsIt) {
  MujocoFollower f(shipped_follower_config());
  auto q = f.measured_positions();
  Micros t = 0;
  for (int k = 0; k < 50; ++k) {
    t += 2000;
    q[0] += 0.002;
    authorize(f, "servoA", t);
    EXPECT_EQ(f.apply_command(position_command(f, "servoA", 1, k, q, 1.0, t), t), k ? V::kAccepted : V::kTakeover);
    f.advance_to(t);
  }
  auto intruder = q;
  intruder[0] = -1.0;  // would swing joint1 the other way
  t += 1000;
  EXPECT_EQ(f.apply_command(position_command(f, "servoB", 2, 0, intruder, 0.0, t), t), V::kNotAnnounced);
  EXPECT_EQ(f.rejected(), 1);
  f.advance_to(t + 1000);
  EXPECT_EQ(f.state(t).accepted_owner, "servoA");
  EXPECT_EQ(f.state(t).rejected_commands, 1);
  EXPECT_GT(f.measured_positions()[0], 0.05);  // still where A sent it
}

TEST(Follower, StaleCommandsHoldTheMeasuredPositionWithinOnePeriodAndDoNotDrift) {
  FollowerConfig cfg = shipped_follower_config();
  MujocoFollower f(cfg);
  const Micros period = 2000, timeout = cfg.stale_timeout_us();
  ASSERT_EQ(timeout, 3 * period);
  auto q = f.measured_positions();
  Micros t = 0;
  for (int k = 0; k < 500; ++k) {  // joint1 at 0.5 rad/s for 1 s
    t += period;
    q[0] += 0.5 * 2e-3;
    authorize(f, "servo", t);
    f.apply_command(position_command(f, "servo", 1, k, q, 1.0, t), t);
    f.advance_to(t);
  }
  const Micros last = t;
  ASSERT_EQ(f.mode(), +follower_state_t::MODE_FOLLOWING);
  Micros switched = -1;
  while (t < last + timeout + 5 * period) {
    t += 1000;
    f.advance_to(t);
    if (switched < 0 && f.mode() == follower_state_t::MODE_HOLD_STALE) switched = t;
  }
  ASSERT_GT(switched, 0) << "never held";
  EXPECT_GT(switched, last + timeout);
  EXPECT_LE(switched, last + timeout + period) << "held later than one period after the timeout";
  EXPECT_EQ(f.stale_holds(), 1);
  const double at_hold = f.measured_positions()[0];
  f.advance_to(last + 500'000);
  const double settled = f.measured_positions()[0];
  f.advance_to(last + 2'500'000);
  EXPECT_LT(std::abs(settled - at_hold), 0.02) << "moved on after the hold";
  EXPECT_LT(std::abs(f.measured_positions()[0] - settled), 1e-4) << "drifts while holding";
  EXPECT_LT(std::abs(f.state(t).velocity[0]), 1e-3);
}

TEST(Follower, SameSeedAndCommandsGiveABitwiseIdenticalStateStream) {
  auto run = [](int64_t seed) {
    MujocoFollower f(shipped_follower_config());
    f.reset(seed, "ep", 0);
    std::vector<uint8_t> stream, buf;
    auto q = f.measured_positions();
    for (int k = 0; k < 400; ++k) {
      const Micros t = 2000 * (k + 1);
      q[1] += 0.0005;
      q[3] -= 0.0005;
      authorize(f, "servo", t);
      f.apply_command(position_command(f, "servo", 1, k, q, k < 200 ? 1.0 : 0.3, t), t);
      f.advance_to(t);
      encode_into(f.state(t), buf);
      stream.insert(stream.end(), buf.begin(), buf.end());
      encode_into(f.task(t), buf);
      stream.insert(stream.end(), buf.begin(), buf.end());
    }
    return stream;
  };
  const auto a = run(11), b = run(11), c = run(12);
  EXPECT_EQ(a, b);
  EXPECT_NE(a, c);
}

TEST(Follower, ResetDrawsTheCubeFromTheDeclaredRegion) {
  FollowerConfig cfg = shipped_follower_config();
  MujocoFollower f(cfg);
  std::set<double> xs;
  for (int seed = 0; seed < 50; ++seed) {
    f.reset(seed, "ep" + std::to_string(seed), 0);
    const task_state_t t = f.task(0);
    EXPECT_GE(t.object_pose.position[0], cfg.cube_x_min_m);
    EXPECT_LE(t.object_pose.position[0], cfg.cube_x_max_m);
    EXPECT_GE(t.object_pose.position[1], cfg.cube_y_min_m);
    EXPECT_LE(t.object_pose.position[1], cfg.cube_y_max_m);
    EXPECT_NEAR(t.object_pose.position[2], 0.02, 1e-9);
    EXPECT_EQ(t.seed, seed);
    EXPECT_EQ(t.phase, +task_state_t::PHASE_RESET);
    xs.insert(t.object_pose.position[0]);
  }
  EXPECT_EQ(xs.size(), 50u);
}

namespace {
task_state_t run_pick_place(const std::string& robot, int64_t seed, bool into_goal, bool* saw_grasp, bool* saw_transport) {
  MujocoFollower f(shipped_follower_config(robot));
  f.reset(seed, "ep", 0);
  const task_state_t start = f.task(0);
  const Eigen::Isometry3d cube = to_isometry(start.object_pose);
  const double yaw = std::atan2(cube.linear()(1, 0), cube.linear()(0, 0));
  Eigen::Vector2d drop(start.goal_pose.position[0], start.goal_pose.position[1]);
  if (!into_goal) drop += Eigen::Vector2d(0.0, 0.2);  // 0.2 m beside the goal
  ScriptedArm arm(f);
  Micros now = 0;
  arm.run(pick_and_place(cube.translation(), yaw, drop), now, [&] {
    const task_state_t t = f.task(now);
    *saw_grasp = *saw_grasp || t.grasp_detected;
    *saw_transport = *saw_transport || t.phase == task_state_t::PHASE_TRANSPORT;
  });
  // Hold the retreat pose for 1.5 s so the success predicate can see the cube at rest.
  arm.run({{Eigen::Vector3d(drop.x(), drop.y(), 0.15), 0.0, 1.0, 1.5}}, now);
  return f.task(now);
}
}  // namespace

TEST(Follower, ScriptedPickAndPlaceIntoTheGoalSucceeds) {
  for (const std::string robot : {"arm7", "arm6"}) {
    bool grasp = false, transport = false;
    const task_state_t t = run_pick_place(robot, 3, true, &grasp, &transport);
    EXPECT_TRUE(grasp) << robot;
    EXPECT_TRUE(transport) << robot;
    EXPECT_TRUE(t.object_in_goal) << robot << " cube at " << t.object_pose.position[0] << ", " << t.object_pose.position[1];
    EXPECT_TRUE(t.success) << robot;
    EXPECT_EQ(t.phase, +task_state_t::PHASE_PLACED) << robot;
  }
}

TEST(Follower, DroppingTheCubeBesideTheGoalFails) {
  bool grasp = false, transport = false;
  const task_state_t t = run_pick_place("arm7", 3, false, &grasp, &transport);
  EXPECT_TRUE(grasp);
  EXPECT_FALSE(t.object_in_goal);
  EXPECT_FALSE(t.success);
  EXPECT_EQ(t.phase, +task_state_t::PHASE_DROPPED);
}

// A closed gripper holds the cube: a lifted cube held still for 10 s stays where the fingers hold
// it. MuJoCo's default pyramidal friction cone lets a soft contact creep under load (measured:
// 25 mm in these 10 s through a 6.6 N grasp), which made every demonstration's carry time part of the
// task: a slower policy carried the cube until it slid out.
TEST(Follower, AHeldCubeDoesNotSlipOutOfTheGrasp) {
  for (const std::string robot : {"arm7", "arm6"}) {
    MujocoFollower f(shipped_follower_config(robot));
    f.reset(3, "ep", 0);
    const task_state_t start = f.task(0);
    const Eigen::Isometry3d cube = to_isometry(start.object_pose);
    const double yaw = std::atan2(cube.linear()(1, 0), cube.linear()(0, 0));
    const Eigen::Vector3d c = cube.translation();
    ScriptedArm arm(f);
    Micros now = 0;
    arm.run({{{c.x(), c.y(), 0.15}, yaw, 1.0, 1.2},
             {c, yaw, 1.0, 0.8},
             {c, yaw, 0.0, 0.5},
             {c, yaw, 0.0, 0.3},
             {{c.x(), c.y(), 0.15}, yaw, 0.0, 0.8},
             {{c.x(), c.y(), 0.15}, yaw, 0.0, 0.5}},
            now);
    const auto cube_below_tcp = [&] {
      const task_state_t t = f.task(now);
      return f.state(now).tcp_pose.position[2] - t.object_pose.position[2];
    };
    const double lifted = cube_below_tcp();
    EXPECT_GT(f.task(now).object_pose.position[2], 0.1) << robot << ": the cube was not lifted";
    arm.run({{{c.x(), c.y(), 0.15}, yaw, 0.0, 10.0}}, now);
    EXPECT_NEAR(cube_below_tcp(), lifted, 0.0005) << robot << ": the cube slid in the closed fingers";
  }
}

TEST(Follower, BadConfigsFailWithOneLineReasons) {
  auto error = [](FollowerConfig c) -> std::string {
    try {
      MujocoFollower f(c);
    } catch (const std::exception& e) {
      return e.what();
    }
    return "";
  };
  FollowerConfig c = shipped_follower_config();
  c.scene = "/nonexistent/scene.xml";
  EXPECT_NE(error(c).find("no such scene file"), std::string::npos);
  c = shipped_follower_config();
  c.cube_body = "ball";
  EXPECT_NE(error(c).find("scene has no cube body 'ball'"), std::string::npos);
  c = shipped_follower_config();
  c.robot_config = "/nonexistent/robot.toml";
  EXPECT_NE(error(c).find("cannot read config"), std::string::npos);
}

// The follower checks authority itself: a position command from the right owner moves nothing
// unless ACTIVE/DEGRADED was heard within the authority timeout, and REVOKED stops the arm.
TEST(FollowerAuthority, PositionCommandsWithoutRecentActiveAuthorityAreRefusedAndHeld) {
  FollowerConfig cfg = shipped_follower_config();
  MujocoFollower f(cfg);
  const auto home = f.measured_positions();
  auto q = home;
  q[0] += 0.004;
  Micros t = 2000;
  f.on_lease("servo", t, t);  // the lease is announced, but no authority heard
  EXPECT_EQ(f.apply_command(position_command(f, "servo", 1, 0, q, 1.0, t), t), V::kNoAuthority);
  f.on_authority(authority_t::STATE_HOLD, t, t);
  EXPECT_EQ(f.apply_command(position_command(f, "servo", 1, 1, q, 1.0, t), t), V::kNoAuthority);
  f.advance_to(t + 100'000);
  EXPECT_NEAR(f.measured_positions()[0], home[0], 1e-3);
  EXPECT_EQ(f.refused_no_authority(), 2);

  // ACTIVE, then silence: once the authority has not been heard for the timeout, the arm holds
  // where it is by itself, and later position commands are refused.
  t += 100'000;
  for (int k = 2; k < 100; ++k, t += 2000) {
    q[0] += 0.001;
    authorize(f, "servo", t);
    ASSERT_NE(f.apply_command(position_command(f, "servo", 1, k, q, 1.0, t), t), V::kNoAuthority);
    f.advance_to(t);
  }
  ASSERT_EQ(f.mode(), +follower_state_t::MODE_FOLLOWING);
  const Micros last_heard = t - 2000;
  for (int k = 100; k < 200; ++k, t += 2000) {  // the servo goes on, the authority is silent
    q[0] += 0.001;
    f.on_lease("servo", t, t);
    f.apply_command(position_command(f, "servo", 1, k, q, 1.0, t), t);
    f.advance_to(t);
  }
  EXPECT_EQ(f.mode(), +follower_state_t::MODE_HOLD_NO_AUTHORITY);
  EXPECT_EQ(f.state(t).mode, +follower_state_t::MODE_HOLD_NO_AUTHORITY);
  const double held = f.measured_positions()[0];
  // Joint 1 stopped near where it was at the timeout, not 0.1 rad on where the commands went.
  EXPECT_LT(q[0] - held, 0.08);
  EXPECT_GE(f.refused_no_authority(), 40);
  (void)last_heard;
  // A replayed ACTIVE (its own stamp a second old) is not permission.
  f.on_authority(authority_t::STATE_ACTIVE, t - 1'000'000, t);
  EXPECT_FALSE(f.motion_authorized(t));
  EXPECT_EQ(f.stale_authority(), 1);
}

TEST(FollowerAuthority, RevokedStopsTheArmAtOnceEvenIfTheOwnerKeepsCommanding) {
  MujocoFollower f(shipped_follower_config());
  auto q = f.measured_positions();
  Micros t = 2000;
  for (int k = 0; k < 200; ++k, t += 2000) {  // joint1 at 0.5 rad/s
    q[0] += 0.001;
    authorize(f, "servo", t);
    f.apply_command(position_command(f, "servo", 1, k, q, 1.0, t), t);
    f.advance_to(t);
  }
  authorize(f, "servo", t, authority_t::STATE_REVOKED);
  const double at_revoke = f.measured_positions()[0];
  for (int k = 200; k < 400; ++k, t += 2000) {  // a servo that ignores the revoke
    q[0] += 0.001;
    authorize(f, "servo", t, authority_t::STATE_REVOKED);
    EXPECT_EQ(f.apply_command(position_command(f, "servo", 1, k, q, 1.0, t), t), V::kNoAuthority);
    f.advance_to(t);
  }
  // Braking from 0.5 rad/s moves on by millimetres of joint angle, not the 0.2 rad commanded.
  EXPECT_LT(std::abs(f.measured_positions()[0] - at_revoke), 0.02);
  EXPECT_EQ(f.mode(), +follower_state_t::MODE_HOLD_NO_AUTHORITY);
}

// A legal command far from the current posture is not applied in one step: the control target
// moves at max_speed_factor x the URDF velocity limit, and the clamp is counted.
// Read-only (commissioning against a real arm, before it may move): configured, not a convention.
// The follower publishes state, and refuses every command, from the announced owner under ACTIVE
// authority included; the arm does not move and every refusal is counted.
TEST(FollowerReadOnly, ARealArmConnectedReadOnlyRefusesEveryCommandAndKeepsPublishingState) {
  Config text = Config::from_string("[follower]\nread_only = true\n");
  FollowerConfig cfg = FollowerConfig::from(text, ".");
  text.finish();
  const FollowerConfig shipped = shipped_follower_config();
  cfg.robot_config = shipped.robot_config;
  cfg.scene = shipped.scene;
  MujocoFollower f(cfg);
  const auto home = f.measured_positions();
  auto q = home;
  Micros t = 2000;
  int64_t states = 0;
  for (int k = 0; k < 500; ++k, t += 2000) {  // 1 s of a valid owner driving joint 1 by 0.5 rad
    q[0] = home[0] + 0.5 * k / 500.0;
    authorize(f, "servo", t);
    f.apply_command(position_command(f, "servo", 1, k, q, 0.0, t), t);
    for (auto mode : {joint_command_t::MODE_HOLD, joint_command_t::MODE_HOLD_MEASURED}) {
      joint_command_t hold =
          position_command(f, "servo", 1, 1000 + 2 * k + (mode == joint_command_t::MODE_HOLD ? 0 : 1), q, 0.0, t);
      hold.mode = mode;
      f.apply_command(hold, t);
    }
    f.advance_to(t);
    const follower_state_t s = f.state(t);
    states += s.num_joints == static_cast<int16_t>(home.size());
    ASSERT_NE(s.mode, +follower_state_t::MODE_FOLLOWING) << "k " << k;
  }
  EXPECT_EQ(states, 500) << "the state stream goes on";
  EXPECT_NEAR(f.measured_positions()[0], home[0], 1e-3) << "the arm moved";
  EXPECT_NEAR(f.state(t).gripper_opening, 1.0, 1e-2) << "the gripper closed";
  EXPECT_EQ(f.state(t).rejected_commands, 1500) << "every command refused and counted";
  EXPECT_EQ(f.state(t).mode, +follower_state_t::MODE_READ_ONLY);
  EXPECT_EQ(f.state(t).accepted_owner, "") << "nobody holds a read-only arm";
}

TEST(FollowerStepBound, AFarCommandIsSlewedAtTheVelocityBoundAndCounted) {
  FollowerConfig cfg = shipped_follower_config();
  MujocoFollower f(cfg);
  auto q = f.measured_positions();
  const double start = q[0];
  q[0] += 1.0;  // 1 rad away, inside the joint limits
  Micros t = 2000;
  authorize(f, "servo", t);
  ASSERT_EQ(f.apply_command(position_command(f, "servo", 1, 0, q, 1.0, t), t), V::kTakeover);
  for (int k = 1; k <= 50; ++k) {  // the same far command at 500 Hz for 0.1 s
    t += 2000;
    authorize(f, "servo", t);
    ASSERT_EQ(f.apply_command(position_command(f, "servo", 1, k, q, 1.0, t), t), V::kAccepted);
    f.advance_to(t);
  }
  // joint1's velocity limit is 1.483 rad/s: in 0.1 s the target moved at most 0.22 rad.
  const double bound = cfg.max_speed_factor * 1.483 * 0.1 + 0.01;
  EXPECT_LT(f.data()->ctrl[0] - start, bound);
  EXPECT_LT(f.measured_positions()[0] - start, bound);
  EXPECT_GT(f.measured_positions()[0] - start, 0.05);  // it does move towards the command
  EXPECT_GE(f.clamped_steps(), 99);
}

TEST(FollowerStepBound, ACommandPastTheJointLimitStopsAtTheLimit) {
  MujocoFollower f(shipped_follower_config());
  auto q = f.measured_positions();
  q[1] = 50.0;  // finite, far past joint2's 2.094 rad limit
  Micros t = 2000;
  for (int k = 0; k < 1000; ++k, t += 2000) {
    authorize(f, "servo", t);
    f.apply_command(position_command(f, "servo", 1, k, q, 1.0, t), t);
    f.advance_to(t);
  }
  EXPECT_LE(f.data()->ctrl[1], 2.094 + 1e-9);
  EXPECT_LT(f.measured_positions()[1], 2.094 + 0.02);
}

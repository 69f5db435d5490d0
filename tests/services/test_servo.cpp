// The servo core: tracking and ramp-in, HOLD/REVOKED, stale targets, singularity, joint limits,
// collision (table), two servos, delayed feedback.
#include <gtest/gtest.h>

#include <deque>
#include <fcl/geometry/shape/box.h>

#include "common/frames.hpp"
#include "services/servo/servo.hpp"

using namespace tether;

namespace {

std::string urdf(const std::string& robot) {
  return std::string(TETHER_SOURCE_DIR) + "/sim/models/" + robot + "/" + robot + ".urdf";
}

Eigen::VectorXd home(const std::string& robot) {
  if (robot == "arm7") return (Eigen::VectorXd(7) << 0, 0.43, 0, 1.955, 0, 0.757, 0).finished();
  return (Eigen::VectorXd(6) << -0.302, 0.387, 1.526, 2.799, 1.571, 1.268).finished();
}

std::vector<Obstacle> table() {
  Obstacle t;
  t.name = "table";
  t.geometry = std::make_shared<fcl::Boxd>(1.8, 1.8, 0.04);
  t.pose.translation() = Eigen::Vector3d(0.3, 0, -0.02);
  return {t};
}

// A follower state of `model` at joint positions q (seq and stamp left to stamped()).
follower_state_t state_at(const RobotModel& model, const Eigen::VectorXd& q) {
  follower_state_t s{};
  s.num_joints = static_cast<int16_t>(q.size());
  s.joint_names = model.joint_names();
  s.position.assign(q.data(), q.data() + q.size());
  return s;
}

// A follower state as the follower sends it: the next seq of one stream, stamped now.
follower_state_t stamped(follower_state_t s, Micros now) {
  static int64_t seq = 0;
  s.seq = ++seq;
  s.trace.utime_state = now;
  return s;
}

// An authority message as the authority sends it: evaluated now.
authority_t stamped(authority_t a, Micros now) {
  a.utime = now;
  return a;
}

// The authority's announcement that `holder` holds the command lease.
command_lease_t lease_for(const std::string& holder, Micros now) {
  command_lease_t l{};
  l.utime = now;
  l.service = "servo";
  l.holder = holder;
  l.num_instances = 1;
  return l;
}

// An ideal follower (optionally late by `delay` cycles) around one servo.
struct Loop {
  Loop(const std::string& robot, bool with_table = false, ServoConfig cfg = {})
      : model(RobotModel::load_urdf_file(urdf(robot))),
        checker(with_table ? std::make_unique<CollisionChecker>(model, table()) : nullptr),
        servo(model, checker.get(), cfg, "servo", 100) {
    q = home(robot);
    feed_state();
    grant(1);
  }
  void feed_state() {
    follower_state_t s{};
    s.num_joints = static_cast<int16_t>(q.size());
    s.joint_names = model.joint_names();
    s.position.assign(q.data(), q.data() + q.size());
    servo.on_state(stamped(s, now), now);
  }
  void grant(int64_t epoch, int8_t state = authority_t::STATE_ACTIVE, double scale = 1.0) {
    authority_t a{};
    a.state = state;
    a.scale = scale;
    a.grant_epoch = epoch;
    a.since_utime = now;
    servo.on_authority(stamped(a, now), now);
    auth = a;
  }
  void target(const Eigen::Isometry3d& T, double gripper = 1.0) {
    target_t t{};
    t.trace.utime_mapped = now;
    t.tcp_target = to_pose(T);
    t.tcp_target_raw = t.tcp_target;
    t.gripper_opening = gripper;
    t.clutch_engaged = true;
    servo.on_target(t, now);
    last_target = t;
  }
  // One servo cycle: keep target and authority fresh, step, apply to the follower.
  joint_command_t cycle(bool refresh = true) {
    now += 2000;
    if (refresh) {
      last_target.trace.utime_mapped = now;
      servo.on_target(last_target, now);
      servo.on_authority(stamped(auth, now), now);
    }
    auto c = servo.step(now);
    EXPECT_TRUE(c.has_value());
    history.push_back(Eigen::Map<const Eigen::VectorXd>(c->position.data(), c->position.size()));
    if (history.size() > static_cast<size_t>(delay)) {
      q = history.front();
      history.pop_front();
    }
    feed_state();
    return *c;
  }
  Eigen::Isometry3d tcp() const { return model.forward_kinematics(q); }
  RobotModel model;
  std::unique_ptr<CollisionChecker> checker;
  Servo servo;
  Eigen::VectorXd q;
  Micros now = 1'000'000;
  authority_t auth{};
  target_t last_target{};
  std::deque<Eigen::VectorXd> history;
  int delay = 0;
};

}  // namespace

TEST(Servo, TracksATargetAndRampsInAfterTheGrant) {
  Loop l("arm7");
  Eigen::Isometry3d goal = l.tcp();
  goal.translation() += Eigen::Vector3d(0.1, 0.05, -0.05);
  l.target(goal);
  double first_steps = 0;
  Eigen::VectorXd prev = l.q;
  for (int k = 0; k < 10; ++k) {
    l.cycle();
    first_steps = std::max(first_steps, (l.q - prev).cwiseAbs().maxCoeff());
    prev = l.q;
  }
  EXPECT_LT(first_steps, 0.002) << "the first steps after a grant are ramped, never a jump";
  double max_speed = 0;
  Eigen::Vector3d p_prev = l.tcp().translation();
  for (int k = 0; k < 1500; ++k) {
    const auto c = l.cycle();
    EXPECT_EQ(c.mode, +joint_command_t::MODE_POSITION);
    max_speed = std::max(max_speed, (l.tcp().translation() - p_prev).norm() / 0.002);
    p_prev = l.tcp().translation();
  }
  EXPECT_LT((l.tcp().translation() - goal.translation()).norm(), 1e-3);
  EXPECT_LT(rotation_distance_rad(Eigen::Quaterniond(l.tcp().linear()), Eigen::Quaterniond(goal.linear())), 1e-3);
  EXPECT_LE(max_speed, 0.5 * 1.01);
}

TEST(Servo, HoldsWithoutAuthorityAndRevokedHoldsTheMeasuredPosition) {
  Loop l("arm7");
  Eigen::Isometry3d goal = l.tcp();
  goal.translation().x() += 0.1;
  l.target(goal);
  for (int k = 0; k < 200; ++k) l.cycle();
  l.grant(1, authority_t::STATE_HOLD, 0.0);
  const auto h1 = l.cycle();
  const auto h2 = l.cycle();
  EXPECT_EQ(h1.mode, +joint_command_t::MODE_HOLD);
  EXPECT_EQ(h1.position, h2.position) << "HOLD holds the last approved command";
  EXPECT_TRUE(h1.limiting & joint_command_t::LIMIT_AUTHORITY);
  // REVOKED: hold where the arm really is, even if the command was elsewhere.
  follower_state_t s{};
  s.num_joints = 7;
  s.joint_names = l.model.joint_names();
  Eigen::VectorXd moved = l.q;
  moved[0] += 0.01;
  s.position.assign(moved.data(), moved.data() + 7);
  l.servo.on_state(stamped(s, l.now), l.now);
  l.grant(1, authority_t::STATE_REVOKED, 0.0);
  l.now += 2000;
  l.servo.on_authority(stamped(l.auth, l.now), l.now);
  const auto r = *l.servo.step(l.now);
  EXPECT_EQ(r.mode, +joint_command_t::MODE_HOLD_MEASURED);
  EXPECT_DOUBLE_EQ(r.position[0], moved[0]);
  EXPECT_EQ(r.scale_authority, 0.0);
  // Silence on TETHER_AUTHORITY is REVOKED too.
  l.grant(2);
  l.now += 200'000;
  EXPECT_EQ(l.servo.step(l.now)->mode, +joint_command_t::MODE_HOLD_MEASURED);
}

TEST(Servo, StaleOrPreGrantTargetsAreNotFollowed) {
  Loop l("arm7");
  Eigen::Isometry3d goal = l.tcp();
  goal.translation().x() += 0.1;
  l.target(goal);
  l.now += 150'000;  // the target is 150 ms old
  l.servo.on_authority(stamped(l.auth, l.now), l.now);
  EXPECT_EQ(l.servo.step(l.now)->mode, +joint_command_t::MODE_HOLD);
  // A fresh grant: a target computed before it must not be followed.
  l.grant(2);
  l.last_target.trace.utime_mapped = l.now - 1000;
  l.servo.on_target(l.last_target, l.now);
  EXPECT_EQ(l.servo.step(l.now)->mode, +joint_command_t::MODE_HOLD);
}

class ServoSingularity : public ::testing::TestWithParam<std::string> {};

TEST_P(ServoSingularity, SweepingTowardFullStretchStaysBoundedAndCanLeave) {
  // Elbow singularity: a target far beyond reach pulls the arm straight.
  Loop l(GetParam());
  Eigen::Isometry3d far = l.tcp();
  far.translation() = Eigen::Vector3d(1.6, 0.0, 0.4);
  l.target(far);
  double max_cond = 0, max_rate_ratio = 0;
  Eigen::VectorXd prev = l.q;
  for (int k = 0; k < 2000; ++k) {
    const auto c = l.cycle();
    for (double v : c.position) ASSERT_TRUE(std::isfinite(v));
    max_cond = std::max(max_cond, c.condition_number);
    for (int i = 0; i < l.q.size(); ++i)
      max_rate_ratio = std::max(max_rate_ratio, std::abs(l.q[i] - prev[i]) / 0.002 / l.model.joint_limits()[i].velocity);
    prev = l.q;
  }
  std::printf("%s: max condition number %.1f approaching full stretch\n", GetParam().c_str(), max_cond);
  EXPECT_LE(max_rate_ratio, 1.0 + 1e-9) << "a joint exceeded its velocity limit";
  EXPECT_LT(max_cond, 30 * 1.2) << "the halt at 30 did not hold";
  // And leave: a reachable target back near home must be reached.
  Eigen::Isometry3d back = l.model.forward_kinematics(home(GetParam()));
  l.target(back);
  for (int k = 0; k < 2500; ++k) l.cycle();
  EXPECT_LT((l.tcp().translation() - back.translation()).norm(), 0.01) << "could not leave the singular region";
}

TEST_P(ServoSingularity, StartingAtASingularPoseMotionThatLowersTheConditionNumberIsFree) {
  Loop l(GetParam());
  // Straight up (arm7) / straight out (arm6) at zero: fully singular.
  l.q = Eigen::VectorXd::Zero(l.model.num_joints());
  if (GetParam() == "arm6") l.q[1] = 0.0;
  Servo fresh(l.model, nullptr, {}, "servo2", 101);
  follower_state_t s{};
  s.num_joints = static_cast<int16_t>(l.q.size());
  s.joint_names = l.model.joint_names();
  s.position.assign(l.q.data(), l.q.data() + l.q.size());
  fresh.on_state(stamped(s, l.now), l.now);
  authority_t a{};
  a.state = authority_t::STATE_ACTIVE;
  a.scale = 1;
  a.grant_epoch = 1;
  a.since_utime = l.now;
  fresh.on_authority(stamped(a, l.now), l.now);
  Eigen::Isometry3d goal = l.model.forward_kinematics(l.q);
  goal.translation() += Eigen::Vector3d(0.15, 0.05, -0.25);
  target_t t{};
  t.tcp_target = to_pose(goal);
  t.tcp_target_raw = t.tcp_target;
  double first_cond = -1, last_cond = 0;
  Eigen::VectorXd q = l.q;
  for (int k = 0; k < 2500; ++k) {
    l.now += 2000;
    t.trace.utime_mapped = l.now;
    fresh.on_target(t, l.now);
    fresh.on_authority(stamped(a, l.now), l.now);
    const auto c = *fresh.step(l.now);
    if (first_cond < 0) first_cond = c.condition_number;
    last_cond = c.condition_number;
    q = Eigen::Map<const Eigen::VectorXd>(c.position.data(), c.position.size());
    s.position = c.position;
    fresh.on_state(stamped(s, l.now), l.now);
  }
  EXPECT_GT(first_cond, 30);
  EXPECT_LT(last_cond, 17);
  EXPECT_LT((l.model.forward_kinematics(q).translation() - goal.translation()).norm(), 0.01);
}

TEST_P(ServoSingularity, WristSweepThroughTheWristSingularityStaysBoundedAndReturns) {
  // The target path is the TCP of the home pose with the wrist joint swept from its home value
  // through 0 and back (arm7: joint 6, where joints 5 and 7 align; arm6: joint 5, where joints 4
  // and 6 align), so the servo must pass the wrist singularity.
  Loop l(GetParam());
  const int wrist = GetParam() == "arm7" ? 5 : 4;
  const Eigen::VectorXd q0 = home(GetParam());
  double max_cond = 0, max_rate_ratio = 0, min_wrist = 1e9;
  Eigen::VectorXd prev = l.q;
  for (int k = 0; k < 4000; ++k) {
    Eigen::VectorXd qp = q0;
    qp[wrist] = q0[wrist] * std::cos(M_PI * k / 2000.0);  // home -> 0 -> -home -> 0 -> home
    l.target(l.model.forward_kinematics(qp));
    const auto c = l.cycle();
    for (double v : c.position) ASSERT_TRUE(std::isfinite(v));
    max_cond = std::max(max_cond, c.condition_number);
    min_wrist = std::min(min_wrist, std::abs(l.q[wrist]));
    for (int i = 0; i < l.q.size(); ++i)
      max_rate_ratio = std::max(max_rate_ratio, std::abs(l.q[i] - prev[i]) / 0.002 / l.model.joint_limits()[i].velocity);
    prev = l.q;
  }
  l.target(l.model.forward_kinematics(q0));
  for (int k = 0; k < 1500; ++k) l.cycle();
  std::printf("%s wrist sweep: max condition number %.1f, wrist joint came within %.3f rad of 0\n", GetParam().c_str(), max_cond,
              min_wrist);
  if (GetParam() == "arm7") {
    EXPECT_LT(min_wrist, 0.01) << "the redundant arm should pass through the wrist singularity";
  } else {
    // Not redundant: the servo halts at the condition-number threshold instead of crossing.
    EXPECT_LT(min_wrist, 0.25) << "the sweep did not get near the wrist singularity";
    EXPECT_GT(max_cond, 25);
  }
  EXPECT_LE(max_rate_ratio, 1.0 + 1e-9);
  EXPECT_LT(max_cond, 30 * 1.2);
  EXPECT_LT((l.tcp().translation() - l.model.forward_kinematics(q0).translation()).norm(), 0.01) << "could not return";
}

INSTANTIATE_TEST_SUITE_P(BothArms, ServoSingularity, ::testing::Values("arm7", "arm6"));

TEST(Servo, JointLimitSweepStopsAtTheLimitAndReleasesAtOnce) {
  Loop l("arm7");
  // Rotating the pointing-down tool about its own axis is joint 7 alone; ask for 3.5 rad.
  Eigen::Isometry3d goal = l.tcp();
  goal.linear() = goal.linear() * Eigen::AngleAxisd(3.5, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  // Go there in small target steps (an operator turning the wrist).
  const Eigen::Isometry3d start = l.tcp();
  bool limited = false;
  double max_j7 = -10;
  for (int k = 1; k <= 1500; ++k) {
    Eigen::Isometry3d T = start;
    T.linear() = start.linear() * Eigen::AngleAxisd(std::min(3.5, 3.5 * k / 1000.0), Eigen::Vector3d::UnitZ()).toRotationMatrix();
    l.target(T);
    const auto c = l.cycle();
    limited = limited || (c.limiting & joint_command_t::LIMIT_JOINT_POSITION);
    max_j7 = std::max(max_j7, l.q[6]);
  }
  const double upper = l.model.joint_limits()[6].upper;
  EXPECT_TRUE(limited);
  EXPECT_LE(max_j7, upper + 1e-12);
  EXPECT_GT(max_j7, upper - 0.1) << "never entered the margin";  // it slows asymptotically inside it
  // Turning back moves joint 7 off the limit at once.
  Eigen::Isometry3d back = start;
  back.linear() = start.linear() * Eigen::AngleAxisd(2.0, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  l.target(back);
  for (int k = 0; k < 50; ++k) l.cycle();
  EXPECT_LT(l.q[6], upper - 0.05);
}

// Event-driven stepping: a new target makes a step due only once the authority's verdict is at
// least as new as the target's sample, so a sample the authority revokes on cannot overtake the
// revoke; a repeated packet is no news; never twice at one instant; the timer's step clears it.
TEST(Servo, ATargetIsDueAtOnceOnlyAfterTheAuthoritysVerdictOnItsSampleAndARepeatIsNoNews) {
  Loop l("arm7");
  auto target_sampled_at = [&](Micros acquire) {
    target_t t = l.last_target;
    t.trace.utime_acquire = acquire;
    t.trace.utime_mapped = l.now;
    t.tcp_target = t.tcp_target_raw = to_pose(l.tcp());
    t.gripper_opening = 1;
    t.clutch_engaged = true;
    l.servo.on_target(t, l.now);
  };
  l.now += 1000;
  target_sampled_at(l.now);  // the last verdict was reached before this sample
  EXPECT_FALSE(l.servo.step_due(l.now)) << "commanded before the authority judged its sample";
  EXPECT_EQ(l.servo.awaited_verdicts(), 1);
  l.servo.on_authority(stamped(l.auth, l.now), l.now);  // the verdict on it
  EXPECT_TRUE(l.servo.step_due(l.now));
  ASSERT_TRUE(l.servo.step(l.now).has_value());
  EXPECT_FALSE(l.servo.step_due(l.now)) << "a step clears it";
  l.now += 1000;
  target_sampled_at(l.now - 1000);  // the same sample again: a repeated packet
  EXPECT_FALSE(l.servo.step_due(l.now)) << "a repeat is no news";
  target_sampled_at(l.now);
  l.servo.on_authority(stamped(l.auth, l.now), l.now);
  EXPECT_TRUE(l.servo.step_due(l.now));
  l.servo.step(l.now);
  target_sampled_at(l.now);  // news, covered, but a step was made at this instant already
  EXPECT_FALSE(l.servo.step_due(l.now));
  ServoConfig timer_only;
  timer_only.command_on_target = false;
  Loop t("arm7", false, timer_only);
  t.now += 1000;
  t.target(t.tcp());
  t.servo.on_authority(stamped(t.auth, t.now), t.now);
  EXPECT_FALSE(t.servo.step_due(t.now)) << "command_on_target = false leaves it to the timer";
}

TEST(Servo, ApproachIntoTheTableStopsAtTheHardDistanceAndRetreatIsFree) {
  Loop l("arm7", true);
  Eigen::Isometry3d down = l.tcp();
  down.translation().z() = -0.10;  // 10 cm into the table
  l.target(down);
  double min_d = 1e9;
  bool halted = false;
  std::string nearest;
  for (int k = 0; k < 2500; ++k) {
    const auto c = l.cycle();
    min_d = std::min(min_d, c.min_distance_m);
    halted = halted || (c.limiting & joint_command_t::LIMIT_COLLISION_HALT);
    nearest = c.nearest_pair;
  }
  std::printf("table approach: closest %.4f m (%s)\n", min_d, nearest.c_str());
  EXPECT_GE(min_d, 0.02 - 1e-3) << "went past the scene stop distance";
  EXPECT_LT(min_d, 0.03);
  EXPECT_TRUE(halted);
  EXPECT_NE(nearest.find("table"), std::string::npos);
  // Moving away is never blocked.
  Eigen::Isometry3d up = l.tcp();
  up.translation().z() += 0.1;
  l.target(up);
  const double z0 = l.tcp().translation().z();
  for (int k = 0; k < 100; ++k) l.cycle();
  EXPECT_GT(l.tcp().translation().z(), z0 + 0.03);
}

TEST(Servo, TwoServosAtOnceOnlyTheAnnouncedOneCommands) {
  const RobotModel model = RobotModel::load_urdf_file(urdf("arm7"));
  Servo a(model, nullptr, {}, "servo@a", 200), b(model, nullptr, {}, "servo@b", 100);
  follower_state_t s = state_at(model, home("arm7"));
  Micros now = 1'000'000;
  int a_sent = 0, b_sent = 0;
  for (int k = 0; k < 100; ++k) {
    now += 2000;
    a.on_state(stamped(s, now), now);
    b.on_state(stamped(s, now), now);
    a.on_lease(lease_for("servo@a", now), now);  // the authority names a (b's smaller lease id does not matter)
    b.on_lease(lease_for("servo@a", now), now);
    auto ca = a.step(now), cb = b.step(now);
    if (ca) {
      ++a_sent;
      b.on_command_heard(*ca, now);
    }
    if (cb) {
      ++b_sent;
      a.on_command_heard(*cb, now);
    }
  }
  EXPECT_EQ(a_sent, 100);
  EXPECT_LE(b_sent, 1) << "the servo the authority did not name kept commanding";
  EXPECT_TRUE(b.in_conflict());
  EXPECT_EQ(b.conflict_owner(), "servo@a");
  EXPECT_FALSE(a.in_conflict());
  // a goes away and the authority names b: once a's lease has lapsed b commands.
  int took_over_at = -1;
  for (int k = 0; k < 20 && took_over_at < 0; ++k) {
    now += 2000;
    b.on_state(stamped(s, now), now);
    b.on_lease(lease_for("servo@b", now), now);
    if (b.step(now)) took_over_at = k;
  }
  EXPECT_GE(took_over_at, 3);
  EXPECT_LE(took_over_at, 6);
}

// After a lapse the real servo never stands by for an owner the authority did not announce,
// whatever lease id it shows (an older-looking lease id used to win).
TEST(Servo, AnUnannouncedOwnerNeverMakesTheServoStandBy) {
  const RobotModel model = RobotModel::load_urdf_file(urdf("arm7"));
  Servo servo(model, nullptr, {}, "servo@a", 100);
  follower_state_t s = state_at(model, home("arm7"));
  s.accepted_owner = "";  // the follower's lease lapsed: nobody holds it
  Micros now = 2'000'000;
  joint_command_t other{};
  other.owner = "servo@old";
  other.lease_id = 1;
  int sent = 0;
  for (int k = 0; k < 50; ++k) {
    now += 2000;
    servo.on_state(stamped(s, now), now);
    servo.on_lease(lease_for("servo@a", now), now);
    servo.on_command_heard(other, now);
    if (servo.step(now)) ++sent;
  }
  EXPECT_EQ(sent, 50);
  EXPECT_FALSE(servo.in_conflict());
}

// A jump in the measured state (a second follower, a replayed log, a forged state) cannot make
// the command jump: the drift correction moves no joint faster than its velocity limit.
TEST(Servo, AJumpInTheMeasuredStateMovesTheCommandNoFasterThanTheVelocityLimit) {
  Loop l("arm7");
  Eigen::Isometry3d goal = l.tcp();
  goal.translation().x() += 0.05;
  l.target(goal);
  for (int k = 0; k < 50; ++k) l.cycle();
  const auto before = l.cycle();
  Eigen::VectorXd jumped = l.q;
  jumped[0] += 0.5;  // the measured state says joint1 is 0.5 rad elsewhere
  l.servo.on_state(stamped(state_at(l.model, jumped), l.now), l.now);
  l.now += 2000;
  l.servo.on_target(l.last_target, l.now);
  l.servo.on_authority(stamped(l.auth, l.now), l.now);
  const auto after = *l.servo.step(l.now);
  const double vmax_step = l.model.joint_limits()[0].velocity * 0.002;
  EXPECT_LE(std::abs(after.position[0] - before.position[0]), vmax_step + 1e-9);
}

// The servo follows one state stream: another one (its own numbering, 0.3 rad elsewhere) is
// ignored and counted, and so is a state stamped long ago (a replayed log).
TEST(Servo, AStateStreamThatIsNotTheFollowersOrIsStaleIsIgnoredAndCounted) {
  Loop l("arm7");
  for (int k = 0; k < 20; ++k) l.cycle();
  Eigen::VectorXd elsewhere = l.q;
  elsewhere[0] -= 0.3;
  follower_state_t other = state_at(l.model, elsewhere);
  other.seq = 1'000'000;  // a second follower's numbering
  other.trace.utime_state = l.now;
  l.servo.on_state(other, l.now);
  EXPECT_EQ(l.servo.foreign_states(), 1);
  follower_state_t replayed = other;
  replayed.seq = 0;
  replayed.trace.utime_state = l.now - 5'000'000;
  l.servo.on_state(replayed, l.now);
  EXPECT_EQ(l.servo.stale_states(), 1);
  l.grant(1, authority_t::STATE_REVOKED, 0.0);
  l.now += 2000;
  l.servo.on_authority(stamped(l.auth, l.now), l.now);
  // REVOKED holds the measured position: the followed stream's, not the other one's.
  EXPECT_NEAR(l.servo.step(l.now)->position[0], l.q[0], 1e-9);
}

// Age from the acquire stamp: a target that arrives on time but was sampled 200 ms ago (a relay
// that delays every sample by a constant) is not followed.
// A replayed ACTIVE (its own stamp seconds old) is not permission: the servo holds the measured
// position as it does without authority.
TEST(Servo, AnAuthorityMessageStampedLongAgoIsIgnored) {
  Loop l("arm7");
  l.grant(1, authority_t::STATE_REVOKED, 0.0);
  for (int k = 0; k < 5; ++k) l.cycle();
  authority_t replayed{};
  replayed.state = authority_t::STATE_ACTIVE;
  replayed.scale = 1;
  replayed.grant_epoch = 7;
  replayed.utime = l.now - 3'000'000;
  l.now += 2000;
  l.servo.on_authority(replayed, l.now);
  EXPECT_EQ(l.servo.step(l.now)->mode, +joint_command_t::MODE_HOLD_MEASURED);
  EXPECT_EQ(l.servo.stale_authority(), 1);
}

TEST(Servo, ATargetSampledLongAgoIsNotFollowedEvenIfItArrivesNow) {
  Loop l("arm7");
  Eigen::Isometry3d goal = l.tcp();
  goal.translation().x() += 0.1;
  l.target(goal);
  for (int k = 0; k < 5; ++k) l.cycle();
  l.now += 2000;
  l.last_target.trace.utime_mapped = l.now;
  l.last_target.trace.utime_acquire = l.now - 200'000;
  l.servo.on_target(l.last_target, l.now);
  l.servo.on_authority(stamped(l.auth, l.now), l.now);
  EXPECT_EQ(l.servo.step(l.now)->mode, +joint_command_t::MODE_HOLD);
}

TEST(Servo, StableWithDelayedFeedback) {
  Loop l("arm7");
  l.delay = 15;  // the measured state is 30 ms late
  Eigen::Isometry3d goal = l.tcp();
  goal.translation() += Eigen::Vector3d(0.0, 0.15, 0.0);
  l.target(goal);
  double overshoot = 0;
  for (int k = 0; k < 2000; ++k) {
    l.cycle();
    overshoot = std::max(overshoot, l.tcp().translation().y() - goal.translation().y());
  }
  EXPECT_LT((l.tcp().translation() - goal.translation()).norm(), 1e-3);
  EXPECT_LT(overshoot, 2e-3);
}

TEST(Servo, ShutdownCommandsHold) {
  Loop l("arm7");
  const auto c = l.servo.shutdown_command(l.now);
  ASSERT_TRUE(c);
  EXPECT_EQ(c->mode, +joint_command_t::MODE_HOLD);
}

TEST(Servo, AnIntruderOnTheCommandChannelDoesNotMakeTheOwningServoStandBy) {
  const RobotModel model = RobotModel::load_urdf_file(urdf("arm7"));
  Servo servo(model, nullptr, {}, "servo@a", 100);
  follower_state_t s = state_at(model, home("arm7"));
  s.accepted_owner = "servo@a";  // the follower executes our commands
  Micros now = 2'000'000;
  joint_command_t rogue{};
  rogue.owner = "rogue";
  rogue.lease_id = 1;  // "older" than ours: an older servo would win, a rogue must not
  int sent = 0;
  for (int k = 0; k < 50; ++k) {
    now += 2000;
    servo.on_state(stamped(s, now), now);
    servo.on_command_heard(rogue, now);
    if (servo.step(now)) ++sent;
  }
  EXPECT_EQ(sent, 50) << "the servo stood by and would let its lease lapse";
  EXPECT_FALSE(servo.in_conflict());
  EXPECT_EQ(servo.intruder_commands(), 50);
  EXPECT_EQ(servo.intruder_owner(), "rogue");
}

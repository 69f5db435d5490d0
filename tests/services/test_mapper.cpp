// The mapper core: calibration and conventions, clutch edges without jumps, scaling, workspace
// envelopes, filtering, gripper.
#include <gtest/gtest.h>

#include <random>

#include "common/frames.hpp"
#include "services/mapper/mapper.hpp"

using namespace tether;

namespace {

constexpr Micros kPeriod = 11'111;

struct Rig {
  explicit Rig(MapperConfig cfg = unfiltered()) : mapper(cfg) {
    Eigen::Isometry3d tcp = Eigen::Isometry3d::Identity();
    tcp.translation() = Eigen::Vector3d(0.5, 0.0, 0.3);
    tcp.linear() = Eigen::AngleAxisd(M_PI, Eigen::Vector3d::UnitX()).toRotationMatrix();
    mapper.on_state(tcp, 1.0);
    mapper.on_authority(authority_t::STATE_ACTIVE, 1.0, 1);
  }
  static MapperConfig unfiltered() {
    MapperConfig c;
    c.filter = false;
    return c;
  }
  target_t send(const Eigen::Vector3d& p, bool clutch, float trigger = 0.0f,
                const Eigen::Quaterniond& q = Eigen::Quaterniond::Identity(), int32_t extra_buttons = 0) {
    now += kPeriod;
    device_sample_t s{};
    s.seq = seq++;
    s.trace.utime_acquire = now;
    s.pose_valid = true;
    for (int i = 0; i < 3; ++i) s.pose.position[i] = p[i];
    quaternion_to_wxyz(q, s.pose.orientation);
    s.buttons = (clutch ? int{device_sample_t::BUTTON_CLUTCH} : 0) | extra_buttons;
    s.trigger = trigger;
    s.confidence = 1;
    last = *mapper.on_device(s, now);
    return last;
  }
  static Eigen::Vector3d pos(const target_t& t) {
    return {t.tcp_target.position[0], t.tcp_target.position[1], t.tcp_target.position[2]};
  }
  Mapper mapper;
  Micros now = 0;
  int64_t seq = 0;
  target_t last{};
};

}  // namespace

TEST(Mapper, DeviceXMovesAlongTheCalibratedBaseDirection) {
  MapperConfig cfg = Rig::unfiltered();
  // The operator stands facing the robot's -y: device x is base +y, device y is base -x.
  cfg.base_from_device = Eigen::Isometry3d::Identity();
  cfg.base_from_device.linear() = Eigen::AngleAxisd(M_PI / 2, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  cfg.base_from_device.translation() = Eigen::Vector3d(1.0, 2.0, 0.0);
  cfg.scale_translation = 0.5;
  Rig r(cfg);
  const Eigen::Vector3d start = Rig::pos(r.send({0, 0, 0}, true));
  const Eigen::Vector3d moved = Rig::pos(r.send({0.1, 0, 0}, true));
  EXPECT_NEAR((moved - start).x(), 0.0, 1e-12);
  EXPECT_NEAR((moved - start).y(), 0.05, 1e-12);  // 0.1 m device x at scale 0.5 = 5 cm base +y
  const Eigen::Vector3d moved_y = Rig::pos(r.send({0.1, 0.1, 0}, true));
  EXPECT_NEAR((moved_y - moved).x(), -0.05, 1e-12);
}

TEST(Mapper, QuaternionOrderAndHandednessAreHonoured) {
  MapperConfig xyzw = Rig::unfiltered();
  xyzw.quaternion_order = "xyzw";
  Mapper m(xyzw);
  device_sample_t s{};
  s.pose_valid = true;
  const Eigen::Quaterniond q(Eigen::AngleAxisd(0.7, Eigen::Vector3d::UnitZ()));
  s.pose.orientation[0] = q.x();
  s.pose.orientation[1] = q.y();
  s.pose.orientation[2] = q.z();
  s.pose.orientation[3] = q.w();
  EXPECT_NEAR(Eigen::Quaterniond(m.device_in_base(s).linear()).angularDistance(q), 0.0, 1e-12);

  MapperConfig left = Rig::unfiltered();
  left.handedness = "left";
  Mapper l(left);
  device_sample_t t{};
  t.pose_valid = true;
  t.pose.orientation[0] = 1;
  t.pose.position[1] = 0.2;
  EXPECT_NEAR(l.device_in_base(t).translation().y(), -0.2, 1e-12);  // mirrored

  Config bad = Config::from_string("[mapper]\nquaternion_order = \"zyxw\"\n", "m.toml");
  EXPECT_THROW(MapperConfig::from(bad), ConfigError);
}

TEST(Mapper, ClutchEdgesAndRecenterNeverMoveTheTarget) {
  Rig r;
  Eigen::Vector3d target = Rig::pos(r.send({0, 0, 0}, false));
  // Released: the hand wanders, the target stays.
  for (int i = 0; i < 20; ++i) EXPECT_LE((Rig::pos(r.send({0.01 * i, 0.02, 0.0}, false)) - target).norm(), 1e-9);
  // Engage edge far from where the hand was: no jump.
  EXPECT_LE((Rig::pos(r.send({0.3, -0.2, 0.1}, true)) - target).norm(), 1e-9);
  const int32_t epoch = r.last.mapping_epoch;
  Eigen::Vector3d now = Rig::pos(r.send({0.32, -0.2, 0.1}, true));
  EXPECT_NEAR((now - target).x(), 0.02, 1e-12);
  // Release edge: no jump; engage again elsewhere: no jump, new epoch.
  EXPECT_LE((Rig::pos(r.send({0.32, -0.2, 0.1}, false)) - now).norm(), 1e-9);
  EXPECT_LE((Rig::pos(r.send({-0.4, 0.4, 0.2}, true)) - now).norm(), 1e-9);
  EXPECT_EQ(r.last.mapping_epoch, epoch + 1);
  // Recenter while engaged: a new epoch, still no jump.
  const Eigen::Vector3d before = Rig::pos(r.send({-0.38, 0.4, 0.2}, true));
  EXPECT_LE(
      (Rig::pos(r.send({0.0, 0.0, 0.0}, true, 0, Eigen::Quaterniond::Identity(), device_sample_t::BUTTON_RECENTER)) - before)
          .norm(),
      1e-9);
  EXPECT_EQ(r.last.mapping_epoch, epoch + 2);
}

TEST(Mapper, DegradedScaleHalvesIncrementsWithoutAJump) {
  Rig r;
  r.send({0, 0, 0}, true);
  const Eigen::Vector3d a = Rig::pos(r.send({0.02, 0, 0}, true));
  r.mapper.on_authority(authority_t::STATE_DEGRADED, 0.5, 1);
  const Eigen::Vector3d b = Rig::pos(r.send({0.02, 0, 0}, true));
  EXPECT_LE((b - a).norm(), 1e-12) << "a scale change alone must not move the target";
  const Eigen::Vector3d c = Rig::pos(r.send({0.04, 0, 0}, true));
  EXPECT_NEAR((c - b).x(), 0.01, 1e-12);
  EXPECT_DOUBLE_EQ(r.last.scale_translation, 0.5);
}

TEST(Mapper, RotationIsScaledSeparately) {
  MapperConfig cfg = Rig::unfiltered();
  cfg.scale_rotation = 0.5;
  Rig r(cfg);
  const target_t a = r.send({0, 0, 0}, true);
  const target_t b = r.send({0, 0, 0}, true, 0, Eigen::Quaterniond(Eigen::AngleAxisd(0.4, Eigen::Vector3d::UnitZ())));
  EXPECT_NEAR(
      rotation_distance_rad(quaternion_from_wxyz(a.tcp_target.orientation), quaternion_from_wxyz(b.tcp_target.orientation)), 0.2,
      1e-9);
}

TEST(Mapper, WorkspaceBoundarySaturatesFlagsThenStopsAtTheHardEnvelope) {
  Rig r;  // start x = 0.5; hard max x = 0.85, soft zone from 0.80
  r.send({0, 0, 0}, true);
  double prev_x = 0.5, prev_step = 1;
  bool saw_soft = false, saw_forbidden = false;
  for (int i = 1; i <= 200; ++i) {
    const target_t t = r.send({0.005 * i, 0, 0}, true);  // pushes 1 m along +x in total
    const double x = t.tcp_target.position[0];
    EXPECT_LE(x, 0.85 + 1e-12);
    const double step = x - prev_x;
    if (t.zone == target_t::ZONE_SOFT) {
      saw_soft = true;
      EXPECT_TRUE(t.saturated);
      EXPECT_LE(step, prev_step + 1e-12) << "soft zone: steps shrink toward the boundary";
    }
    if (t.zone == target_t::ZONE_FORBIDDEN) {
      saw_forbidden = true;
      EXPECT_TRUE(t.saturated);
      EXPECT_GT(t.saturation_distance_m, 0.0);
    }
    prev_x = x;
    prev_step = step;
  }
  EXPECT_TRUE(saw_soft);
  EXPECT_TRUE(saw_forbidden);
  EXPECT_GT(prev_x, 0.84);                                              // reached the boundary (asymptotically)
  EXPECT_NEAR(r.last.saturation_distance_m, 0.5 + 1.0 - prev_x, 1e-9);  // the intent is 1.5 m out
  // Back out: the target responds at once (no wind-up beyond the boundary).
  const double x0 = r.last.tcp_target.position[0];
  r.send({0.995, 0, 0}, true);
  EXPECT_LT(r.last.tcp_target.position[0], x0);
}

TEST(Mapper, OneEuroSmoothsAHandAtRestAndFollowsAMovingOne) {
  MapperConfig cfg;
  cfg.filter = true;
  Rig r(cfg);
  std::mt19937 rng(3);
  std::normal_distribution<double> noise(0.0, 0.001);  // 1 mm tracker jitter
  r.send({0, 0, 0}, true);
  double in_var = 0, out_var = 0;
  const Eigen::Vector3d rest = Rig::pos(r.last);
  for (int i = 0; i < 300; ++i) {
    const double n = noise(rng);
    in_var += n * n;
    const double d = Rig::pos(r.send({n, 0, 0}, true)).x() - rest.x();
    out_var += d * d;
  }
  std::printf("one euro: jitter at rest kept %.0f%%\n", 100 * std::sqrt(out_var / in_var));
  EXPECT_LT(std::sqrt(out_var / in_var), 0.5) << "jitter at rest not reduced enough";
  // A 0.2 m/s sweep: the filtered target lags the raw one by a few mm at most.
  const double x0 = Rig::pos(r.last).x();
  for (int i = 1; i <= 90; ++i) r.send({0.2 * i * kPeriod * 1e-6, 0, 0}, true);
  const double raw = r.last.tcp_target_raw.position[0], filtered = r.last.tcp_target.position[0];
  EXPECT_GT(filtered - x0, 0.15);
  std::printf("one euro: lag at 0.2 m/s %.1f mm\n", 1e3 * (raw - filtered));
  EXPECT_LT(raw - filtered, 0.01);
}

TEST(Mapper, GripperFollowsTheTriggerWithARateLimitAndHoldsWhenStale) {
  Rig r;
  r.send({0, 0, 0}, true, 0.0f);
  EXPECT_DOUBLE_EQ(r.last.gripper_opening, 1.0);
  r.send({0, 0, 0}, true, 1.0f);  // full squeeze: at most 2/s * 11 ms per sample
  EXPECT_NEAR(r.last.gripper_opening, 1.0 - 2.0 * kPeriod * 1e-6, 1e-9);
  for (int i = 0; i < 60; ++i) r.send({0, 0, 0}, true, 1.0f);
  EXPECT_DOUBLE_EQ(r.last.gripper_opening, 0.0);
  // Clutch released: the trigger no longer drives the gripper.
  for (int i = 0; i < 30; ++i) r.send({0, 0, 0}, false, 0.0f);
  EXPECT_DOUBLE_EQ(r.last.gripper_opening, 0.0);
  // Authority revoked while squeezing halfway: it holds.
  r.send({0, 0, 0}, true, 0.0f);
  for (int i = 0; i < 10; ++i) r.send({0, 0, 0}, true, 0.0f);
  const double g = r.last.gripper_opening;
  r.mapper.on_authority(authority_t::STATE_REVOKED, 0.0, 1);
  for (int i = 0; i < 30; ++i) r.send({0, 0, 0}, true, 1.0f);
  EXPECT_DOUBLE_EQ(r.last.gripper_opening, g);
  EXPECT_FALSE(r.last.clutch_engaged);
}

TEST(Mapper, NoTargetBeforeTheFirstStateOrWithoutAPose) {
  Mapper m(Rig::unfiltered());
  device_sample_t s{};
  s.pose_valid = true;
  s.pose.orientation[0] = 1;
  EXPECT_FALSE(m.on_device(s, 1000));
  m.on_state(Eigen::Isometry3d::Identity(), 1.0);
  EXPECT_TRUE(m.on_device(s, 2000));
  s.pose_valid = false;
  EXPECT_FALSE(m.on_device(s, 3000));
}

TEST(Mapper, WhileRevokedTheTargetIsTheMeasuredPoseSoReengagingDoesNotJump) {
  Rig r;
  r.send({0, 0, 0}, true);
  r.send({0.1, 0, 0}, true);  // target moved 10 cm
  r.mapper.on_authority(authority_t::STATE_REVOKED, 0.0, 1);
  Eigen::Isometry3d held = Eigen::Isometry3d::Identity();
  held.translation() = Eigen::Vector3d(0.45, 0.02, 0.31);  // where the follower really stopped
  held.linear() = Eigen::AngleAxisd(M_PI, Eigen::Vector3d::UnitX()).toRotationMatrix();
  r.mapper.on_state(held, 1.0);
  const Eigen::Vector3d revoked = Rig::pos(r.send({0.1, 0, 0}, false));
  EXPECT_LE((revoked - held.translation()).norm(), 1e-12);
  r.mapper.on_authority(authority_t::STATE_ACTIVE, 1.0, 2);
  EXPECT_LE((Rig::pos(r.send({0.3, 0.1, 0}, true)) - revoked).norm(), 1e-9);
}

TEST(Mapper, SaturationIsTheProjectionOnlyNotFilterLag) {
  MapperConfig cfg;
  cfg.filter = true;
  Rig r(cfg);
  r.send({0, 0, 0}, true);
  for (int i = 1; i <= 90; ++i) r.send({0.2 * i * kPeriod * 1e-6, 0, 0}, true);  // a fast sweep inside the envelope
  EXPECT_EQ(r.last.zone, +target_t::ZONE_OPERATING);
  EXPECT_FALSE(r.last.saturated);
  EXPECT_LT(r.last.saturation_distance_m, 1e-12);
  EXPECT_GT(r.last.tcp_target_raw.position[0] - r.last.tcp_target.position[0], 1e-4);  // the lag is there, and is not saturation
}

TEST(Mapper, ARateDeviceIntegratesItsTwistThroughTheCalibrationAndTheEnvelope) {
  MapperConfig cfg = Rig::unfiltered();
  cfg.base_from_device.linear() = Eigen::AngleAxisd(M_PI / 2, Eigen::Vector3d::UnitZ()).toRotationMatrix();  // device x = base +y
  Rig r(cfg);
  device_sample_t s{};
  s.twist_valid = true;  // a joystick: no pose
  s.confidence = 1;
  auto send = [&](double vx, double wz, bool clutch, Micros dt = kPeriod) {
    r.now += dt;
    s.seq = r.seq++;
    s.trace.utime_device = s.trace.utime_acquire = r.now;
    s.twist[0] = vx;
    s.twist[5] = wz;
    s.buttons = clutch ? int{device_sample_t::BUTTON_CLUTCH} : 0;
    return *r.mapper.on_device(s, r.now);
  };
  send(0, 0, true);  // engage: a new origin, no motion
  const target_t start = send(0, 0, true);
  target_t t{};
  for (int k = 0; k < 90; ++k) t = send(0.1, 0.5, true);  // 1 s at 0.1 m/s along device x, 0.5 rad/s about z
  const Eigen::Vector3d moved = Rig::pos(t) - Rig::pos(start);
  EXPECT_NEAR(moved.y(), 0.1, 1e-3) << "device x is base +y";
  EXPECT_NEAR(moved.x(), 0.0, 1e-9);
  const double turned =
      Eigen::AngleAxisd(to_isometry(t.tcp_target).linear() * to_isometry(start.tcp_target).linear().transpose()).angle();
  EXPECT_NEAR(turned, 0.5, 1e-3);
  // A late sample (0.5 s) integrates at most rate.max_dt_s (0.05 s): no jump.
  const target_t late = send(0.1, 0, true, 500'000);
  EXPECT_NEAR(Rig::pos(late).y() - Rig::pos(t).y(), 0.1 * 0.05, 1e-6);
  // Clutch released: the twist moves nothing.
  const target_t released = send(0.1, 0, false);
  EXPECT_NEAR((Rig::pos(released) - Rig::pos(late)).norm(), 0, 1e-12);
  // The hard envelope holds for a twist as for a pose: push along base +y for 10 s.
  send(0, 0, true);
  for (int k = 0; k < 900; ++k) t = send(0.2, 0, true);
  EXPECT_LE(Rig::pos(t).y(), cfg.workspace.max.y() + 1e-9);
  EXPECT_TRUE(t.saturated);
  // A sample with neither a pose nor a twist gives no target.
  s.twist_valid = false;
  EXPECT_FALSE(r.mapper.on_device(s, r.now + kPeriod).has_value());
}

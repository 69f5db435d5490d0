// The retargeter's core: it matches the pose suite better than a joint copy and never leaves the
// limits or collides; its gradient is right; occluded fingers, lost tracking, missing authority
// and stale input hold the hand exactly; a glove goes through its user's calibration; bad input
// is refused with a reason.
#include <gtest/gtest.h>

#include <mujoco/mujoco.h>

#include <memory>
#include <random>

#include "common/validate.hpp"
#include "services/retarget/retarget_core.hpp"
#include "services/retarget/retargeter.hpp"
#include "sim/operator/hand_operator.hpp"
#include <tether/authority_t.hpp>

using namespace tether;

namespace {

std::string src(const std::string& rel) {
  return std::string(TETHER_SOURCE_DIR) + "/" + rel;
}
const HandModel& hand16() {
  static const HandModel h = HandModel::load(src("sim/models/hand16/hand16.toml"));
  return h;
}

HandTargets targets_for(const HumanHand& human, const HumanHandAngles& a) {
  HandKeypoints kp = human.keypoints(a);
  std::array<float, hand_keypoint::kCount> c;
  c.fill(1.0f);
  return hand_targets(hand16(), observe_hand(kp, c.data(), 0.5f));
}

// A hand sample of the medium hand at a pose, as the simulated tracker sends it.
hand_sample_t sample_at(const HumanHandAngles& a, unsigned occluded = 0, int64_t seq = 0) {
  const HumanHand human;
  std::mt19937_64 rng(1);
  const TrackedHand t = track_hand(human, a, HandOperatorConfig::default_device_from_palm(), HandTrackerModel{}, occluded, rng);
  hand_sample_t s{};
  s.seq = seq;
  s.source = hand_sample_t::SOURCE_OPTICAL;
  s.num_keypoints = hand_keypoint::kCount;
  for (int i = 0; i < hand_keypoint::kCount; ++i) {
    s.keypoints.push_back({t.keypoints[i].x(), t.keypoints[i].y(), t.keypoints[i].z()});
    s.keypoint_confidence.push_back(t.confidence[i]);
  }
  s.tracking = occluded ? 1 : 0;
  s.confidence = 0.95f;
  return s;
}

}  // namespace

TEST(Retargeter, ObjectiveGradientMatchesFiniteDifferences) {
  const HumanHand human;
  const auto suite = hand_pose_suite(human);
  Retargeter rt(hand16(), RetargetConfig{});
  std::mt19937_64 rng(4);
  for (const auto& pose : suite) {
    const HandTargets t = targets_for(human, pose.angles);
    Eigen::VectorXd v(hand16().num_variables());
    for (int i = 0; i < v.size(); ++i)
      v[i] = std::uniform_real_distribution<double>(hand16().variable_lower()[i], hand16().variable_upper()[i])(rng);
    Eigen::VectorXd g;
    rt.objective(v, t, &g);
    for (int i = 0; i < v.size(); ++i) {
      Eigen::VectorXd a = v, b = v;
      a[i] += 1e-6;
      b[i] -= 1e-6;
      const double fd = (rt.objective(a, t, nullptr) - rt.objective(b, t, nullptr)) / 2e-6;
      EXPECT_NEAR(g[i], fd, 1e-5 * (1 + std::abs(fd))) << pose.name << " variable " << i;
    }
  }
}

TEST(Retargeter, BeatsJointCopyOnEveryPinchPoseAndNeverBreaksLimitsOrCollides) {
  for (const HumanHandSize& size : {HumanHandSize::small(), HumanHandSize::medium(), HumanHandSize::large()}) {
    const HumanHand human(size);
    const auto suite = hand_pose_suite(human);
    for (const auto& pose : suite) {
      Retargeter rt(hand16(), RetargetConfig{});
      RetargetResult r;
      for (int i = 0; i <= 100; ++i) r = rt.solve(targets_for(human, blend_angles(suite[0].angles, pose.angles, i / 72.0)), {});
      const HandTargets t = targets_for(human, pose.angles);
      const HandErrors eo = hand_errors(hand16(), r.joints, t);
      EXPECT_EQ(eo.limit_violations, 0) << size.name << " " << pose.name;
      EXPECT_EQ(eo.self_collisions, 0) << size.name << " " << pose.name;
      EXPECT_GE(eo.min_self_distance_m, 0.0);
      if (pose.pinch_fingers.empty()) continue;
      const HumanHandAngles est = estimate_hand_angles(human.keypoints(pose.angles));
      for (bool clamp : {false, true}) {
        const HandErrors ec = hand_errors(hand16(), joint_copy(hand16(), est, clamp), t);
        for (int hf : pose.pinch_fingers) {
          const int f = hand16().finger_index(kHumanFingerNames[hf]);
          EXPECT_LT(eo.pinch_m[f], ec.pinch_m[f])
              << size.name << " " << pose.name << " " << kHumanFingerNames[hf] << " clamp " << clamp;
        }
      }
      // A real pinch: the robot's pinching tips end within 8 mm of the scaled human distance.
      for (int hf : pose.pinch_fingers) EXPECT_LT(eo.pinch_m[hand16().finger_index(kHumanFingerNames[hf])], 0.008) << pose.name;
    }
  }
}

TEST(Retargeter, TheJointCopyBreaksTheLimitsAndCollidesInAFist) {
  // The baseline's failure is what the comparison is about: check it is really there.
  const HumanHand human;
  const auto suite = hand_pose_suite(human);
  const HumanHandAngles fist = find_pose(suite, "fist").angles;
  const HandErrors e = hand_errors(hand16(), joint_copy(hand16(), fist, false), targets_for(human, fist));
  EXPECT_GT(e.limit_violations, 0);
  EXPECT_GT(e.self_collisions, 0);
}

TEST(Retargeter, AnOccludedFingerDoesNotMoveWhileTheOthersDo) {
  const HumanHand human;
  const auto suite = hand_pose_suite(human);
  Retargeter rt(hand16(), RetargetConfig{});
  for (int i = 0; i < 30; ++i) rt.solve(targets_for(human, suite[0].angles), {});
  const Eigen::VectorXd before = rt.last();
  const int index = hand16().finger_index("index");
  std::vector<bool> held(hand16().fingers().size(), false);
  held[index] = true;
  for (int i = 0; i < 60; ++i) rt.solve(targets_for(human, find_pose(suite, "fist").angles), held);
  for (int v : hand16().finger_variables(index)) EXPECT_EQ(rt.last()[v], before[v]) << "index variable " << v;
  double moved = 0;
  for (int v : hand16().finger_variables(hand16().finger_index("middle")))
    moved = std::max(moved, std::abs(rt.last()[v] - before[v]));
  EXPECT_GT(moved, 0.5) << "the middle finger closed";
}

namespace {

struct CoreRig {
  RetargetNodeConfig cfg;
  std::unique_ptr<RetargetCore> core;
  HumanHand human;
  std::vector<HandPose> suite = hand_pose_suite(human);
  explicit CoreRig(std::optional<GloveCalibration> glove = std::nullopt) {
    core = std::make_unique<RetargetCore>(hand16(), cfg, std::move(glove));
  }
};

}  // namespace

TEST(RetargetCore, HoldsWithoutAuthorityAndWhenTrackingIsLostExactlyWhereItWas) {
  CoreRig rig;
  const auto& fist = find_pose(rig.suite, "fist").angles;
  Micros now = 1'000'000;
  // No authority heard: the rest pose is held.
  hand_target_t t = rig.core->on_hand(sample_at(fist), now);
  EXPECT_EQ(t.hold, +hand_target_t::HOLD_AUTHORITY);
  const std::vector<double> rest = t.position;
  rig.core->on_authority(authority_t::STATE_REVOKED, now);
  EXPECT_EQ(rig.core->on_hand(sample_at(fist), now).position, rest);
  // ACTIVE: it solves, halfway to the fist.
  rig.core->on_authority(authority_t::STATE_ACTIVE, now);
  t = rig.core->on_hand(sample_at(blend_angles(rig.suite[0].angles, fist, 0.5)), now += 11'000);
  EXPECT_EQ(t.hold, +hand_target_t::HOLD_NONE);
  EXPECT_GT(t.evaluations, 0);
  EXPECT_NE(t.position, rest);
  const std::vector<double> half = t.position;
  for (double e : t.feature_error) EXPECT_GE(e, 0.0);
  // Tracking lost while the person keeps closing: held at the half-closed hand.
  hand_sample_t lost = sample_at(fist);
  lost.tracking = 2;
  rig.core->on_authority(authority_t::STATE_ACTIVE, now += 11'000);
  t = rig.core->on_hand(lost, now);
  EXPECT_EQ(t.hold, +hand_target_t::HOLD_LOST);
  EXPECT_EQ(t.position, half);
  for (double e : t.feature_error) EXPECT_EQ(e, -1.0) << "nothing is measured without a hand";
  // Authority falls to HOLD (clutch released): held too.
  rig.core->on_authority(authority_t::STATE_HOLD, now += 11'000);
  t = rig.core->on_hand(sample_at(fist), now);
  EXPECT_EQ(t.hold, +hand_target_t::HOLD_AUTHORITY);
  EXPECT_EQ(t.position, half);
  // Authority silent past its timeout: held.
  rig.core->on_authority(authority_t::STATE_ACTIVE, now);
  t = rig.core->on_hand(sample_at(fist), now + from_seconds(0.25));
  EXPECT_EQ(t.hold, +hand_target_t::HOLD_AUTHORITY);
  EXPECT_EQ(t.position, half);
}

TEST(RetargetCore, StaleInputIsHeldOnTheTickWithTheLastTarget) {
  CoreRig rig;
  Micros now = 1'000'000;
  rig.core->on_authority(authority_t::STATE_ACTIVE, now);
  EXPECT_TRUE(rig.core->on_tick(now)) << "nothing heard yet: stale";
  const hand_target_t t = rig.core->on_hand(sample_at(find_pose(rig.suite, "pinch").angles, 0, 7), now);
  EXPECT_FALSE(rig.core->on_tick(now + from_seconds(0.05)));
  const auto stale = rig.core->on_tick(now + from_seconds(0.15));
  ASSERT_TRUE(stale);
  EXPECT_EQ(stale->hold, +hand_target_t::HOLD_STALE);
  EXPECT_EQ(stale->position, t.position);
  EXPECT_EQ(stale->hand_seq, 7);
  EXPECT_EQ(rig.core->counters().held_stale, 2);
}

TEST(RetargetCore, OccludedFingersAreHeldAndTheirFeaturesNotMeasured) {
  CoreRig rig;
  Micros now = 1'000'000;
  rig.core->on_authority(authority_t::STATE_ACTIVE, now);
  const hand_target_t open = rig.core->on_hand(sample_at(rig.suite[0].angles), now);
  // The index finger (human finger 1) occluded as the hand closes.
  hand_target_t t;
  for (int i = 0; i < 20; ++i) {
    rig.core->on_authority(authority_t::STATE_ACTIVE, now += 11'000);
    t = rig.core->on_hand(sample_at(find_pose(rig.suite, "fist").angles, 1u << 1), now);
  }
  EXPECT_EQ(t.hold, +hand_target_t::HOLD_FINGERS);
  const int index = hand16().finger_index("index");
  EXPECT_EQ(t.fingers_held, 1 << index);
  for (int j : hand16().fingers()[index].joints) EXPECT_EQ(t.position[j], open.position[j]) << hand16().joint_limits()[j].name;
  for (size_t k = 0; k < t.feature_names.size(); ++k) {
    const bool about_index =
        t.feature_names[k] == "tip_index" || t.feature_names[k] == "pinch_index" || t.feature_names[k] == "aperture";
    if (about_index) {
      EXPECT_EQ(t.feature_error[k], -1.0) << t.feature_names[k];
    } else {
      EXPECT_GE(t.feature_error[k], 0.0) << t.feature_names[k];
    }
  }
}

TEST(RetargetCore, AGloveGoesThroughItsUsersCalibrationAndUnknownSensorsAreRefused) {
  const GloveCalibration glove = GloveCalibration::load(src("deploy/hand/glove-operator-a.toml"));
  EXPECT_EQ(glove.user, "operator_a");
  EXPECT_EQ(glove.sensors.size(), 16u);
  CoreRig rig(glove);
  const HumanHand user(glove.size);
  const auto pinch = find_pose(hand_pose_suite(user), "pinch");
  hand_sample_t s{};
  s.source = hand_sample_t::SOURCE_GLOVE;
  for (const auto& [name, sensor] : glove.sensors) {
    s.sensor_names.push_back(name);
    s.sensor_raw.push_back(glove.raw_for(name, pinch.angles.finger[sensor.finger][sensor.joint]));
  }
  s.num_sensors = static_cast<int16_t>(s.sensor_names.size());
  s.confidence = 1;
  ASSERT_FALSE(validate(s));
  HumanHandAngles a;
  std::string why;
  ASSERT_TRUE(glove.angles(s.sensor_names, s.sensor_raw, a, &why)) << why;
  EXPECT_NEAR(a.finger[1][2], pinch.angles.finger[1][2], 1e-12);
  EXPECT_NEAR(a.finger[1][3], 0.7 * pinch.angles.finger[1][2], 1e-12) << "no DIP sensor: the human coupling";
  Micros now = 1'000'000;
  rig.core->on_authority(authority_t::STATE_ACTIVE, now);
  hand_target_t t;
  for (int i = 0; i < 30; ++i) {
    rig.core->on_authority(authority_t::STATE_ACTIVE, now += 11'000);
    t = rig.core->on_hand(s, now);
  }
  EXPECT_EQ(t.hold, +hand_target_t::HOLD_NONE);
  for (size_t k = 0; k < t.feature_names.size(); ++k) {
    if (t.feature_names[k] == "pinch_index") {
      EXPECT_LT(t.feature_error[k], 0.008) << "the glove's pinch is the robot's pinch";
    }
  }
  // A sensor the calibration does not know: refused with the reason, the hand held.
  s.sensor_names[0] = "index_twist";
  std::string reason;
  const auto before = t.position;
  t = rig.core->on_hand(s, now += 11'000, &reason);
  EXPECT_EQ(t.hold, +hand_target_t::HOLD_LOST);
  EXPECT_EQ(t.position, before);
  EXPECT_NE(reason.find("index_twist"), std::string::npos) << reason;
  // Without a calibration a glove sample cannot be used.
  CoreRig optical_only;
  optical_only.core->on_authority(authority_t::STATE_ACTIVE, now);
  optical_only.core->on_hand(s, now, &reason);
  EXPECT_NE(reason.find("glove_calibration"), std::string::npos) << reason;
}

TEST(RetargetCore, MalformedHandSamplesAreRefusedByValidation) {
  hand_sample_t s = sample_at(HumanHandAngles{});
  ASSERT_FALSE(validate(s));
  hand_sample_t nan = s;
  nan.keypoints[8][1] = std::numeric_limits<double>::quiet_NaN();
  ASSERT_TRUE(validate(nan));
  EXPECT_EQ(validate(nan)->code, "non_finite");
  hand_sample_t conf = s;
  conf.keypoint_confidence[3] = 1.5f;
  EXPECT_EQ(validate(conf)->code, "out_of_range");
  hand_sample_t few = s;
  few.num_keypoints = 5;
  few.keypoints.resize(5);
  few.keypoint_confidence.resize(5);
  EXPECT_EQ(validate(few)->code, "bad_size");
}

TEST(RetargetConfigFile, BadValuesAreOneLineErrors) {
  Config c = Config::from_string("[retarget]\ncollision_margin_m = 0.03\ncollision_activation_m = 0.01\n", "bad.toml");
  EXPECT_THROW(RetargetConfig::from(c), ConfigError);
  Config m = Config::from_string("[retarget]\nmethod = \"copy\"\n", "bad.toml");
  EXPECT_THROW(RetargetNodeConfig::from(m, "."), ConfigError);
  EXPECT_THROW(GloveCalibration::load("/nonexistent.toml"), std::runtime_error);
}

namespace {
struct MjDel {
  void operator()(mjModel* m) const { mj_deleteModel(m); }
  void operator()(mjData* d) const { mj_deleteData(d); }
};
// Hand-to-hand contacts MuJoCo finds at a configuration (its own geometry, its own exclusions).
int mujoco_contacts(const mjModel* m, mjData* d, const Eigen::VectorXd& joints) {
  for (int j = 0; j < hand16().num_joints(); ++j)
    d->qpos[m->jnt_qposadr[mj_name2id(m, mjOBJ_JOINT, hand16().joint_limits()[j].name.c_str())]] = joints[j];
  mj_forward(m, d);
  int n = 0;
  for (int i = 0; i < d->ncon; ++i) n += d->contact[i].dist < 0;
  return n;
}
}  // namespace

TEST(Retargeter, MujocoAgreesTheTargetsAreCollisionFreeAndTheFistCopyIsNot) {
  char err[1000] = "";
  std::unique_ptr<mjModel, MjDel> m(mj_loadXML(src("sim/models/hand16/hand16.xml").c_str(), nullptr, err, sizeof err));
  ASSERT_TRUE(m) << err;
  std::unique_ptr<mjData, MjDel> d(mj_makeData(m.get()));
  const HumanHand human;
  const auto suite = hand_pose_suite(human);
  for (const auto& pose : suite) {
    Retargeter rt(hand16(), RetargetConfig{});
    RetargetResult r;
    for (int i = 0; i <= 100; ++i) r = rt.solve(targets_for(human, blend_angles(suite[0].angles, pose.angles, i / 72.0)), {});
    EXPECT_EQ(mujoco_contacts(m.get(), d.get(), r.joints), 0) << pose.name;
  }
  const HumanHandAngles fist = find_pose(suite, "fist").angles;
  EXPECT_GT(mujoco_contacts(m.get(), d.get(), joint_copy(hand16(), fist, true)), 0)
      << "the clamped copy's fist penetrates in MuJoCo too";
}

TEST(Retargeter, AnOccludedFingersGuessedPointsDoNotPullTheOthers) {
  // The tracker's guess for a hidden finger can be anywhere: the visible fingers' solution must
  // not depend on it (no tip, pinch or aperture term uses it).
  const HumanHand human;
  const auto suite = hand_pose_suite(human);
  HandTargets t = targets_for(human, find_pose(suite, "tripod").angles);
  const int ring = hand16().finger_index("ring");
  t.visible[ring] = false;
  HandTargets wild = t;
  wild.tips[ring] += Eigen::Vector3d(0.05, -0.04, 0.03);
  wild.pinch_m[ring] += 0.05;
  wild.aperture_m += 0.01;  // the aperture target includes the guessed tip
  std::vector<bool> held(hand16().fingers().size(), false);
  held[ring] = true;
  Retargeter a(hand16(), RetargetConfig{}), b(hand16(), RetargetConfig{});
  for (int i = 0; i < 40; ++i) {
    a.solve(t, held);
    b.solve(wild, held);
  }
  EXPECT_LT((a.last() - b.last()).cwiseAbs().maxCoeff(), 1e-12);
}

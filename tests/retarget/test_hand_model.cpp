// The shipped dexterous hand and the human hand model: the URDF (KDL) and the MJCF (MuJoCo)
// agree; couplings, limits and collision geometry are what the files say; Jacobians and
// collision gradients match finite differences; joint angles read back from keypoints exactly.
#include <gtest/gtest.h>
#include <mujoco/mujoco.h>

#include <memory>
#include <fstream>
#include <random>

#include "common/hand/hand_model.hpp"
#include "common/hand/human_hand.hpp"
#include "sim/operator/hand_poses.hpp"

using namespace tether;

namespace {

std::string hand_toml() {
  return std::string(TETHER_SOURCE_DIR) + "/sim/models/hand16/hand16.toml";
}

struct MjModelDeleter {
  void operator()(mjModel* m) const { mj_deleteModel(m); }
};
struct MjDataDeleter {
  void operator()(mjData* d) const { mj_deleteData(d); }
};

Eigen::VectorXd random_variables(const HandModel& h, std::mt19937_64& rng) {
  Eigen::VectorXd v(h.num_variables());
  for (int i = 0; i < v.size(); ++i)
    v[i] = std::uniform_real_distribution<double>(h.variable_lower()[i], h.variable_upper()[i])(rng);
  return v;
}

}  // namespace

TEST(HandModel, Hand16HasFourFingersSixteenJointsAndThreeCouplings) {
  const HandModel h = HandModel::load(hand_toml());
  ASSERT_EQ(h.fingers().size(), 4u);
  EXPECT_EQ(h.fingers()[0].name, "thumb");
  EXPECT_EQ(h.num_joints(), 16);
  EXPECT_EQ(h.num_variables(), 13);
  int mimics = 0;
  for (int j = 0; j < h.num_joints(); ++j)
    if (h.is_mimic(j)) {
      ++mimics;
      EXPECT_NE(h.joint_limits()[j].name.find("_dip"), std::string::npos);
      EXPECT_DOUBLE_EQ(h.joint_multiplier(j), 0.8);
    }
  EXPECT_EQ(mimics, 3);
  // The pip's range is narrowed so that its dip (0.8 * pip, at most 1.40) stays in range: 1.75.
  const int pip = h.joint_variable(2 + 4 * 1);  // index_pip is the third joint of the second finger
  EXPECT_EQ(h.joint_limits()[h.variable_joint(pip)].name, "index_pip");
  EXPECT_NEAR(h.variable_upper()[pip], 1.75, 1e-9);
  // Capsules from cylinder + end spheres; the palm is a box.
  int capsules = 0;
  for (const auto& b : h.bodies()) capsules += b.description.rfind("capsule", 0) == 0;
  EXPECT_EQ(capsules, 12);
  EXPECT_EQ(h.bodies()[0].description.rfind("box", 0), 0u);
}

TEST(HandModel, BadFilesGiveOneLineReasons) {
  EXPECT_THROW(HandModel::load("/nonexistent/hand.toml"), std::runtime_error);
  const std::string dir = ::testing::TempDir();
  const std::string bad = dir + "/bad_hand.toml";
  std::ofstream(bad)
      << "[hand]\nname = \"x\"\nurdf = \"" << TETHER_SOURCE_DIR
      << "/sim/models/hand16/hand16.urdf\"\npalm_link = \"hand16_palm\"\n[[finger]]\nname = \"thumb\"\ntip_link = \"nope\"\n";
  try {
    HandModel::load(bad);
    FAIL() << "a missing tip link must throw";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("no tip link 'nope'"), std::string::npos) << e.what();
  }
}

TEST(HandModel, KdlFingertipsMatchMujocoSitesWithTheCouplingApplied) {
  const HandModel h = HandModel::load(hand_toml());
  char err[1000] = "";
  const std::string xml = std::string(TETHER_SOURCE_DIR) + "/sim/models/hand16/hand16.xml";
  std::unique_ptr<mjModel, MjModelDeleter> m(mj_loadXML(xml.c_str(), nullptr, err, sizeof err));
  ASSERT_TRUE(m) << err;
  std::unique_ptr<mjData, MjDataDeleter> d(mj_makeData(m.get()));
  std::vector<int> qadr;
  for (const auto& l : h.joint_limits()) {
    const int j = mj_name2id(m.get(), mjOBJ_JOINT, l.name.c_str());
    ASSERT_GE(j, 0) << l.name;
    EXPECT_NEAR(m->jnt_range[2 * j], l.lower, 1e-9);
    EXPECT_NEAR(m->jnt_range[2 * j + 1], l.upper, 1e-9);
    qadr.push_back(m->jnt_qposadr[j]);
  }
  EXPECT_EQ(m->nu, h.num_variables()) << "one actuator per independent joint";
  EXPECT_EQ(m->neq, 3) << "one equality per coupling";
  std::mt19937_64 rng(3);
  double worst = 0;
  for (int k = 0; k < 300; ++k) {
    const Eigen::VectorXd v = random_variables(h, rng);
    const Eigen::VectorXd q = h.joints_from_variables(v);
    for (int j = 0; j < h.num_joints(); ++j) d->qpos[qadr[j]] = q[j];
    mj_kinematics(m.get(), d.get());
    const auto kin = h.kinematics(v);
    for (size_t f = 0; f < h.fingers().size(); ++f) {
      const int site = mj_name2id(m.get(), mjOBJ_SITE, h.fingers()[f].tip_link.c_str());
      ASSERT_GE(site, 0);
      worst = std::max(worst, (Eigen::Vector3d(d->site_xpos + 3 * site) - kin.tips[f]).norm());
    }
  }
  EXPECT_LT(worst, 1e-9);
}

TEST(HandModel, MountedOnArm7TheMujocoModelLoadsAndTheHandSitsOnTheFlange) {
  char err[1000] = "";
  const std::string xml = std::string(TETHER_SOURCE_DIR) + "/sim/models/arm7_hand16/arm7_hand16.xml";
  std::unique_ptr<mjModel, MjModelDeleter> m(mj_loadXML(xml.c_str(), nullptr, err, sizeof err));
  ASSERT_TRUE(m) << err;
  EXPECT_EQ(m->nu, 7 + 13);
  const RobotModel arm = RobotModel::load_urdf_file(std::string(TETHER_SOURCE_DIR) + "/sim/models/arm7_hand16/arm7_hand16.urdf",
                                                    RobotModelOptions{"base_link", "index_tip"});
  EXPECT_EQ(arm.num_joints(), 7 + 4);  // the arm's joints then the index finger's (abd, mcp, pip, dip)
  std::unique_ptr<mjData, MjDataDeleter> d(mj_makeData(m.get()));
  mj_kinematics(m.get(), d.get());
  const int site = mj_name2id(m.get(), mjOBJ_SITE, "index_tip");
  const Eigen::Vector3d kdl = arm.forward_kinematics(Eigen::VectorXd::Zero(arm.num_joints())).translation();
  EXPECT_LT((Eigen::Vector3d(d->site_xpos + 3 * site) - kdl).norm(), 1e-9);
}

TEST(HandModel, TipJacobiansMatchFiniteDifferences) {
  const HandModel h = HandModel::load(hand_toml());
  std::mt19937_64 rng(5);
  for (int k = 0; k < 20; ++k) {
    const Eigen::VectorXd v = random_variables(h, rng);
    const auto kin = h.kinematics(v, true);
    for (int i = 0; i < h.num_variables(); ++i) {
      Eigen::VectorXd vp = v, vm = v;
      vp[i] += 1e-6;
      vm[i] -= 1e-6;
      const auto kp = h.kinematics(vp), km = h.kinematics(vm);
      for (size_t f = 0; f < h.fingers().size(); ++f)
        EXPECT_LT(((kp.tips[f] - km.tips[f]) / 2e-6 - kin.tip_jacobians[f].col(i)).norm(), 1e-6);
    }
  }
}

TEST(HandModel, CollisionGradientsMatchFiniteDifferencesForNearPairs) {
  const HandModel h = HandModel::load(hand_toml());
  std::mt19937_64 rng(11);
  int checked = 0;
  Eigen::Matrix<double, 3, Eigen::Dynamic> ja, jb;
  for (int k = 0; k < 400 && checked < 40; ++k) {
    const Eigen::VectorXd v = random_variables(h, rng);
    const auto kin = h.kinematics(v);
    for (const auto& p : h.self_pairs()) {
      const auto d = h.pair_distance(kin, p);
      if (!(d.distance_m > 0.002 && d.distance_m < 0.02)) continue;
      const auto& A = h.bodies()[p.a];
      const auto& B = h.bodies()[p.b];
      h.point_jacobian(kin, A.finger, A.segment, d.point_a, ja);
      h.point_jacobian(kin, B.finger, B.segment, d.point_b, jb);
      const Eigen::RowVectorXd grad = d.direction.transpose() * (ja - jb);
      for (int i = 0; i < h.num_variables(); ++i) {
        Eigen::VectorXd vp = v, vm = v;
        vp[i] += 1e-6;
        vm[i] -= 1e-6;
        const double fd =
            (h.pair_distance(h.kinematics(vp), p).distance_m - h.pair_distance(h.kinematics(vm), p).distance_m) / 2e-6;
        EXPECT_NEAR(grad[i], fd, 1e-3 + 0.03 * std::abs(fd)) << A.link << " vs " << B.link << " variable " << i;
      }
      ++checked;
    }
  }
  EXPECT_GE(checked, 20);
}

TEST(HandModel, SelfCollisionIsFoundWhereTheFingersCross) {
  const HandModel h = HandModel::load(hand_toml());
  Eigen::VectorXd v = Eigen::VectorXd::Zero(h.num_variables()).cwiseMax(h.variable_lower()).cwiseMin(h.variable_upper());
  EXPECT_GT(h.min_self_distance(h.kinematics(v)), 0.0) << "the rest pose is free";
  // Index abducted toward the middle finger as far as it goes, the middle finger toward it.
  const auto idx = h.finger_variables(h.finger_index("index"));
  const auto mid = h.finger_variables(h.finger_index("middle"));
  v[idx[0]] = h.variable_lower()[idx[0]];
  v[mid[0]] = h.variable_upper()[mid[0]];
  int pair = -1;
  EXPECT_LT(h.min_self_distance(h.kinematics(v), &pair), 0.0);
  ASSERT_GE(pair, 0);
  const auto& p = h.self_pairs()[pair];
  EXPECT_NE(h.bodies()[p.a].link.find("index"), std::string::npos);
  EXPECT_NE(h.bodies()[p.b].link.find("middle"), std::string::npos);
}

TEST(HumanHand, AnglesReadBackFromKeypointsForEveryPoseAndSize) {
  for (const HumanHandSize& s : {HumanHandSize::small(), HumanHandSize::medium(), HumanHandSize::large()}) {
    const HumanHand hand(s);
    for (const HandPose& p : hand_pose_suite(hand)) {
      const HandKeypoints kp = hand.keypoints(p.angles);
      // Through an arbitrary device frame and back.
      Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
      T.linear() = Eigen::AngleAxisd(2.0, Eigen::Vector3d(0.3, -1, 0.2).normalized()).toRotationMatrix();
      T.translation() = Eigen::Vector3d(0.3, 0.1, -0.5);
      HandKeypoints dev;
      for (int i = 0; i < hand_keypoint::kCount; ++i) dev[i] = T * kp[i];
      const auto palm = palm_frame_from_keypoints(dev);
      ASSERT_TRUE(palm);
      EXPECT_LT((palm->matrix() - T.matrix()).cwiseAbs().maxCoeff(), 1e-9) << "the model's frame is its keypoints' palm frame";
      const HumanHandAngles a = estimate_hand_angles(keypoints_in_palm_frame(dev, *palm));
      for (int f = 0; f < kHumanFingers; ++f)
        for (int j = 0; j < 4; ++j)
          EXPECT_NEAR(a.finger[f][j], p.angles.finger[f][j], 1e-6) << s.name << " " << p.name << " " << f << "," << j;
    }
  }
}

TEST(HumanHand, PinchPosesReallyPinchForEveryHandSize) {
  for (const HumanHandSize& s : {HumanHandSize::small(), HumanHandSize::medium(), HumanHandSize::large()}) {
    const HumanHand hand(s);
    const auto suite = hand_pose_suite(hand);
    const HandKeypoints pinch = hand.keypoints(find_pose(suite, "pinch").angles);
    EXPECT_NEAR((pinch[hand_keypoint::kThumbTip] - pinch[hand_keypoint::kIndexTip]).norm(), 0.012, 1e-3) << s.name;
    const HandKeypoints open = hand.keypoints(find_pose(suite, "open").angles);
    EXPECT_GT((open[hand_keypoint::kThumbTip] - open[hand_keypoint::kIndexTip]).norm(), 0.06) << s.name;
  }
  const HumanHand small(HumanHandSize::small()), large(HumanHandSize::large());
  EXPECT_GT(large.palm_length_m() / small.palm_length_m(), 1.2);
}

TEST(HumanHand, ALeftHandReadsAsARightHandInItsPalmFrame) {
  const HumanHand hand;
  const HandPose& p = find_pose(hand_pose_suite(hand), "tripod");
  const HandKeypoints right = hand.keypoints(p.angles);
  HandKeypoints left;
  for (int i = 0; i < hand_keypoint::kCount; ++i)
    left[i] = Eigen::Vector3d(right[i].x(), -right[i].y(), right[i].z());  // a mirror image
  const auto palm = palm_frame_from_keypoints(left, true);
  ASSERT_TRUE(palm);
  const HandKeypoints back = keypoints_in_palm_frame(left, *palm, true);
  for (int i = 0; i < hand_keypoint::kCount; ++i) EXPECT_LT((back[i] - right[i]).norm(), 1e-9) << i;
}

// One robot description, two files: KDL (from the URDF) and MuJoCo (from the MJCF) must agree on
// the TCP pose everywhere in the joint space, and on the joint limits.
#include <gtest/gtest.h>
#include <mujoco/mujoco.h>

#include <memory>
#include <set>

#include <fcl/narrowphase/distance.h>
#include <fcl/geometry/shape/box.h>

#include <map>

#include "common/robot/robot_model.hpp"
#include "tests/support/pingpong.hpp"  // splitmix64

using namespace tether;

namespace {

struct MjModelDeleter {
  void operator()(mjModel* m) const { mj_deleteModel(m); }
};
struct MjDataDeleter {
  void operator()(mjData* d) const { mj_deleteData(d); }
};

std::string model_path(const std::string& robot, const std::string& ext) {
  return std::string(TETHER_SOURCE_DIR) + "/sim/models/" + robot + "/" + robot + ext;
}

class RobotModels : public ::testing::TestWithParam<std::string> {};

}  // namespace

TEST_P(RobotModels, KdlFromUrdfMatchesMujocoSiteOver1000Configurations) {
  const std::string robot = GetParam();
  const RobotModel model = RobotModel::load_urdf_file(model_path(robot, ".urdf"));
  char err[1000] = "";
  std::unique_ptr<mjModel, MjModelDeleter> m(mj_loadXML(model_path(robot, ".xml").c_str(), nullptr, err, sizeof err));
  ASSERT_TRUE(m) << err;
  std::unique_ptr<mjData, MjDataDeleter> d(mj_makeData(m.get()));
  const int site = mj_name2id(m.get(), mjOBJ_SITE, "tcp");
  ASSERT_GE(site, 0);

  std::vector<int> qadr;
  for (const auto& lim : model.joint_limits()) {
    const int j = mj_name2id(m.get(), mjOBJ_JOINT, lim.name.c_str());
    ASSERT_GE(j, 0) << lim.name << " is in the URDF chain but not in the MJCF";
    EXPECT_NEAR(m->jnt_range[2 * j], lim.lower, 1e-9) << lim.name;
    EXPECT_NEAR(m->jnt_range[2 * j + 1], lim.upper, 1e-9) << lim.name;
    qadr.push_back(m->jnt_qposadr[j]);
  }

  uint64_t rng = 2026;
  double worst_pos = 0, worst_rot = 0;
  for (int k = 0; k < 1000; ++k) {
    Eigen::VectorXd q(model.num_joints());
    for (int i = 0; i < model.num_joints(); ++i) {
      const auto& lim = model.joint_limits()[i];
      q[i] = lim.lower + (lim.upper - lim.lower) * tether::testing::uniform01(rng);
      d->qpos[qadr[i]] = q[i];
    }
    mj_kinematics(m.get(), d.get());
    const Eigen::Isometry3d kdl = model.forward_kinematics(q);
    const Eigen::Vector3d mj_p(d->site_xpos[3 * site], d->site_xpos[3 * site + 1], d->site_xpos[3 * site + 2]);
    Eigen::Matrix3d mj_R;
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 3; ++c) mj_R(r, c) = d->site_xmat[9 * site + 3 * r + c];
    worst_pos = std::max(worst_pos, (kdl.translation() - mj_p).norm());
    worst_rot = std::max(worst_rot, Eigen::AngleAxisd(kdl.linear().transpose() * mj_R).angle());
  }
  EXPECT_LT(worst_pos, 1e-6) << robot;
  EXPECT_LT(worst_rot, 1e-6) << robot;
  char figures[128];
  std::snprintf(figures, sizeof figures, "%s: worst TCP error %.3e m, %.3e rad", robot.c_str(), worst_pos, worst_rot);
  RecordProperty("figures", figures);
  std::printf("%s\n", figures);
}

TEST_P(RobotModels, NothingIsHardCodedToOneRobot) {
  const RobotModel model = RobotModel::load_urdf_file(model_path(GetParam(), ".urdf"));
  EXPECT_EQ(model.num_joints(), GetParam() == "arm7" ? 7 : 6);
  for (const auto& lim : model.joint_limits()) {
    EXPECT_LT(lim.lower, lim.upper) << lim.name;
    EXPECT_GT(lim.velocity, 0) << lim.name;
    EXPECT_GT(lim.effort, 0) << lim.name;
  }
  // Every chain link has collision geometry except the frame-only TCP.
  std::set<std::string> with_shapes;
  for (const auto& s : model.collision_shapes()) with_shapes.insert(s.link);
  for (const auto& l : model.segment_links())
    if (l != "tcp") {
      EXPECT_TRUE(with_shapes.count(l)) << l << " has no collision shape";
    }
  EXPECT_TRUE(with_shapes.count("base_link"));
  EXPECT_TRUE(model.adjacent("link1", "link2"));
  EXPECT_FALSE(model.adjacent("link1", "link3"));
}

INSTANTIATE_TEST_SUITE_P(Shipped, RobotModels, ::testing::Values("arm7", "arm6"));

TEST(RobotModel, LoadErrorsAreOneLineReasons) {
  auto error = [](const std::function<void()>& f) -> std::string {
    try {
      f();
    } catch (const std::exception& e) {
      return e.what();
    }
    return "";
  };
  EXPECT_NE(error([] { RobotModel::load_urdf_file("/nonexistent.urdf"); }).find("cannot read URDF"), std::string::npos);
  EXPECT_NE(error([] { RobotModel::load_urdf_string("<robot", {}); }).find("does not parse"), std::string::npos);
  RobotModelOptions o;
  o.tip_link = "wrist_camera";
  EXPECT_NE(error([&] { RobotModel::load_urdf_file(model_path("arm7", ".urdf"), o); }).find("no tip link 'wrist_camera'"),
            std::string::npos);
  const std::string no_limit =
      "<robot name='r'><link name='base_link'/><link name='tcp'/>"
      "<joint name='j' type='revolute'><parent link='base_link'/><child link='tcp'/><axis xyz='0 0 1'/></joint></robot>";
  // urdfdom itself rejects a revolute joint without limits; either way the reason names it.
  EXPECT_NE(error([&] { RobotModel::load_urdf_string(no_limit, {}); }), "");
  // Limits that cannot be right are refused with the joint named, not turned into a servo that
  // clamps every joint to nothing or divides by a zero velocity.
  auto urdf_with = [](const std::string& limit) {
    return "<robot name='r'><link name='base_link'/><link name='tcp'/>"
           "<joint name='elbow' type='revolute'><parent link='base_link'/><child link='tcp'/><axis xyz='0 0 1'/>" +
           limit + "</joint></robot>";
  };
  const std::string inverted =
      error([&] { RobotModel::load_urdf_string(urdf_with("<limit lower='1' upper='-1' velocity='1' effort='1'/>"), {}); });
  EXPECT_NE(inverted.find("joint 'elbow'"), std::string::npos) << inverted;
  EXPECT_NE(inverted.find("lower limit"), std::string::npos) << inverted;
  const std::string no_speed =
      error([&] { RobotModel::load_urdf_string(urdf_with("<limit lower='-1' upper='1' velocity='0' effort='1'/>"), {}); });
  EXPECT_NE(no_speed.find("joint 'elbow'"), std::string::npos) << no_speed;
  EXPECT_NE(no_speed.find("velocity limit"), std::string::npos) << no_speed;
}

// A link whose collision geometry is a mesh must not silently become a link without geometry: the
// servo's collision limit and the planner would then let it pass through the table.
TEST(RobotModel, AMeshCollisionGeometryIsRefusedNotDropped) {
  const std::string urdf =
      "<robot name='r'><link name='base_link'/>"
      "<link name='forearm'><collision><geometry><mesh filename='forearm.stl'/></geometry></collision></link>"
      "<joint name='elbow' type='revolute'><parent link='base_link'/><child link='forearm'/><axis xyz='0 0 1'/>"
      "<limit lower='-1' upper='1' velocity='1' effort='1'/></joint>"
      "<link name='tcp'/><joint name='tcp_joint' type='fixed'><parent link='forearm'/><child link='tcp'/></joint></robot>";
  std::string what;
  try {
    const RobotModel model = RobotModel::load_urdf_string(urdf, {}, "forearm.urdf");
    what = "loaded with " + std::to_string(model.collision_shapes().size()) + " collision shapes";
  } catch (const std::exception& e) {
    what = e.what();
  }
  EXPECT_NE(what.find("link 'forearm'"), std::string::npos) << what;
  EXPECT_NE(what.find("mesh"), std::string::npos) << what;
  EXPECT_NE(what.find("forearm.stl"), std::string::npos) << what;
  EXPECT_EQ(what.find('\n'), std::string::npos) << "one line: " << what;
}

TEST(RobotModel, TipOffsetMovesTheTcp) {
  RobotModelOptions o;
  o.tip_offset = Eigen::Isometry3d(Eigen::Translation3d(0, 0, 0.05));
  const RobotModel plain = RobotModel::load_urdf_file(model_path("arm7", ".urdf"));
  const RobotModel offset = RobotModel::load_urdf_file(model_path("arm7", ".urdf"), o);
  Eigen::VectorXd q = Eigen::VectorXd::Zero(7);
  // Straight up at zero: the offset adds 5 cm of height.
  EXPECT_NEAR(offset.forward_kinematics(q).translation().z() - plain.forward_kinematics(q).translation().z(), 0.05, 1e-12);
  EXPECT_NEAR(plain.forward_kinematics(q).translation().z(),
              0.1575 + 0.2025 + 0.2045 + 0.2155 + 0.1845 + 0.2155 + 0.081 + 0.045 + 0.075,  // flange + TCP offset
              1e-12);
}

// FCL shapes from the URDF are placed where the geometry says: analytic distances to a table.
namespace {
double min_distance_to_box(const RobotModel& model, const Eigen::VectorXd& q, const fcl::Boxd& box,
                           const Eigen::Isometry3d& box_pose, std::string* nearest) {
  const auto poses = model.link_poses(q);
  std::map<std::string, Eigen::Isometry3d> link_pose{{model.base_link(), Eigen::Isometry3d::Identity()}};
  for (size_t i = 0; i < poses.size(); ++i) link_pose[model.segment_links()[i]] = poses[i];
  double best = 1e9;
  for (const auto& s : model.collision_shapes()) {
    const Eigen::Isometry3d T = link_pose.at(s.link) * s.link_from_shape;
    fcl::DistanceRequestd req;
    req.gjk_solver_type = fcl::GST_INDEP;  // libccd (the default) is off by ~1e-5 m on cylinder-box
    fcl::DistanceResultd res;
    fcl::distance(s.geometry.get(), fcl::Transform3d(T.matrix()), &box, fcl::Transform3d(box_pose.matrix()), req, res);
    if (res.min_distance < best) {
      best = res.min_distance;
      *nearest = s.link;
    }
  }
  return best;
}
}  // namespace

TEST(RobotModel, FclDistancesToATableMatchTheGeometry) {
  const RobotModel model = RobotModel::load_urdf_file(model_path("arm7", ".urdf"));
  const fcl::Boxd table(2.0, 2.0, 0.1);
  // joint2 = +90 deg lays the arm along +x at the shoulder height (0.36 m); link2..link7 are
  // horizontal cylinders, the widest (link2 and link3, r = 0.06) lowest at 0.30 m.
  Eigen::VectorXd q = Eigen::VectorXd::Zero(7);
  q[1] = M_PI / 2;
  for (double gap : {0.15, 0.08, 0.02}) {
    const double top = 0.36 - 0.06 - gap;
    Eigen::Isometry3d pose = Eigen::Isometry3d::Identity();
    pose.translation() = Eigen::Vector3d(1.35, 0, top - 0.05);  // x from 0.35 m: clear of the base
    std::string nearest;
    const double d = min_distance_to_box(model, q, table, pose, &nearest);
    EXPECT_NEAR(d, gap, 1e-6) << "table top at " << top;
    EXPECT_TRUE(nearest == "link2" || nearest == "link3") << nearest;  // both r = 0.06, same height
  }
  // Straight up (q = 0) the arm is far above a table at 0.3 m below the base: distance 0.3 m
  // from the base cylinder's bottom (z = 0).
  Eigen::Isometry3d below = Eigen::Isometry3d::Identity();
  below.translation() = Eigen::Vector3d(0, 0, -0.3 - 0.05);
  std::string nearest;
  EXPECT_NEAR(min_distance_to_box(model, Eigen::VectorXd::Zero(7), table, below, &nearest), 0.3, 1e-6);
  EXPECT_EQ(nearest, "base_link");
}

TEST(RobotModel, MovedAndCopiedModelsKeepWorkingForwardKinematics) {
  // KDL's FK solver holds a reference to its chain: a model that was moved (into a unique_ptr,
  // a vector) must not keep using the moved-from chain.
  RobotModel original = RobotModel::load_urdf_file(model_path("arm7", ".urdf"));
  const Eigen::VectorXd q = Eigen::VectorXd::Constant(7, 0.3);
  const Eigen::Isometry3d expected = original.forward_kinematics(q);
  auto moved = std::make_unique<RobotModel>(std::move(original));
  std::vector<RobotModel> copies(3, *moved);
  for (const auto& m : copies) EXPECT_LT((m.forward_kinematics(q).translation() - expected.translation()).norm(), 1e-15);
  EXPECT_LT((moved->forward_kinematics(q).translation() - expected.translation()).norm(), 1e-15);
}

// Bring your own robot: a URDF the repository's generator never wrote (tests/robots/armx) goes
// through `tether-robot import` to a robot folder that every check passes and the whole loop runs;
// each fault planted in a robot folder is caught by the check that owns it, with its reason.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <regex>
#include <sstream>

#include "common/robot/robot_description.hpp"
#include "common/robot/robot_model.hpp"
#include "tools/robot/robot_check.hpp"
#include "tools/robot/task_home.hpp"
#include "tests/robot/robot_folders.hpp"
#include "tools/robot/urdf_import.hpp"

using namespace tether;
using namespace tether::testing;

TEST(RobotImport, AThirdArmPassesEveryCheckAndItsHomeIsTheTasksHome) {
  const RobotCheckReport r = check_robot(imported_armx());
  for (const auto& c : r.checks) std::printf("  %s %s: %s\n", c.pass ? "PASS" : "FAIL", c.name.c_str(), c.detail.c_str());
  EXPECT_TRUE(r.pass());
  for (const std::string name :
       {"files", "chain", "limits", "collision_geometry", "mjcf", "fk", "allowed_collisions", "home", "reachability"})
    EXPECT_NE(find(r, name), nullptr) << "no " << name << " check ran";

  const RobotDescription d = RobotDescription::load(imported_armx() + "/robot.toml");
  const RobotModel model = RobotModel::load_urdf_file(d.urdf, {d.base_link, d.tip_link});
  ASSERT_EQ(model.num_joints(), 6);
  const Eigen::Isometry3d tcp = model.forward_kinematics(Eigen::Map<const Eigen::VectorXd>(d.home.data(), 6));
  EXPECT_LT((tcp.translation() - task_home_tcp().translation()).norm(), 1e-4);
  EXPECT_EQ(d.gripper_joint, "finger_left_joint");
  EXPECT_EQ(d.finger_geoms, (std::vector<std::string>{"finger_left_geom", "finger_right_geom"}));
  // The folder is what --robot takes.
  const RobotFiles files = robot_files(imported_armx());
  EXPECT_EQ(files.name, "armx");
  EXPECT_TRUE(fs::is_regular_file(files.scene));
  EXPECT_TRUE(fs::is_regular_file(files.planner_scene));
}

TEST(RobotImport, TheShippedArmsPassTheSameChecks) {
  for (const std::string robot : {"arm7", "arm6"}) {
    const RobotCheckReport r = check_robot(robot);
    for (const auto& c : r.checks)
      if (!c.pass) ADD_FAILURE() << robot << " " << c.name << ": " << c.detail;
    EXPECT_TRUE(r.pass()) << robot;
  }
}

TEST(RobotCheckFaults, AnMjcfJointAxisThatIsNotTheUrdfsFailsForwardKinematics) {
  const std::string d = copy_of_armx("fault-axis");
  const std::string mjcf = d + "/armx.xml";
  write(mjcf, replace_once(read(mjcf), "<joint name=\"joint3\" type=\"hinge\" axis=\"1 0 0\"",
                           "<joint name=\"joint3\" type=\"hinge\" axis=\"0 1 0\""));
  const RobotCheckReport r = check_robot(d);
  ASSERT_NE(find(r, "fk"), nullptr);
  EXPECT_FALSE(find(r, "fk")->pass);
  EXPECT_NE(find(r, "fk")->detail.find("not the same arm"), std::string::npos) << find(r, "fk")->detail;
  EXPECT_FALSE(r.pass());
}

TEST(RobotCheckFaults, AnMjcfRangeThatIsNotTheUrdfsIsNamed) {
  const std::string d = copy_of_armx("fault-range");
  const std::string mjcf = d + "/armx.xml";
  write(mjcf, replace_once(read(mjcf), "range=\"-1.9 2.2\"", "range=\"-1.9 2.5\""));
  const RobotCheckReport r = check_robot(d);
  ASSERT_NE(find(r, "mjcf"), nullptr);
  EXPECT_FALSE(find(r, "mjcf")->pass);
  EXPECT_NE(find(r, "mjcf")->detail.find("joint2: MJCF range"), std::string::npos) << find(r, "mjcf")->detail;
}

TEST(RobotCheckFaults, AMovingLinkWithoutCollisionGeometryIsNamed) {
  const std::string d = copy_of_armx("fault-geometry");
  const std::string urdf = d + "/armx.urdf";
  // link3's only <collision> removed: the servo would let the forearm through the table.
  const std::regex link3_collision("(<link name=\"link3\">[\\s\\S]*?)<collision>[\\s\\S]*?</collision>");
  write(urdf, std::regex_replace(read(urdf), link3_collision, "$1", std::regex_constants::format_first_only));
  const RobotCheckReport r = check_robot(d);
  ASSERT_NE(find(r, "collision_geometry"), nullptr);
  EXPECT_FALSE(find(r, "collision_geometry")->pass);
  EXPECT_NE(find(r, "collision_geometry")->detail.find("link3 (moved by joint3)"), std::string::npos)
      << find(r, "collision_geometry")->detail;
}

TEST(RobotCheckFaults, AHomeAwayFromTheTasksHomeIsMeasured) {
  const std::string d = copy_of_armx("fault-home");
  const std::string toml = d + "/robot.toml";
  const RobotDescription before = RobotDescription::load(toml);
  std::ostringstream home;
  home << "home = [";
  for (size_t i = 0; i < before.home.size(); ++i) home << (i ? ", " : "") << before.home[i] + (i == 0 ? 0.1 : 0.0);
  home << "]";
  write(toml, std::regex_replace(read(toml), std::regex("home = \\[[^\\]]*\\]"), home.str()));
  const RobotCheckReport r = check_robot(d);
  ASSERT_NE(find(r, "home"), nullptr);
  EXPECT_FALSE(find(r, "home")->pass);
  EXPECT_NE(find(r, "home")->detail.find("mm and"), std::string::npos) << find(r, "home")->detail;
}

TEST(RobotCheckFaults, InvertedLimitsAndMeshesAreRefusedWithTheirReason) {
  const std::string inverted = folder("fault-limits");
  fs::create_directories(inverted);
  write(inverted + "/armx.urdf", replace_once(read(armx_urdf()), "lower=\"-2.6\" upper=\"2.6\"", "lower=\"2.6\" upper=\"-2.6\""));
  std::string why;
  try {
    import_urdf(inverted + "/armx.urdf", inverted, {});
  } catch (const std::exception& e) {
    why = e.what();
  }
  EXPECT_NE(why.find("joint 'joint3'"), std::string::npos) << why;

  const std::string mesh = folder("fault-mesh");
  fs::create_directories(mesh);
  write(mesh + "/armx.urdf", replace_once(read(armx_urdf()), "<geometry><cylinder radius=\"0.05\" length=\"0.2\"/></geometry>",
                                          "<geometry><mesh filename=\"forearm.stl\"/></geometry>"));
  why.clear();
  try {
    import_urdf(mesh + "/armx.urdf", mesh, {});
  } catch (const std::exception& e) {
    why = e.what();
  }
  EXPECT_NE(why.find("link 'link3'"), std::string::npos) << why;
  EXPECT_NE(why.find("forearm.stl"), std::string::npos) << why;
}

TEST(RobotCheckFaults, AnArmTooShortForTheTaskGetsNoHome) {
  const std::string d = folder("fault-short");
  fs::create_directories(d);
  // Upper arm 0.40 -> 0.10 m and forearm 0.20 -> 0.05 m: the task's home TCP is out of reach.
  std::string urdf = replace_once(read(armx_urdf()), "<origin xyz=\"0 0 0.4\" rpy=\"0 0 0\"/><axis xyz=\"1 0 0\"/>",
                                  "<origin xyz=\"0 0 0.1\" rpy=\"0 0 0\"/><axis xyz=\"1 0 0\"/>");
  urdf = replace_once(urdf, "<origin xyz=\"0 0 0.2\" rpy=\"0 0 0\"/><axis xyz=\"0 0 1\"/>",
                      "<origin xyz=\"0 0 0.05\" rpy=\"0 0 0\"/><axis xyz=\"0 0 1\"/>");
  write(d + "/armx.urdf", urdf);
  std::string why;
  try {
    import_urdf(d + "/armx.urdf", d, {});
  } catch (const std::exception& e) {
    why = e.what();
  }
  EXPECT_NE(why.find("no collision-free home for the task's home TCP"), std::string::npos) << why;
}

// tether-servo's node gets the scene's obstacles through the ObstacleReader it is given, so the
// servo links no simulator (the MuJoCo reader lives in sim/follower/scene_obstacles).
#include <gtest/gtest.h>

#include <fcl/geometry/shape/box.h>

#include "services/servo/servo_node.hpp"

using namespace tether;

namespace {
ServoNodeOptions arm7(const std::string& scene) {
  ServoNodeOptions o;
  o.robot_config = std::string(TETHER_SOURCE_DIR) + "/sim/models/arm7/arm7.toml";
  o.scene = scene;
  return o;
}
}  // namespace

TEST(ServoNode, TheSceneIsReadByTheReaderItIsGivenWithTheRobotsOwnBodiesLeftOut) {
  std::string asked_scene, asked_base;
  std::set<std::string> asked_bodies;
  int calls = 0;
  auto reader = [&](const std::string& scene, const std::string& base, const std::set<std::string>& bodies) {
    ++calls;
    asked_scene = scene;
    asked_base = base;
    asked_bodies = bodies;
    Obstacle wall;
    wall.name = "wall";
    wall.geometry = std::make_shared<fcl::Box<double>>(0.1, 2, 2);
    wall.pose.translation() = Eigen::Vector3d(0.6, 0, 0.5);
    return std::vector<Obstacle>{wall};
  };
  ServoNode node(arm7("/any/scene.xml"), reader);
  EXPECT_EQ(calls, 1);
  EXPECT_EQ(asked_scene, "/any/scene.xml");
  EXPECT_EQ(asked_base, "base_link");
  EXPECT_TRUE(asked_bodies.count("base_link")) << "the robot's base is not an obstacle";
  EXPECT_TRUE(asked_bodies.count("tcp") || asked_bodies.size() > 5) << "its links are not either";
}

TEST(ServoNode, NoSceneAsksNoReaderAndASceneWithoutAReaderIsRefusedWithItsReason) {
  int calls = 0;
  auto reader = [&](const std::string&, const std::string&, const std::set<std::string>&) {
    ++calls;
    return std::vector<Obstacle>{};
  };
  ServoNode without_scene(arm7(""), reader);
  EXPECT_EQ(calls, 0);
  ServoNode no_reader_needed(arm7(""), ObstacleReader{});
  try {
    ServoNode node(arm7("/any/scene.xml"), ObstacleReader{});
    FAIL() << "a scene nobody can read was accepted";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("/any/scene.xml"), std::string::npos) << e.what();
  }
  auto failing = [](const std::string& scene, const std::string&, const std::set<std::string>&) -> std::vector<Obstacle> {
    throw std::runtime_error(scene + ": no such file");
  };
  EXPECT_THROW(ServoNode(arm7("/missing.xml"), failing), std::runtime_error);
}

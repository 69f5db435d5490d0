#pragma once
// What the stack needs to know about a robot beyond its URDF and MJCF: the robot TOML
// (sim/models/<robot>/<robot>.toml; docs/guides/robots.md says how to write one for your arm).
#include <string>
#include <vector>

namespace tether {

struct RobotDescription {
  std::string name, urdf, mjcf, base_link, tip_link, gripper_joint, gripper_actuator;
  double gripper_travel_m = 0.04;
  std::vector<double> home;
  static RobotDescription load(const std::string& toml_path);  // paths made absolute
};

}  // namespace tether

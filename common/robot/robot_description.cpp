#include "common/robot/robot_description.hpp"

#include <filesystem>
#include <stdexcept>

#include "common/config.hpp"

namespace tether {

RobotDescription RobotDescription::load(const std::string& toml_path) {
  Config cfg = Config::load_file(toml_path);
  const std::string dir = std::filesystem::path(toml_path).parent_path().string();
  RobotDescription r;
  r.name = cfg.get_string("robot.name", "");
  r.urdf = resolve_path(cfg.get_string("robot.urdf", ""), dir);
  r.mjcf = resolve_path(cfg.get_string("robot.mjcf", ""), dir);
  r.base_link = cfg.get_string("robot.base_link", "base_link");
  r.tip_link = cfg.get_string("robot.tip_link", "tcp");
  r.gripper_joint = cfg.get_string("robot.gripper_joint", "");
  r.gripper_actuator = cfg.get_string("robot.gripper_actuator", "");
  r.gripper_travel_m = cfg.get_double("robot.gripper_travel_m", 0.04, 1e-4, 1.0);
  r.home = cfg.get_doubles("robot.home", {});
  cfg.finish();
  if (r.name.empty() || r.urdf.empty()) throw ConfigError(toml_path + ": robot.name and robot.urdf are required");
  return r;
}

}  // namespace tether

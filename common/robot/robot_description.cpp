#include "common/robot/robot_description.hpp"

#include <filesystem>
#include <stdexcept>

#include "common/config.hpp"
#include "common/data_dir.hpp"

namespace tether {
namespace fs = std::filesystem;

RobotDescription RobotDescription::load(const std::string& toml_path) {
  Config cfg = Config::load_file(toml_path);
  const std::string dir = fs::path(toml_path).parent_path().string();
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
  r.scene = resolve_path(cfg.get_string("robot.scene", ""), dir);
  r.planner_scene = resolve_path(cfg.get_string("robot.planner_scene", ""), dir);
  r.finger_geoms = cfg.get_strings("robot.finger_geoms", r.finger_geoms);
  cfg.finish();
  if (r.name.empty() || r.urdf.empty()) throw ConfigError(toml_path + ": robot.name and robot.urdf are required");
  return r;
}

std::vector<std::string> shipped_robots() {
  return {"arm7", "arm6"};
}

RobotFiles robot_files(const std::string& robot) {
  if (robot.empty()) throw std::runtime_error("no robot named (a shipped arm: arm7 | arm6, or a robot folder)");
  std::string toml;
  if (robot.find('/') == std::string::npos && !fs::is_directory(robot)) {
    toml = data_path("sim/models/" + robot + "/" + robot + ".toml");
    if (!fs::is_regular_file(toml))
      throw std::runtime_error("robot '" + robot +
                               "': not a shipped arm (arm7 | arm6) and no folder of that name holds robot.toml");
  } else {
    if (!fs::is_directory(robot)) throw std::runtime_error("robot folder '" + robot + "': no such folder");
    toml = (fs::path(robot) / "robot.toml").string();
    if (!fs::is_regular_file(toml))
      throw std::runtime_error("robot folder '" + robot + "' holds no robot.toml (tether-robot import writes one)");
  }
  toml = fs::absolute(toml).lexically_normal().string();
  const RobotDescription d = RobotDescription::load(toml);
  if (d.scene.empty()) throw std::runtime_error(toml + ": robot.scene is required (the pick/place scene that includes the MJCF)");
  return {d.name, toml, d.scene, d.planner_scene};
}

void fill_robot_files(std::string& robot_config, std::string& scene, const std::string& robot) {
  if (robot_config.empty()) robot_config = robot_files(robot).config;
  if (scene.empty()) scene = RobotDescription::load(robot_config).scene;
  if (scene.empty()) throw std::runtime_error(robot_config + ": names no robot.scene, and the config names no scene");
}

std::string get_robot(Config& cfg, const std::string& key, const std::string& default_value) {
  std::string robot = cfg.get_string(key, default_value);
  for (const auto& name : shipped_robots())
    if (robot == name) return robot;
  robot = resolve_path(robot, fs::path(cfg.source()).parent_path().string());
  try {
    robot_files(robot);
  } catch (const std::exception& e) {
    throw ConfigError(cfg.source() + ": " + key + ": " + e.what());
  }
  return robot;
}

CLI::Validator robot_argument() {
  return CLI::Validator(
      [](std::string& value) -> std::string {
        try {
          // A shipped name is resolved later, once --data-dir (parsed after this check) is known.
          for (const auto& name : shipped_robots())
            if (value == name && !fs::is_directory(value)) return "";
          robot_files(value);
          return "";
        } catch (const std::exception& e) {
          return e.what();
        }
      },
      "arm7|arm6|FOLDER", "robot");
}

CLI::Option* add_robot_option(CLI::App& app, std::string& robot, const std::string& what) {
  return app.add_option("--robot", robot, what + ": a shipped arm (arm7 | arm6) or a robot folder holding robot.toml")
      ->check(robot_argument());
}

}  // namespace tether

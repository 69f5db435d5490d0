#pragma once
// What the stack needs to know about a robot beyond its URDF and MJCF: the robot TOML
// (sim/models/<robot>/<robot>.toml for the shipped arms, <folder>/robot.toml for yours;
// docs/guides/robots.md says how to write one or have `tether-robot import` write it), and how
// a `--robot` argument names one.
#include <CLI/CLI.hpp>
#include <string>
#include <vector>

namespace tether {

struct RobotDescription {
  std::string name, urdf, mjcf, base_link, tip_link, gripper_joint, gripper_actuator;
  double gripper_travel_m = 0.04;
  std::vector<double> home;
  // The pick/place scene (table, cube, goal zone, front camera) that includes the MJCF, and the
  // planner's scene (the same with a pillar; "" when the robot has none). Paths made absolute.
  std::string scene, planner_scene;
  // The finger geoms (MJCF names) whose contact with the cube counts as a grasp.
  std::vector<std::string> finger_geoms = {"finger_left_geom", "finger_right_geom"};
  static RobotDescription load(const std::string& toml_path);  // paths made absolute
};

// What `--robot` (or a config's robot key) names: a shipped arm by name ("arm7", "arm6": the TOML
// is sim/models/<name>/<name>.toml in the data folder) or a robot folder (a path that holds
// robot.toml). Nothing else in the stack decides where a robot's files are.
struct RobotFiles {
  std::string name;           // robot.name in the TOML
  std::string config;         // the robot TOML (absolute)
  std::string scene;          // its pick/place scene
  std::string planner_scene;  // its planner scene, "" when it has none
};
// Throws std::runtime_error with a one-line reason (an unknown name, a folder without robot.toml,
// a TOML that does not load or names no scene).
RobotFiles robot_files(const std::string& robot);
// Where a stage's config names no robot TOML or no scene: the TOML from `robot` (robot_files), the
// scene from the TOML. Throws when neither the config nor the TOML names a scene.
void fill_robot_files(std::string& robot_config, std::string& scene, const std::string& robot);
// A config file's robot key: a shipped name, or a robot folder relative to the file's folder (made
// absolute). Refused with the file, the key and the reason when it names neither.
std::string get_robot(class Config& cfg, const std::string& key, const std::string& default_value);
// The arms the data folder ships (sim/models/<name>/<name>.toml), for help texts.
std::vector<std::string> shipped_robots();
// A CLI11 check for --robot: a shipped name or a robot folder, and the reason when it is neither.
CLI::Validator robot_argument();
// "--robot" with robot_argument() as its check and the shipped names in its help.
CLI::Option* add_robot_option(CLI::App& app, std::string& robot, const std::string& what = "the robot");

}  // namespace tether

#pragma once
// URDF -> a robot folder the whole stack can run: the MJCF (body tree, joints with their limits,
// collision geometry, inertials, position actuators, the TCP site, a wrist camera, the gripper's
// mimic coupling), the pick/place scenes around it (the shipped table, cube, goal zone and front
// camera, with a `home` keyframe) and robot.toml. Written from urdfdom's model, not MuJoCo's own
// URDF compiler: that one fuses fixed links (the TCP frame would vanish) and adds no actuators.
#include <string>
#include <vector>

namespace tether {

struct UrdfImportOptions {
  std::string name;  // the robot's name ("" = the URDF's)
  std::string base_link = "base_link";
  std::string tip_link = "tcp";  // a URDF link; its MJCF site of the same name is the TCP
  std::string gripper_joint;     // "" = the one prismatic joint off the chain that mimics nothing
  std::vector<double> home;      // [rad] empty = solved by IK for the task's home TCP
  double kp = 1500;              // [N m/rad] arm position actuators (the shipped arms' gain)
  double damping = 40;           // [N m s/rad] joint damping (the shipped arms')
  double armature = 0.1;         // [kg m^2] joint armature (the shipped arms')
  double gripper_kp = 400;       // [N/m] the gripper's position actuator
  bool wrist_camera = true;      // a "wrist" camera on the TCP frame, looking along its +z
};

// What import wrote and decided, for its report.
struct UrdfImportResult {
  std::string folder, name, robot_toml, mjcf, scene, planner_scene;
  std::vector<std::string> arm_joints;    // base -> tip, each with a position actuator
  std::string gripper_joint;              // "" when the robot has none
  double gripper_travel = 0;              // [m] the gripper joint's upper limit
  std::vector<std::string> finger_geoms;  // the gripper's moving geoms (grasp contacts)
  std::vector<double> home;
  std::string home_source;         // "given" or "IK to the task's home TCP"
  std::vector<std::string> notes;  // passive joints, links dropped above the base
};

// Writes <folder>/{<name>.urdf (a copy), <name>.xml, scene.xml, scene_pillar.xml, robot.toml}.
// Throws std::runtime_error with a one-line reason: a URDF that does not parse, no chain from
// base to tip, a mesh or a floating joint (refused: see tools/robot/README.md), no gripper, a home
// the IK cannot reach collision-free.
UrdfImportResult import_urdf(const std::string& urdf_path, const std::string& folder, const UrdfImportOptions& options);

// The MJCF text alone (import_urdf writes it; fills what it decided into result).
std::string mjcf_from_urdf(const std::string& urdf_xml, const UrdfImportOptions& options, UrdfImportResult* result);

}  // namespace tether

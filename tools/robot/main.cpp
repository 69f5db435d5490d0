// tether-robot: bring your own arm. `import` turns a URDF into a robot folder (MJCF with actuators,
// TCP site, wrist camera, the pick/place scenes with a home keyframe, robot.toml) and checks it;
// `check` says, check by check, whether a robot folder (or a shipped arm) is one the stack can run.
#include <fstream>
#include <iostream>

#include "common/cli.hpp"
#include "tools/robot/robot_check.hpp"
#include "tools/robot/urdf_import.hpp"

namespace {

int print_report(const tether::RobotCheckReport& report, const std::string& json_path) {
  std::cout << "tether-robot check " << report.robot << " (" << report.config << ")\n";
  for (const auto& c : report.checks) std::cout << (c.pass ? "  PASS " : "  FAIL ") << c.name << ": " << c.detail << "\n";
  std::cout << (report.pass() ? "PASS" : "FAIL") << ": " << report.robot << "\n";
  if (!json_path.empty()) {
    std::ofstream out(json_path);
    out << report.to_json().dump(2) << "\n";
    if (!out) throw std::runtime_error(json_path + ": cannot write");
  }
  return report.pass() ? 0 : 1;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app("Bring your own robot: import a URDF into a robot folder, check a robot folder.", "tether-robot");
  app.require_subcommand(1);
  tether::CommonFlags flags;
  tether::add_common_flags(app, flags, false);

  std::string urdf, out, json;
  tether::UrdfImportOptions io;
  bool no_check = false;
  CLI::App* imp = app.add_subcommand("import", "URDF -> robot folder (MJCF, scenes, robot.toml), then check it");
  imp->add_option("urdf", urdf, "the robot's URDF (primitive <collision> geometry, joint limits)")
      ->required()
      ->check(CLI::ExistingFile);
  imp->add_option("--out", out, "the robot folder to write (created)")->required();
  imp->add_option("--name", io.name, "robot name (default: the URDF's)");
  imp->add_option("--base", io.base_link, "base link (welded to the world at the origin)")->capture_default_str();
  imp->add_option("--tip", io.tip_link, "TCP link (becomes the MJCF site the stack tracks)")->capture_default_str();
  imp->add_option("--gripper-joint", io.gripper_joint,
                  "the gripper's prismatic joint (default: the one off the chain that mimics nothing)");
  imp->add_option("--home", io.home, "home posture [rad], one value per arm joint (default: IK to the task's home TCP)")
      ->delimiter(',');
  imp->add_option("--kp", io.kp, "[N m/rad] arm position-actuator gain")->capture_default_str();
  imp->add_option("--damping", io.damping, "[N m s/rad] joint damping")->capture_default_str();
  imp->add_option("--armature", io.armature, "[kg m^2] joint armature")->capture_default_str();
  imp->add_option("--gripper-kp", io.gripper_kp, "[N/m] gripper position-actuator gain")->capture_default_str();
  imp->add_flag(
      "--no-wrist-camera", [&](int64_t) { io.wrist_camera = false; }, "no wrist camera on the TCP");
  imp->add_flag("--no-check", no_check, "write the folder only");
  imp->add_option("--json", json, "write the check report as JSON");

  std::string robot;
  tether::RobotCheckOptions co;
  CLI::App* chk = app.add_subcommand("check", "check a robot folder or a shipped arm; exit 1 when a check fails");
  chk->add_option("robot", robot, "a robot folder (holding robot.toml) or a shipped arm (arm7 | arm6)")->required();
  chk->add_option("--json", json, "write the report as JSON");
  chk->add_option("--fk-samples", co.fk_samples, "random configurations for KDL vs MuJoCo")
      ->capture_default_str()
      ->check(CLI::Range(1, 1000000));
  chk->add_option("--seed", co.seed, "seed of the random configurations")->capture_default_str();

  return tether::run_main(app, argc, argv, [&] {
    if (*imp) {
      const tether::UrdfImportResult r = tether::import_urdf(urdf, out, io);
      std::cout << "tether-robot import: " << r.name << " -> " << r.folder << "\n"
                << "  arm joints: " << r.arm_joints.size() << " (each with a position actuator)\n"
                << "  gripper: " << r.gripper_joint << " (fingers: " << r.finger_geoms.size() << " geoms)\n"
                << "  home: " << r.home_source << "\n"
                << "  wrote " << r.mjcf << ", " << r.scene << ", " << r.planner_scene << ", " << r.robot_toml << "\n";
      for (const auto& n : r.notes) std::cout << "  note: " << n << "\n";
      if (no_check) return 0;
      return print_report(tether::check_robot(r.folder, co), json);
    }
    return print_report(tether::check_robot(robot, co), json);
  });
}

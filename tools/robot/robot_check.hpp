#pragma once
// `tether-robot check`: everything the stack assumes about a robot folder, checked before anything
// moves, each with a one-line reason: the files load; a KDL chain base -> tip; limits present and
// ordered, and MuJoCo's equal to the URDF's; collision geometry on every moving link; KDL's forward
// kinematics equal to MuJoCo's TCP site; the allowed-collision matrix; a home that is the task's
// home TCP and collision-free; the task region reachable away from singularities.
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

namespace tether {

struct RobotCheck {
  std::string name;  // "chain", "limits", "collision_geometry", "fk", ...
  bool pass = false;
  std::string detail;  // what was measured, or what is wrong
};

struct RobotCheckOptions {
  int fk_samples = 500;            // random configurations for KDL vs MuJoCo
  double fk_tolerance_m = 1e-6;    // [m] and [rad]
  double home_tolerance_m = 1e-3;  // [m] home TCP from the task's home (and 1e-2 rad)
  double reach_grid_m = 0.04;      // [m] spacing of the reachability grid over the cube region
  uint64_t seed = 1;
};

struct RobotCheckReport {
  std::string robot, folder, config;
  std::vector<RobotCheck> checks;
  bool pass() const;
  nlohmann::json to_json() const;
};

// Runs every check that its predecessors allow (no FK check without a chain); never throws for
// what is wrong with the robot: that is a failed check.
RobotCheckReport check_robot(const std::string& robot, const RobotCheckOptions& options = {});

}  // namespace tether

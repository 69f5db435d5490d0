#pragma once
// The pick/place task's home TCP in the robot base frame: (0.45, 0, 0.25), pointing straight down.
// The scripted operators, the calibration rehearsal and the device frames all start from it, so a
// robot's home posture must put its TCP there (the shipped arms' homes do; `tether-robot import`
// solves one by IK; `tether-robot check` measures how far a home is from it).
#include <Eigen/Geometry>
#include <string>

namespace tether {

inline Eigen::Isometry3d task_home_tcp() {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.translation() = Eigen::Vector3d(0.45, 0.0, 0.25);
  T.linear() = Eigen::AngleAxisd(M_PI, Eigen::Vector3d::UnitY()).toRotationMatrix();  // z down, x back
  return T;
}

inline std::string describe_task_home() {
  return "(0.45, 0, 0.25) m pointing down";
}

}  // namespace tether

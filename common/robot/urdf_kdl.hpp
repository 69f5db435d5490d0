#pragma once
// urdfdom -> KDL conversions shared by the arm model (common/robot/robot_model) and the hand model
// (common/hand/hand_model). kdl_parser does this in ROS; in Debian it depends on ROS, so Tether
// converts itself, the way kdl_parser does.
#include <Eigen/Geometry>
#include <kdl/frames.hpp>
#include <kdl/joint.hpp>
#include <stdexcept>
#include <string>
#include <urdf_model/joint.h>
#include <urdf_model/pose.h>

namespace tether {

inline KDL::Frame to_kdl(const urdf::Pose& p) {
  return KDL::Frame(KDL::Rotation::Quaternion(p.rotation.x, p.rotation.y, p.rotation.z, p.rotation.w),
                    KDL::Vector(p.position.x, p.position.y, p.position.z));
}

inline Eigen::Isometry3d to_eigen(const urdf::Pose& p) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = Eigen::Quaterniond(p.rotation.w, p.rotation.x, p.rotation.y, p.rotation.z).toRotationMatrix();
  T.translation() = Eigen::Vector3d(p.position.x, p.position.y, p.position.z);
  return T;
}

// The KDL joint for a URDF joint: axis expressed in the parent frame after the joint origin,
// as kdl_parser does (kdl_parser itself depends on ROS in Debian).
inline KDL::Joint to_kdl_joint(const urdf::Joint& j, const std::string& source) {
  const KDL::Frame origin = to_kdl(j.parent_to_joint_origin_transform);
  const KDL::Vector axis(j.axis.x, j.axis.y, j.axis.z);
  switch (j.type) {
    case urdf::Joint::FIXED:
      return KDL::Joint(j.name, KDL::Joint::Fixed);
    case urdf::Joint::REVOLUTE:
    case urdf::Joint::CONTINUOUS:
      return KDL::Joint(j.name, origin.p, origin.M * axis, KDL::Joint::RotAxis);
    case urdf::Joint::PRISMATIC:
      return KDL::Joint(j.name, origin.p, origin.M * axis, KDL::Joint::TransAxis);
    default:
      throw std::runtime_error(source + ": joint '" + j.name + "' has a type Tether does not support");
  }
}

}  // namespace tether

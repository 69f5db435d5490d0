#include "sim/operator/device_conventions.hpp"

#include <algorithm>
#include <stdexcept>

#include "common/frames.hpp"

namespace tether {

pose_t apply_device_convention(const std::string& c, const Eigen::Isometry3d& T) {
  if (std::find(kDeviceConventions.begin(), kDeviceConventions.end(), c) == kDeviceConventions.end())
    throw std::invalid_argument("unknown device convention '" + c + "'");
  Eigen::Vector3d p = T.translation();
  Eigen::Matrix3d R = T.linear();
  if (c == "swapped_axes") {
    Eigen::Matrix3d S;
    S << 0, 1, 0, 1, 0, 0, 0, 0, 1;
    p = S * p;
    R = S * R * S;
  } else if (c == "sign_flip") {
    p.x() = -p.x();
  } else if (c == "left_handed") {
    const Eigen::Matrix3d M = Eigen::Vector3d(1, -1, 1).asDiagonal();
    p = M * p;
    R = M * R * M;
  } else if (c == "degrees_as_radians") {
    const Eigen::AngleAxisd aa(R);
    R = Eigen::AngleAxisd(aa.angle() * 180.0 / M_PI, aa.axis()).toRotationMatrix();
  } else if (c == "centimetres_as_metres") {
    p *= 100.0;
  } else if (c == "tool_offset") {
    p += R * kToolOffsetMistake_m;
  }
  Eigen::Isometry3d out = Eigen::Isometry3d::Identity();
  out.linear() = R;
  out.translation() = p;
  pose_t pose = to_pose(out);
  if (c == "xyzw_as_wxyz") {
    std::rotate(pose.orientation, pose.orientation + 1, pose.orientation + 4);  // w x y z -> x y z w
  }
  return pose;
}

}  // namespace tether

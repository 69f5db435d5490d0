#include "common/frames.hpp"

#include <cmath>
#include <cstdio>

namespace tether {

Check check_finite(const double* v, int n, const char* what) {
  for (int i = 0; i < n; ++i)
    if (!std::isfinite(v[i])) return Reason{"non_finite", std::string(what) + "[" + std::to_string(i) + "] is not finite"};
  return std::nullopt;
}

Check check_position(const double p[3], const char* what, double max_abs_m) {
  if (auto r = check_finite(p, 3, what)) return r;
  for (int i = 0; i < 3; ++i)
    if (std::abs(p[i]) > max_abs_m) {
      char buf[160];
      std::snprintf(buf, sizeof buf, "%s[%d] = %.6g m is beyond %.6g m", what, i, p[i], max_abs_m);
      return Reason{"out_of_range", buf};
    }
  return std::nullopt;
}

Check check_quaternion_wxyz(const double q[4], const char* what, double tolerance) {
  if (auto r = check_finite(q, 4, what)) return r;
  const double norm = std::sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]);
  if (std::abs(norm - 1.0) > tolerance) {
    char buf[160];
    std::snprintf(buf, sizeof buf, "%s quaternion norm %.6g is not 1 (tolerance %.1e)", what, norm, tolerance);
    return Reason{"non_unit_quaternion", buf};
  }
  return std::nullopt;
}

Check check_pose(const pose_t& pose, const char* what) {
  const std::string w(what);
  if (auto r = check_position(pose.position, (w + ".position").c_str())) return r;
  return check_quaternion_wxyz(pose.orientation, (w + ".orientation").c_str());
}

Eigen::Quaterniond quaternion_from_wxyz(const double q[4]) {
  return Eigen::Quaterniond(q[0], q[1], q[2], q[3]).normalized();
}

void quaternion_to_wxyz(const Eigen::Quaterniond& q, double out[4]) {
  out[0] = q.w();
  out[1] = q.x();
  out[2] = q.y();
  out[3] = q.z();
}

Eigen::Isometry3d to_isometry(const pose_t& pose) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = quaternion_from_wxyz(pose.orientation).toRotationMatrix();
  T.translation() = Eigen::Vector3d(pose.position[0], pose.position[1], pose.position[2]);
  return T;
}

pose_t to_pose(const Eigen::Isometry3d& T) {
  pose_t p{};
  for (int i = 0; i < 3; ++i) p.position[i] = T.translation()[i];
  quaternion_to_wxyz(Eigen::Quaterniond(T.rotation()), p.orientation);
  return p;
}

pose_t identity_pose() {
  pose_t p{};
  p.orientation[0] = 1.0;
  return p;
}

Eigen::Isometry3d device_pose_as_read(const pose_t& pose, bool xyzw, bool left_handed) {
  const double* o = pose.orientation;
  const double wxyz[4] = {xyzw ? o[3] : o[0], xyzw ? o[0] : o[1], xyzw ? o[1] : o[2], xyzw ? o[2] : o[3]};
  Eigen::Vector3d p(pose.position[0], pose.position[1], pose.position[2]);
  Eigen::Quaterniond q = quaternion_from_wxyz(wxyz);
  if (left_handed) {
    p.y() = -p.y();
    q = Eigen::Quaterniond(q.w(), -q.x(), q.y(), -q.z());
  }
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = q.toRotationMatrix();
  T.translation() = p;
  return T;
}

double translation_distance_m(const Eigen::Isometry3d& a, const Eigen::Isometry3d& b) {
  return (a.translation() - b.translation()).norm();
}

double rotation_distance_rad(const Eigen::Quaterniond& a, const Eigen::Quaterniond& b) {
  return a.normalized().angularDistance(b.normalized());
}

}  // namespace tether

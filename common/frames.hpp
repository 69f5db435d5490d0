#pragma once
// Pose and quaternion helpers (Eigen) with validation that returns a reason, not a bool.
// Convention everywhere in Tether: quaternions are (w, x, y, z) and unit length.
#include <Eigen/Geometry>
#include <optional>
#include <string>

#include <tether/pose_t.hpp>

namespace tether {

// Why a value was rejected: a stable short code (used as a counter name) and one line of text.
struct Reason {
  std::string code;
  std::string text;
};
using Check = std::optional<Reason>;  // nullopt = valid

inline constexpr double kUnitQuaternionTolerance = 1e-3;  // | |q| - 1 | allowed on receipt
inline constexpr double kMaxAbsPosition_m = 100.0;        // anything farther is a unit/frame bug

Check check_finite(const double* v, int n, const char* what);
Check check_position(const double p[3], const char* what = "position", double max_abs_m = kMaxAbsPosition_m);
Check check_quaternion_wxyz(const double q[4], const char* what = "orientation", double tolerance = kUnitQuaternionTolerance);
Check check_pose(const pose_t& pose, const char* what = "pose");

// Conversions. to_isometry normalizes the quaternion: validate first.
Eigen::Quaterniond quaternion_from_wxyz(const double q[4]);
void quaternion_to_wxyz(const Eigen::Quaterniond& q, double out[4]);
Eigen::Isometry3d to_isometry(const pose_t& pose);
pose_t to_pose(const Eigen::Isometry3d& T);
pose_t identity_pose();

// A device pose as a consumer reads it: pose.orientation in the given order ("wxyz" or "xyzw"),
// and a left-handed device frame mirrored in its y axis (M R M, M = diag(1, -1, 1)). The mapper
// and tether-calibrate both read samples through this, so a calibration is fitted to exactly
// what the mapper will see.
Eigen::Isometry3d device_pose_as_read(const pose_t& pose, bool xyzw, bool left_handed);

// Distances between poses: translation [m] and rotation angle [rad] in [0, pi].
double translation_distance_m(const Eigen::Isometry3d& a, const Eigen::Isometry3d& b);
double rotation_distance_rad(const Eigen::Quaterniond& a, const Eigen::Quaterniond& b);

}  // namespace tether

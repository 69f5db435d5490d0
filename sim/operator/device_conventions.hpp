#pragma once
// The classic device-convention mistakes, as a device driver would commit them: applied to a
// correct device-frame pose, each gives what a wrong driver (or a wrong reading of it) puts on
// TETHER_DEVICE. Synthetic devices for the calibration tests and for rehearsal drills
// (device_sim.rehearsal.convention). A real driver never calls this.
#include <Eigen/Geometry>
#include <string>
#include <vector>

#include <tether/pose_t.hpp>

namespace tether {

// correct              the pose as it is
// swapped_axes         x and y exchanged, positions and orientations alike (a permuted frame)
// sign_flip            position x negated; orientation untouched (a driver sign bug)
// left_handed          a mirrored frame: y negated in positions, orientations mirrored (M R M)
// degrees_as_radians   orientation angles in degrees, stored as if radians (rotation vector x 57.3)
// xyzw_as_wxyz         the quaternion written x, y, z, w where the reader expects w, x, y, z
// centimetres_as_metres positions in centimetres, read as metres (x 100)
// tool_offset          the reported point is 8 cm ahead of and 3 cm below the grip (device body frame)
inline const std::vector<std::string> kDeviceConventions = {
    "correct",      "swapped_axes",          "sign_flip",  "left_handed", "degrees_as_radians",
    "xyzw_as_wxyz", "centimetres_as_metres", "tool_offset"};
inline const Eigen::Vector3d kToolOffsetMistake_m{0.08, 0.0, -0.03};

// Throws std::invalid_argument for an unknown convention name.
pose_t apply_device_convention(const std::string& convention, const Eigen::Isometry3d& device_pose);

}  // namespace tether

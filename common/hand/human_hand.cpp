#include "common/hand/human_hand.hpp"

#include <algorithm>
#include <cmath>

namespace tether {
namespace {

// A medium adult right hand [m] (palm frame). The middle knuckle is on z and the index and
// little knuckles differ only in y and z, so these keypoints' own palm frame is this frame.
const std::array<Eigen::Vector3d, kHumanFingers> kBase = {Eigen::Vector3d(0.008, 0.020, 0.028),  // thumb CMC
                                                          Eigen::Vector3d(0.0, 0.022, 0.086),    // index MCP
                                                          Eigen::Vector3d(0.0, 0.0, 0.089),      // middle MCP
                                                          Eigen::Vector3d(0.0, -0.016, 0.085),   // ring MCP
                                                          Eigen::Vector3d(0.0, -0.032, 0.077)};  // little MCP
const std::array<std::array<double, 3>, kHumanFingers> kLengths = {{{0.044, 0.031, 0.026},  // thumb metacarpal, proximal, distal
                                                                    {0.041, 0.024, 0.021},  // index proximal, middle, distal
                                                                    {0.045, 0.028, 0.023},
                                                                    {0.042, 0.027, 0.022},
                                                                    {0.033, 0.019, 0.019}}};
// [finger][joint] ranges, rad. Thumb: rot cmc mcp ip; fingers: abd mcp pip dip. MCP flexion stays
// under 90 deg so that abduction and flexion read back unambiguously.
const double kLower[kHumanFingers][4] = {
    {-0.2, -0.5, -0.3, -0.3}, {-0.4, -0.5, 0, -0.1}, {-0.4, -0.5, 0, -0.1}, {-0.4, -0.5, 0, -0.1}, {-0.5, -0.5, 0, -0.1}};
const double kUpper[kHumanFingers][4] = {
    {1.6, 1.1, 1.0, 1.4}, {0.4, 1.55, 1.9, 1.4}, {0.4, 1.55, 1.9, 1.4}, {0.4, 1.55, 1.9, 1.4}, {0.5, 1.55, 1.9, 1.4}};

Eigen::Matrix3d rot(const Eigen::Vector3d& axis, double a) {
  return Eigen::AngleAxisd(a, axis).toRotationMatrix();
}

// Frame of the first segment (its z along the segment) at the base.
Eigen::Matrix3d base_rotation(int finger, double j0, double j1) {
  if (finger == 0)
    return rot(-Eigen::Vector3d::UnitZ(), j0) * rot(Eigen::Vector3d::UnitX(), -HumanHand::kThumbTiltRad) *
           rot(Eigen::Vector3d::UnitY(), j1);
  return rot(-Eigen::Vector3d::UnitX(), j0) * rot(Eigen::Vector3d::UnitY(), j1);
}

double signed_angle(const Eigen::Vector3d& a, const Eigen::Vector3d& b, const Eigen::Vector3d& axis) {
  return std::atan2(a.cross(b).dot(axis), a.dot(b));
}

}  // namespace

HumanHand::HumanHand(HumanHandSize size) : size_(std::move(size)) {
  for (int f = 0; f < kHumanFingers; ++f) {
    base_[f] = kBase[f] * size_.palm_scale;
    for (int s = 0; s < 3; ++s) lengths_[f][s] = kLengths[f][s] * size_.finger_scale;
  }
}

double HumanHand::lower(int finger, int joint) {
  return kLower[finger][joint];
}
double HumanHand::upper(int finger, int joint) {
  return kUpper[finger][joint];
}
double HumanHand::palm_length_m() const {
  return base_[2].norm();
}

HandKeypoints HumanHand::keypoints(const HumanHandAngles& a) const {
  HandKeypoints kp;
  kp[hand_keypoint::kWrist] = Eigen::Vector3d::Zero();
  for (int f = 0; f < kHumanFingers; ++f) {
    const auto& q = a.finger[f];
    Eigen::Matrix3d R = base_rotation(f, q[0], q[1]);
    Eigen::Vector3d p = base_[f];
    const int b = hand_keypoint::base(f);
    kp[b] = p;
    for (int s = 0; s < 3; ++s) {
      p += R.col(2) * lengths_[f][s];
      kp[b + 1 + s] = p;
      if (s < 2) R = R * rot(Eigen::Vector3d::UnitY(), q[2 + s]);
    }
  }
  return kp;
}

std::optional<Eigen::Isometry3d> palm_frame_from_keypoints(const HandKeypoints& kp, bool left_hand) {
  using namespace hand_keypoint;
  const Eigen::Vector3d z_raw = kp[kMiddleMcp] - kp[kWrist];
  const Eigen::Vector3d across = kp[kIndexMcp] - kp[kLittleMcp];
  if (z_raw.norm() < 1e-4 || across.norm() < 1e-4) return std::nullopt;
  const Eigen::Vector3d z = z_raw.normalized();
  Eigen::Vector3d y = across - across.dot(z) * z;
  if (y.norm() < 0.2 * across.norm()) return std::nullopt;  // knuckles in line with the wrist
  y.normalize();
  if (left_hand) y = -y;
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear().col(0) = y.cross(z);
  T.linear().col(1) = y;
  T.linear().col(2) = z;
  T.translation() = kp[kWrist];
  return T;
}

HandKeypoints keypoints_in_palm_frame(const HandKeypoints& kp, const Eigen::Isometry3d& palm, bool left_hand) {
  HandKeypoints out;
  const Eigen::Isometry3d inv = palm.inverse();
  for (int i = 0; i < hand_keypoint::kCount; ++i) {
    out[i] = inv * kp[i];
    // A left hand's palm frame is left-handed after the mirror; flipping y makes it a right hand.
    if (left_hand) out[i].y() = -out[i].y();
  }
  return out;
}

HumanHandAngles estimate_hand_angles(const HandKeypoints& kp) {
  HumanHandAngles out;
  for (int f = 0; f < kHumanFingers; ++f) {
    const int b = hand_keypoint::base(f);
    const Eigen::Vector3d v1 = (kp[b + 1] - kp[b]).normalized();
    const Eigen::Vector3d v2 = (kp[b + 2] - kp[b + 1]).normalized();
    const Eigen::Vector3d v3 = (kp[b + 3] - kp[b + 2]).normalized();
    auto& q = out.finger[f];
    Eigen::Vector3d y_local = Eigen::Vector3d::UnitY();
    if (f > 0) {
      // v1 = Rx(-abd) Ry(mcp) z = (sin mcp, cos mcp sin abd, cos mcp cos abd)
      q[0] = std::atan2(v1.y(), v1.z());
      q[1] = std::atan2(v1.x(), std::hypot(v1.y(), v1.z()));
      y_local = base_rotation(f, q[0], q[1]).col(1);
    } else {
      // v1 = Rz(-rot) (sin cmc, cos cmc sin t, cos cmc cos t): cmc from z, rot from the xy angle.
      const double t = HumanHand::kThumbTiltRad;
      const double c_abs = std::acos(std::clamp(v1.z() / std::cos(t), -1.0, 1.0));
      double best = 1e9;
      for (double c : {c_abs, -c_abs}) {
        const double r = std::atan2(std::cos(c) * std::sin(t), std::sin(c)) - std::atan2(v1.y(), v1.x());
        const double r_wrapped = std::remainder(r, 2 * M_PI);
        const Eigen::Vector3d y = base_rotation(0, r_wrapped, c).col(1);
        const double off_plane = std::abs(v2.dot(y)) + 1e-3 * std::abs(r_wrapped - 0.7);  // tie: the mid-range one
        if (off_plane < best) {
          best = off_plane;
          q[0] = r_wrapped;
          q[1] = c;
          y_local = y;
        }
      }
    }
    q[2] = signed_angle(v1, v2, y_local);
    q[3] = signed_angle(v2, v3, y_local);
  }
  return out;
}

}  // namespace tether

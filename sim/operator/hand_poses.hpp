#pragma once
// Synthetic human hand motion for tests, benches and demos, from the human hand model
// (common/hand/human_hand): a static pose suite (open, fist, pinch, tripod, point, lateral), smooth
// minimum-jerk transitions through it, and the tracker's imperfections (keypoint noise,
// occluded fingers, a lost hand). The pinch poses are solved per hand size: the thumb's four
// angles are found (NLopt BOBYQA) that put its tip on the pinching fingertips, so a small and
// a large hand both really pinch.
#include <random>
#include <string>
#include <vector>

#include "common/hand/human_hand.hpp"

namespace tether {

struct HandPose {
  std::string name;
  HumanHandAngles angles;
  std::vector<int> pinch_fingers;  // the fingers the thumb pinches (1 index, 2 middle), empty: none
};

// The six poses for one hand (its size changes the solved thumbs).
std::vector<HandPose> hand_pose_suite(const HumanHand& hand);
const HandPose& find_pose(const std::vector<HandPose>& suite, const std::string& name);

// Minimum-jerk interpolation between two poses' angles, s in [0, 1].
HumanHandAngles blend_angles(const HumanHandAngles& a, const HumanHandAngles& b, double s);

// A timed script through the suite: hold each pose hold_s, then move to the next over move_s.
struct HandMotion {
  std::vector<std::string> sequence = {"open", "fist", "open", "pinch", "open", "tripod", "point", "lateral", "open"};
  double move_s = 0.8;
  double hold_s = 0.4;
  double duration_s() const { return (hold_s + move_s) * (sequence.size() - 1) + hold_s; }
  // The angles at time t (clamped to the script).
  HumanHandAngles at(const std::vector<HandPose>& suite, double t_s) const;
  // The pose held at t, or "" while moving.
  std::string pose_at(double t_s) const;
};

// What an optical tracker reports for a hand at a pose: keypoints in the device frame
// (device_from_palm * palm-frame keypoints) with Gaussian noise, and per-point confidence.
struct TrackedHand {
  HandKeypoints keypoints;
  std::array<float, hand_keypoint::kCount> confidence{};
};
struct HandTrackerModel {
  double noise_m = 0.0;              // [m] per-coordinate keypoint noise (1 sigma)
  float visible_confidence = 0.95f;  // reported for a seen point
  float occluded_confidence = 0.1f;  // reported for an occluded point (its position drifts)
};
TrackedHand track_hand(const HumanHand& hand, const HumanHandAngles& a, const Eigen::Isometry3d& device_from_palm,
                       const HandTrackerModel& model, unsigned occluded_fingers_mask, std::mt19937_64& rng);

}  // namespace tether

#pragma once
// The task features a robot hand is asked to match, from a tracked human hand, and how far a
// robot configuration is from them. Both retargeters (the optimizer and the joint copy) are
// measured with these same functions, in the robot's palm frame:
//   tip_<finger>    [m] fingertip position error, against the human tip scaled by the palm ratio
//   pinch_<finger>  [m] |robot thumb-to-finger distance - scaled human distance|
//   aperture        [m] |robot mean fingertip distance from the palm centre - scaled human|
// The palm's own orientation is the arm's job (the device pose): the hand has no wrist joint.
#include <Eigen/Core>
#include <array>
#include <string>
#include <vector>

#include "common/hand/hand_model.hpp"
#include "common/hand/human_hand.hpp"

namespace tether {

// A tracked hand in its palm frame.
struct HumanHandObservation {
  bool palm_visible = false;  // the wrist and the index/middle/little knuckles seen
  Eigen::Isometry3d device_from_palm = Eigen::Isometry3d::Identity();
  HandKeypoints palm_keypoints{};                    // [m] palm frame (a left hand mirrored)
  std::array<bool, kHumanFingers> finger_visible{};  // every point of the finger seen
};
// Points under confidence_floor are occluded; a finger with any occluded point is not visible.
HumanHandObservation observe_hand(const HandKeypoints& device_keypoints, const float* confidence, float confidence_floor,
                                  bool left_hand = false);

// The features the robot hand should show, in its palm frame.
struct HandTargets {
  double scale = 1;                   // robot palm length / human palm length
  std::vector<int> human_finger;      // per robot finger: the human finger driving it
  std::vector<Eigen::Vector3d> tips;  // per robot finger
  std::vector<double> pinch_m;        // per robot finger (0 for the thumb itself)
  double aperture_m = 0;
  std::vector<bool> visible;  // per robot finger
  int thumb = -1;             // robot finger index of the thumb
};
HandTargets hand_targets(const HandModel& hand, const HumanHandObservation& human);

// Where the palm centre is (aperture's reference): halfway from the wrist to the middle knuckle.
Eigen::Vector3d robot_palm_centre(const HandModel& hand);

struct HandErrors {
  std::vector<double> tip_m;    // per robot finger
  std::vector<double> pinch_m;  // per robot finger (thumb: 0)
  double aperture_m = 0;
  double min_self_distance_m = 0;  // signed, over every checked pair
  int self_collisions = 0;         // pairs in penetration
  int limit_violations = 0;        // joints outside their URDF range (mimics included)
};
HandErrors hand_errors(const HandModel& hand, const Eigen::VectorXd& joints, const HandTargets& targets);

// The published feature list: names in a fixed order and the matching values.
std::vector<std::string> feature_names(const HandModel& hand);
std::vector<double> feature_values(const HandModel& hand, const HandErrors& e);

}  // namespace tether

#include "services/retarget/hand_features.hpp"

#include <stdexcept>

namespace tether {

HumanHandObservation observe_hand(const HandKeypoints& device_keypoints, const float* confidence, float confidence_floor,
                                  bool left_hand) {
  using namespace hand_keypoint;
  HumanHandObservation o;
  auto seen = [&](int i) { return confidence[i] >= confidence_floor; };
  o.palm_visible = seen(kWrist) && seen(kIndexMcp) && seen(kMiddleMcp) && seen(kLittleMcp);
  for (int f = 0; f < kHumanFingers; ++f) {
    bool all = true;
    for (int k = 0; k < 4; ++k) all = all && seen(base(f) + k);
    o.finger_visible[f] = all;
  }
  if (!o.palm_visible) return o;
  const auto palm = palm_frame_from_keypoints(device_keypoints, left_hand);
  if (!palm) {
    o.palm_visible = false;
    return o;
  }
  o.device_from_palm = *palm;
  o.palm_keypoints = keypoints_in_palm_frame(device_keypoints, *palm, left_hand);
  return o;
}

Eigen::Vector3d robot_palm_centre(const HandModel& hand) {
  return 0.5 * hand.knuckle("middle");
}

HandTargets hand_targets(const HandModel& hand, const HumanHandObservation& human) {
  using namespace hand_keypoint;
  HandTargets t;
  const HandKeypoints& kp = human.palm_keypoints;
  const double human_palm = kp[kMiddleMcp].norm();
  t.scale = human_palm > 1e-3 ? hand.knuckle("middle").norm() / human_palm : 1.0;
  const size_t nf = hand.fingers().size();
  t.human_finger.resize(nf);
  t.tips.resize(nf);
  t.pinch_m.assign(nf, 0.0);
  t.visible.resize(nf);
  for (size_t f = 0; f < nf; ++f) {
    int h = -1;
    for (int i = 0; i < kHumanFingers; ++i)
      if (hand.fingers()[f].name == kHumanFingerNames[i]) h = i;
    if (h < 0) throw std::runtime_error(hand.name() + ": finger '" + hand.fingers()[f].name + "' is not a human finger name");
    if (h == 0) t.thumb = static_cast<int>(f);
    t.human_finger[f] = h;
    t.tips[f] = t.scale * kp[tip(h)];
    t.visible[f] = human.finger_visible[h];
  }
  if (t.thumb < 0) throw std::runtime_error(hand.name() + ": no thumb");
  for (size_t f = 0; f < nf; ++f)
    if (static_cast<int>(f) != t.thumb) t.pinch_m[f] = t.scale * (kp[tip(t.human_finger[f])] - kp[kThumbTip]).norm();
  const Eigen::Vector3d centre = 0.5 * kp[kMiddleMcp];
  double ap = 0;
  for (size_t f = 0; f < nf; ++f) ap += (kp[tip(t.human_finger[f])] - centre).norm();
  t.aperture_m = t.scale * ap / static_cast<double>(nf);
  return t;
}

HandErrors hand_errors(const HandModel& hand, const Eigen::VectorXd& joints, const HandTargets& t) {
  HandErrors e;
  // Kinematics of the independent joints: a coupled joint follows its leader, as on the robot.
  const auto k = hand.kinematics(hand.variables_from_joints(joints));
  const size_t nf = hand.fingers().size();
  e.tip_m.resize(nf);
  e.pinch_m.assign(nf, 0.0);
  const Eigen::Vector3d centre = robot_palm_centre(hand);
  double ap = 0;
  for (size_t f = 0; f < nf; ++f) {
    e.tip_m[f] = (k.tips[f] - t.tips[f]).norm();
    ap += (k.tips[f] - centre).norm();
    if (static_cast<int>(f) != t.thumb) e.pinch_m[f] = std::abs((k.tips[f] - k.tips[t.thumb]).norm() - t.pinch_m[f]);
  }
  e.aperture_m = std::abs(ap / static_cast<double>(nf) - t.aperture_m);
  e.min_self_distance_m = hand.min_self_distance(k);
  for (const auto& p : hand.self_pairs())
    if (hand.pair_distance(k, p, 0.0).distance_m < 0) ++e.self_collisions;
  for (int j = 0; j < hand.num_joints(); ++j) {
    const auto& l = hand.joint_limits()[j];
    if (joints[j] < l.lower - 1e-9 || joints[j] > l.upper + 1e-9) ++e.limit_violations;
  }
  return e;
}

std::vector<std::string> feature_names(const HandModel& hand) {
  std::vector<std::string> n;
  for (const auto& f : hand.fingers()) n.push_back("tip_" + f.name);
  for (const auto& f : hand.fingers())
    if (f.name != "thumb") n.push_back("pinch_" + f.name);
  n.push_back("aperture");
  return n;
}

std::vector<double> feature_values(const HandModel& hand, const HandErrors& e) {
  std::vector<double> v(e.tip_m.begin(), e.tip_m.end());
  for (size_t f = 0; f < hand.fingers().size(); ++f)
    if (hand.fingers()[f].name != "thumb") v.push_back(e.pinch_m[f]);
  v.push_back(e.aperture_m);
  return v;
}

}  // namespace tether

#pragma once
// The human hand as optical trackers report it: 21 keypoints in the common layout (MediaPipe
// Hands; the wrist, then four points per finger from thumb to little finger), a kinematic model
// that turns joint angles and a hand size into those keypoints (synthetic input, glove input),
// the palm frame a tracker's keypoints define, and joint angles estimated back from keypoints
// (what a naive joint-copy retargeter uses).
//
// Palm frame (the same convention as the robot hand's palm link): origin at the wrist, z toward
// the middle finger's knuckle, y toward the index knuckle (from the little finger's), x out of
// the palm: fingers flex toward +x. A left hand is mirrored (y flipped) so that it reads as a
// right hand in its palm frame.
#include <Eigen/Geometry>
#include <array>
#include <optional>
#include <string>

namespace tether {

namespace hand_keypoint {
inline constexpr int kCount = 21;
inline constexpr int kWrist = 0;
// Finger f (0 thumb .. 4 little) has keypoints base(f) .. base(f)+3: thumb CMC, MCP, IP, tip;
// the others MCP, PIP, DIP, tip.
constexpr int base(int finger) {
  return 1 + 4 * finger;
}
constexpr int tip(int finger) {
  return 4 + 4 * finger;
}
inline constexpr int kThumbTip = 4, kIndexMcp = 5, kIndexTip = 8, kMiddleMcp = 9, kMiddleTip = 12, kRingTip = 16, kLittleMcp = 17,
                     kLittleTip = 20;
}  // namespace hand_keypoint

inline constexpr int kHumanFingers = 5;
inline constexpr const char* kHumanFingerNames[kHumanFingers] = {"thumb", "index", "middle", "ring", "little"};
using HandKeypoints = std::array<Eigen::Vector3d, hand_keypoint::kCount>;

// Joint angles [rad]. Thumb: rot (opposition, about the palm's -z), cmc (flexion at the base),
// mcp, ip. Other fingers: abd (toward the thumb), mcp, pip, dip (flexion toward the palm).
struct HumanHandAngles {
  std::array<std::array<double, 4>, kHumanFingers> finger{};
};

struct HumanHandSize {
  std::string name = "medium";
  double palm_scale = 1.0;    // knuckle and thumb-base positions
  double finger_scale = 1.0;  // phalanx lengths
  static HumanHandSize small() { return {"small", 0.88, 0.86}; }
  static HumanHandSize medium() { return {"medium", 1.0, 1.0}; }
  static HumanHandSize large() { return {"large", 1.10, 1.14}; }
};

class HumanHand {
 public:
  explicit HumanHand(HumanHandSize size = HumanHandSize::medium());
  const HumanHandSize& size() const { return size_; }
  // Keypoints in the palm frame.
  HandKeypoints keypoints(const HumanHandAngles& a) const;
  // The ranges of a typical adult hand [rad] (the synthetic poses stay inside them).
  static double lower(int finger, int joint);
  static double upper(int finger, int joint);
  double palm_length_m() const;  // wrist to the middle knuckle
  // The thumb's rest direction leaves the palm plane this far toward +y (an anatomical prior the
  // joint-angle estimate needs; the same for every hand size).
  static constexpr double kThumbTiltRad = 0.6;

 private:
  HumanHandSize size_;
  std::array<Eigen::Vector3d, kHumanFingers> base_;             // CMC (thumb) or MCP, palm frame
  std::array<std::array<double, 3>, kHumanFingers> lengths_{};  // phalanges from the base
};

// The palm frame from keypoints (in whatever frame they come in): nullopt when the wrist and
// the index, middle and little knuckles do not span a frame (coincident or collinear).
std::optional<Eigen::Isometry3d> palm_frame_from_keypoints(const HandKeypoints& kp, bool left_hand = false);
// Keypoints re-expressed in their palm frame (left hands mirrored).
HandKeypoints keypoints_in_palm_frame(const HandKeypoints& kp, const Eigen::Isometry3d& palm, bool left_hand = false);
// Joint angles read back from palm-frame keypoints: segment directions, and for the thumb's base
// the two angles that point its metacarpal the way it points (of the two, the one whose flexion
// plane holds the next segment). Exact for keypoints from HumanHand.
HumanHandAngles estimate_hand_angles(const HandKeypoints& palm_frame_keypoints);

}  // namespace tether

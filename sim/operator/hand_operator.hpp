#pragma once
// A person wearing a tracked hand (device-sim's "hand" source): the human hand model moving
// through the pose-suite script (sim/operator/hand_poses), seen by an optical tracker (21
// keypoints with noise and per-point confidence) or worn as a data glove (raw sensor readings
// through the user's calibration file), with scripted tracker trouble: occluded fingers and a
// lost hand. Every frame gives the TETHER_DEVICE sample the watchdog and the arm use (wrist pose,
// whole-hand confidence = the mean point confidence, tracking LIMITED while a point is occluded,
// LOST while the hand is) and the TETHER_HAND sample with the detail.
//
// The person also works the authority: ACK while REVOKED (not while the hand is lost), the
// clutch held while authority is HOLD or better (so REVOKED -> HOLD -> ACTIVE).
#include <optional>
#include <random>
#include <string>
#include <vector>

#include "common/clock.hpp"
#include "common/config.hpp"
#include "common/hand/glove_calibration.hpp"
#include "sim/operator/hand_poses.hpp"
#include <tether/authority_t.hpp>
#include <tether/device_sample_t.hpp>
#include <tether/hand_sample_t.hpp>
#include <tether/operator_event_t.hpp>

namespace tether {

struct HandOperatorConfig {
  HumanHandSize size = HumanHandSize::medium();
  HandMotion motion;              // looped
  double noise_m = 0.001;         // [m] keypoint noise (1 sigma)
  std::string form = "optical";   // optical | glove
  std::string glove_calibration;  // the glove form's per-user file
  std::string device_id = "hand_right";
  // Tracker trouble, in seconds from the start (a window is off while its duration is 0).
  std::vector<int> occluded_fingers;  // human finger indices (1 index .. 4 little, 0 thumb)
  double occlude_start_s = 0, occlude_duration_s = 0;
  double lost_start_s = 0, lost_duration_s = 0;
  uint64_t seed = 1;
  // Where the hand is in the tracker's frame (the wrist, palm facing down).
  Eigen::Isometry3d device_from_palm = default_device_from_palm();
  static Eigen::Isometry3d default_device_from_palm();
  // [device_sim.hand] keys; relative paths are relative to base_dir.
  static HandOperatorConfig from(Config& cfg, const std::string& base_dir);
};

class HandOperator {
 public:
  HandOperator(HandOperatorConfig config, Micros start_us);
  void observe_authority(const authority_t& a, Micros now);
  // One frame at `now`: the device sample (seq/trace left to the caller) and the hand sample
  // (its seq and trace are set from the device sample by the caller).
  void sample(Micros now, device_sample_t& device, hand_sample_t& hand);
  std::vector<operator_event_t> take_events();
  // The angles the person's hand has at `now` (what a test compares the target against).
  HumanHandAngles angles_at(Micros now) const;
  bool occluded_at(Micros now) const;
  bool lost_at(Micros now) const;
  const HandOperatorConfig& config() const { return cfg_; }

 private:
  HandOperatorConfig cfg_;
  HumanHand human_;
  std::vector<HandPose> suite_;
  std::optional<GloveCalibration> glove_;
  Micros start_us_;
  std::mt19937_64 rng_;
  int8_t authority_ = authority_t::STATE_REVOKED;
  Micros last_ack_us_ = -1'000'000'000;
  int64_t event_seq_ = 0;
  std::vector<operator_event_t> events_;
};

}  // namespace tether

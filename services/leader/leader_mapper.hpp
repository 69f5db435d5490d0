#pragma once
// tether-leader's core: a mechanical leader arm of the follower's morphology -> a joint-space
// target. Each raw leader reading becomes a follower joint angle through the calibration file
// (q = sign * (raw - offset); GELLO-style offsets are multiples of pi/2). A start gate refuses
// to engage while any joint differs from the follower's by more than gate_rad (the operator must
// bring the leader into line first), then ramps in at ramp_rad_s per joint from the follower's
// posture to the leader's, then tracks. A leader reading that jumps (an encoder wrap after a
// power cycle: GELLO's known failure) or the clutch released sends it back to the gate. The
// servo applies its joint, velocity, acceleration and collision limits on top. Pure: time in.
#include <Eigen/Core>
#include <optional>
#include <string>
#include <vector>

#include <tether/all_types.hpp>

#include "common/clock.hpp"
#include "common/config.hpp"

namespace tether {

struct LeaderCalibration {
  std::string leader_id;  // the device_id it is for
  int64_t epoch = 1;
  std::vector<std::string> joint_names;  // follower joints, in the leader's reading order
  std::vector<double> offset_rad, sign;  // q = sign * (raw - offset)
  // [leader] id, epoch, and [[joint]] name, offset_rad, sign (+1 or -1). Throws ConfigError.
  static LeaderCalibration load(const std::string& path);
};

struct LeaderConfig {
  double gate_rad = 0.3;                 // [rad] refuse to engage while any joint differs more (GELLO: 0.8)
  double ramp_rad_s = 0.5;               // [rad/s] ramp-in speed per joint (GELLO: 0.05 rad per 10 ms step)
  double tracking_tolerance_rad = 0.01;  // [rad] the ramp is done within this of the leader
  double max_jump_rad = 0.25;            // [rad] a leader joint moving more than this in one sample: back to the gate
  static LeaderConfig from(Config& cfg);
};

class LeaderMapper {
 public:
  LeaderMapper(LeaderCalibration calibration, LeaderConfig config);
  void on_state(const follower_state_t& s);
  void on_authority(int8_t state, int64_t grant_epoch);
  // A target per leader sample; nullopt before a follower state, for other devices, or for a
  // sample with the wrong joint count (counted by the node).
  std::optional<joint_target_t> on_device(const device_sample_t& s, Micros now_us);
  int8_t gate() const { return gate_; }
  const std::string& last_refusal() const { return refusal_; }

 private:
  LeaderCalibration cal_;
  LeaderConfig cfg_;
  std::vector<int> follower_index_;  // per calibration joint: its index in the follower state
  Eigen::VectorXd q_follower_, q_cmd_, q_leader_prev_;
  bool have_state_ = false, have_prev_ = false;
  int8_t authority_ = authority_t::STATE_REVOKED;
  int64_t grant_epoch_ = -1, gate_epoch_ = -1;
  int8_t gate_ = joint_target_t::GATE_RELEASED;
  Micros last_us_ = -1;
  double gripper_ = 1.0;
  std::string refusal_;
};

}  // namespace tether

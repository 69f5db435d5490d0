#pragma once
// tether-policy's core: observations in, a TCP target out at the control rate, under the same
// authority and limits as a person. The policy is a leader like any device:
//   - every action also goes out as a device sample (device "policy", stamped with the
//     observation's time), so the watchdog judges the policy's freshness exactly as it judges a
//     controller's: a policy that stops, or acts on old observations, ages out and is revoked;
//   - it holds the "clutch" released until the authority is HOLD (which needs an operator ACK
//     after every revoke), then engages; targets carry clutch_engaged only while ACTIVE/DEGRADED;
//   - its targets go through the servo's joint, rate, singularity and collision limits.
// It refuses observations older than max_observation_age_s (no action: the watchdog sees
// silence), limits the target's speed, and clamps it into the workspace box.
// Pure: time passed in; the model is the only thing it calls.
#include <deque>
#include <optional>
#include <string>

#include <tether/all_types.hpp>

#include "common/counters.hpp"
#include "services/mapper/mapper.hpp"
#include "services/policy/policy_model.hpp"

namespace tether {

struct PolicyConfig {
  std::string device_id = "policy";
  double rate_hz = 20;                    // [Hz] control rate (the card's)
  double max_observation_age_s = 0.06;    // [s]
  double max_speed_m_s = 0.4;             // [m/s] target speed limit
  double max_rotation_speed_rad_s = 2.0;  // [rad/s]
  bool gripper_binary = true;             // command open (1) or closed (0) at 0.5
  double max_target_lead_m = 0.12;        // [m] target_step: how far the integrated target may lead the TCP
  WorkspaceBox workspace;                 // the mapper's hard envelope
  std::string base_frame = "base_link";
  int64_t calibration_epoch = 1;
  bool shadow = false;  // predict only (TETHER_POLICY_SHADOW), never lead
  // The card's values for rate, age and speeds.
  static PolicyConfig from_card(const ExperimentCard& card);
};

struct PolicyOutput {
  device_sample_t sample;  // the liveness/clutch side (TETHER_DEVICE)
  target_t target;         // the target (TETHER_TARGET, or TETHER_POLICY_SHADOW in shadow mode)
  Action action;           // what the model said (before limits)
};

// The device sample of a leader that is not a person (the policy, an action replay): stamped with
// the observation it was computed from (the watchdog's "device time"), clutch released while
// REVOKED (arming needs an operator ACK then), engaged otherwise so HOLD -> ACTIVE follows.
device_sample_t leader_sample(const std::string& device_id, int64_t seq, Micros observation_us, Micros now_us,
                              const Eigen::Isometry3d& target, double gripper_opening, int8_t authority_state);

// The target that goes with a leader sample: its trace plus utime_mapped = now, clutch_engaged
// only while leading, unit scales, operating zone (the caller marks saturation).
target_t leader_target(const device_sample_t& sample, Micros now_us, const Eigen::Isometry3d& target,
                       const Eigen::Isometry3d& raw, double gripper_opening, bool engaged, const std::string& base_frame);

class PolicyCore {
 public:
  PolicyCore(const PolicyModel& model, PolicyConfig config);

  void on_state(const follower_state_t& s);
  void on_task(const task_state_t& t);
  void on_authority(const authority_t& a);
  // Shadow mode with a target_step model: the leader's current target is the base of each step.
  void on_leader_target(const Eigen::Isometry3d& target) { leader_target_ = target; }
  // A reset: forget the history and the last target.
  void on_reset();

  // One control step. nullopt (and why in skip_reason()) without fresh observations.
  std::optional<PolicyOutput> tick(Micros now_us);
  const std::string& skip_reason() const { return skip_reason_; }
  const std::string& skip_code() const { return skip_code_; }  // "no_observation", "stale_observation" or ""
  const Counters& counters() const { return counters_; }
  const PolicyConfig& config() const { return cfg_; }

 private:
  const PolicyModel& model_;
  PolicyConfig cfg_;
  std::optional<follower_state_t> state_;
  std::optional<task_state_t> task_;
  int8_t authority_ = authority_t::STATE_REVOKED;
  int64_t grant_epoch_ = -1;
  std::deque<Observation> history_;  // newest first, at the control rate
  // Action chunking: the chunks that still cover a step (oldest first), by the step they were
  // predicted at and the TCP they were predicted from; step_ counts the steps acted on since the
  // last reset.
  struct Chunk {
    int64_t step;
    Eigen::Isometry3d tcp;
    std::vector<Action> actions;
  };
  std::deque<Chunk> chunks_;
  int64_t step_ = 0;
  // tcp: this step's TCP. A target_ahead chunk's targets are relative to the TCP it was
  // predicted from; they are re-expressed relative to this one before they are averaged.
  Action ensemble(std::vector<Action> chunk, const Eigen::Isometry3d& tcp);
  std::optional<Eigen::Isometry3d> last_target_, leader_target_;
  int64_t seq_ = 0;
  std::string skip_reason_, skip_code_;
  Counters counters_;
};

}  // namespace tether

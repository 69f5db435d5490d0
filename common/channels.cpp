#include "common/channels.hpp"

#include <algorithm>

#include <tether/all_types.hpp>

namespace tether {

// Rates follow the defaults of the services that publish them (services/<name>/README.md); max ages
// are a few nominal periods, the budget a consumer allows before it treats the stream as stale.
const std::vector<ChannelSpec>& channel_table() {
  static const std::vector<ChannelSpec> table = {
      {channel::kDevice, "tether.device_sample_t", &device_sample_t::getHash, 90, 0.05, true, false,
       "operator device samples (tracked controller, SpaceMouse, joystick, leader arm, hand)"},
      {channel::kDeviceUpstream, "tether.device_sample_t", &device_sample_t::getHash, 90, 0.05, true, false,
       "device samples before a fault relay (tether-fault drops/delays/reorders/duplicates them onto TETHER_DEVICE)"},
      {channel::kTarget, "tether.target_t", &target_t::getHash, 90, 0.05, true, false,
       "mapped TCP target in the robot base frame, raw and filtered"},
      {channel::kCommand, "tether.joint_command_t", &joint_command_t::getHash, 500, 0.01, true, false,
       "follower joint command; one owner holds the lease"},
      {channel::kCommandShadow, "tether.joint_command_t", &joint_command_t::getHash, 500, 0.01, true, false,
       "what a servo in shadow (servo.shadow) would command: never on TETHER_COMMAND, no follower takes it"},
      {channel::kState, "tether.follower_state_t", &follower_state_t::getHash, 500, 0.01, true, false, "measured follower state"},
      {channel::kStateUpstream, "tether.follower_state_t", &follower_state_t::getHash, 500, 0.01, true, false,
       "follower states before a delay relay (session/step_rig.cpp delays them onto TETHER_STATE: feedback delay)"},
      {channel::kTask, "tether.task_state_t", &task_state_t::getHash, 50, 0.1, true, false,
       "object and task state, success predicate"},
      {channel::kCameraPrefix, "tether.image_t", &image_t::getHash, 15, 0.2, true, true,
       "camera images, one channel per camera (TETHER_CAMERA_FRONT, TETHER_CAMERA_WRIST)",
       4u << 20 /* 4 MiB: a 1280x1024 rgb8 frame */, /*sealed=*/false},
      {channel::kAuthority, "tether.authority_t", &authority_t::getHash, 100, 0.05, true, false,
       "motion authority; also a heartbeat (silence means REVOKED)"},
      {channel::kLease, "tether.command_lease_t", &command_lease_t::getHash, 10, 0.35, true, false,
       "which servo instance may command the follower (the authority's announcement at 10 Hz and on change; the "
       "follower grants only to it)"},
      {channel::kWatchdog, "tether.watchdog_event_t", &watchdog_event_t::getHash, 0, 0, true, false,
       "authority transitions with their reason"},
      {channel::kOperator, "tether.operator_event_t", &operator_event_t::getHash, 0, 0, true, false,
       "operator acks, stops, clutch, interventions, labels"},
      {channel::kEpisode, "tether.episode_event_t", &episode_event_t::getHash, 0, 0, true, false,
       "episode reset/start/stop/abort and labels"},
      {channel::kCalibration, "tether.calibration_t", &calibration_t::getHash, 1, 3.0, true, false,
       "device-to-base calibration record in use (republished at 1 Hz)"},
      {channel::kHeartbeat, "tether.heartbeat_t", &heartbeat_t::getHash, 5, 0.6, true, false,
       "every service's heartbeat and counters"},
      {channel::kProcess, "tether.process_status_t", &process_status_t::getHash, 0, 0, true, false,
       "supervised process starts, exits and restarts (1 Hz and on change)"},
      {channel::kProcessV2, "tether.process_status_v2_t", &process_status_v2_t::getHash, 0, 0, true, false,
       "the same, plus readiness, CPU, RSS and heartbeat age (published beside TETHER_PROCESS)"},
      {channel::kFault, "tether.fault_event_t", &fault_event_t::getHash, 0, 0, true, false, "every injected fault"},
      {channel::kPolicyShadow, "tether.target_t", &target_t::getHash, 20, 0.2, true, false,
       "what tether-policy would command in shadow mode (no authority, never TETHER_TARGET)"},
      {channel::kJointTarget, "tether.joint_target_t", &joint_target_t::getHash, 100, 0.05, true, false,
       "joint-space target from a leader arm (tether-leader: calibration, start gate, ramp-in)"},
      {channel::kHand, "tether.hand_sample_t", &hand_sample_t::getHash, 90, 0.05, true, false,
       "a tracked human hand: 21 keypoints with per-point confidence, or a glove's sensors (beside its TETHER_DEVICE sample)"},
      {channel::kHandTarget, "tether.hand_target_t", &hand_target_t::getHash, 90, 0.05, true, false,
       "a dexterous hand's joint target from tether-retarget, with its hold state and per-feature retargeting error"},
      {channel::kHandState, "tether.follower_state_t", &follower_state_t::getHash, 100, 0.05, true, false,
       "the dexterous hand's measured joints (tether-hand-sim, or a real hand's driver)"},
      {channel::kClockExchange, "tether.clock_exchange_t", &clock_exchange_t::getHash, 50, 2.0, true, false,
       "four-timestamp clock exchanges: the reference host's requests, every other host's replies (tether-clock)",
       ChannelSpec{}.max_bytes, /*sealed=*/true, /*freshness_in_message=*/true},
      {channel::kClock, "tether.clock_offset_t", &clock_offset_t::getHash, 10, 1.0, true, false,
       "each remote host's clock offset to the reference host, its uncertainty and drift (tether-clock)", ChannelSpec{}.max_bytes,
       /*sealed=*/true, /*freshness_in_message=*/true},
      {channel::kPlanRequest, "tether.plan_request_t", &plan_request_t::getHash, 0, 0, true, false,
       "requests for planned global motion: home, a joint posture, a TCP pose (pre-grasp), cancel (tether-planner)"},
      {channel::kPlan, "tether.plan_status_t", &plan_status_t::getHash, 10, 0.35, true, false,
       "tether-planner's state, failure reason and plan figures (10 Hz and on change); EXECUTING/PAUSED: the planner "
       "leads the servo and the mapper yields"},
  };
  return table;
}

Micros lease_max_age_us() {
  return from_seconds(find_channel(channel::kLease)->max_age_s);
}

size_t max_payload_bytes(std::string_view channel) {
  const ChannelSpec* c = find_channel(channel);
  return c ? c->max_bytes : ChannelSpec{}.max_bytes;
}

int queue_capacity_for(std::string_view channel, int requested) {
  const size_t by_bytes = std::max<size_t>(1, kMaxQueueBytes / max_payload_bytes(channel));
  return static_cast<int>(std::min<size_t>(static_cast<size_t>(std::max(requested, 1)), by_bytes));
}

bool is_freshness_in_message(std::string_view channel) {
  const ChannelSpec* c = find_channel(channel);
  return c && c->freshness_in_message;
}

bool is_sealed_channel(std::string_view channel) {
  const ChannelSpec* c = find_channel(channel);
  return c && c->sealed;
}

const ChannelSpec* find_channel(std::string_view channel) {
  for (const auto& c : channel_table())
    if (!c.is_prefix && c.name == channel) return &c;
  for (const auto& c : channel_table())
    if (c.is_prefix && channel.size() > c.name.size() && channel.substr(0, c.name.size()) == c.name) return &c;
  return nullptr;
}

}  // namespace tether

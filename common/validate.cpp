#include "common/validate.hpp"

#include <cmath>
#include <string>

namespace tether {
namespace {

Reason bad(const char* code, std::string text) {
  return Reason{code, std::move(text)};
}

Check seq_ok(int64_t seq) {
  if (seq < 0) return bad("negative_seq", "seq " + std::to_string(seq) + " is negative");
  return std::nullopt;
}

Check in_unit_interval(double v, const char* what) {
  if (!std::isfinite(v)) return bad("non_finite", std::string(what) + " is not finite");
  if (v < 0.0 || v > 1.0) return bad("out_of_range", std::string(what) + " = " + std::to_string(v) + " is outside [0, 1]");
  return std::nullopt;
}

Check enum_ok(int v, int lo, int hi, const char* what) {
  if (v < lo || v > hi)
    return bad("bad_enum", std::string(what) + " = " + std::to_string(v) + " is not in [" + std::to_string(lo) + ", " +
                               std::to_string(hi) + "]");
  return std::nullopt;
}

template <class V>
Check finite_vector(const V& v, const char* what) {
  return check_finite(v.data(), static_cast<int>(v.size()), what);
}
#define TETHER_TRY_INNER(expr) \
  if (auto _r = (expr)) return _r

// Joint positions beyond any real joint's travel (|q| > 100 rad or m): a finite number this large
// is corruption or an attack, and integrating it would turn a servo's state into inf/NaN.
constexpr double kMaxJointMagnitude = 100.0;
template <class V>
Check joint_positions_ok(const V& v, const char* what) {
  TETHER_TRY_INNER(finite_vector(v, what));
  for (size_t i = 0; i < v.size(); ++i)
    if (std::abs(v[i]) > kMaxJointMagnitude)
      return bad("out_of_range", std::string(what) + "[" + std::to_string(i) + "] = " + std::to_string(v[i]) +
                                     " is beyond any joint's travel (|q| <= 100)");
  return std::nullopt;
}

Check nonnegative_finite(double v, const char* what) {
  if (!std::isfinite(v)) return bad("non_finite", std::string(what) + " is not finite");
  if (v < 0) return bad("out_of_range", std::string(what) + " = " + std::to_string(v) + " is negative");
  return std::nullopt;
}

#define TETHER_TRY(expr) \
  if (auto _r = (expr)) return _r

}  // namespace

Check validate(const trace_t& m) {
  // Host stamps are never negative; the device clock is the device's business.
  const int64_t host[] = {m.utime_acquire, m.utime_mapped, m.utime_command, m.utime_state};
  for (int64_t t : host)
    if (t < 0) return bad("out_of_range", "trace has a negative host timestamp");
  return std::nullopt;
}

Check validate(const pose_t& m) {
  return check_pose(m);
}

Check validate(const device_sample_t& m) {
  TETHER_TRY(seq_ok(m.seq));
  TETHER_TRY(validate(m.trace));
  TETHER_TRY(enum_ok(m.tracking, device_sample_t::TRACKING_OK, device_sample_t::TRACKING_LOST, "tracking"));
  TETHER_TRY(in_unit_interval(m.confidence, "confidence"));
  TETHER_TRY(in_unit_interval(m.trigger, "trigger"));
  if (m.pose_valid) TETHER_TRY(check_pose(m.pose, "pose"));
  if (m.twist_valid) TETHER_TRY(check_finite(m.twist, 6, "twist"));
  TETHER_TRY(finite_vector(m.joint_position, "joint_position"));
  for (const auto& k : m.keypoints) {
    if (k.size() != 3) return bad("bad_size", "keypoint does not have 3 coordinates");
    TETHER_TRY(check_position(k.data(), "keypoint"));
  }
  return std::nullopt;
}

Check validate(const target_t& m) {
  TETHER_TRY(seq_ok(m.seq));
  TETHER_TRY(validate(m.trace));
  TETHER_TRY(check_pose(m.tcp_target, "tcp_target"));
  TETHER_TRY(check_pose(m.tcp_target_raw, "tcp_target_raw"));
  TETHER_TRY(in_unit_interval(m.gripper_opening, "gripper_opening"));
  TETHER_TRY(nonnegative_finite(m.scale_translation, "scale_translation"));
  TETHER_TRY(nonnegative_finite(m.scale_rotation, "scale_rotation"));
  TETHER_TRY(nonnegative_finite(m.saturation_distance_m, "saturation_distance_m"));
  TETHER_TRY(enum_ok(m.zone, target_t::ZONE_OPERATING, target_t::ZONE_FORBIDDEN, "zone"));
  return std::nullopt;
}

Check validate(const joint_command_t& m) {
  TETHER_TRY(seq_ok(m.seq));
  TETHER_TRY(validate(m.trace));
  if (m.owner.empty()) return bad("empty", "owner is empty");
  if (m.num_joints <= 0) return bad("bad_size", "num_joints must be positive");
  TETHER_TRY(enum_ok(m.mode, joint_command_t::MODE_POSITION, joint_command_t::MODE_HOLD_MEASURED, "mode"));
  TETHER_TRY(enum_ok(m.authority_state, authority_t::STATE_REVOKED, authority_t::STATE_DEGRADED, "authority_state"));
  TETHER_TRY(joint_positions_ok(m.position, "position"));
  TETHER_TRY(finite_vector(m.velocity, "velocity"));
  TETHER_TRY(in_unit_interval(m.gripper_opening, "gripper_opening"));
  const double scales[] = {m.scale_authority, m.scale_joint_limit, m.scale_velocity, m.scale_singularity, m.scale_collision};
  for (double s : scales) TETHER_TRY(in_unit_interval(s, "scale"));
  return std::nullopt;
}

Check validate(const joint_target_t& m) {
  TETHER_TRY(seq_ok(m.seq));
  TETHER_TRY(validate(m.trace));
  if (m.num_joints <= 0) return bad("bad_size", "num_joints must be positive");
  TETHER_TRY(joint_positions_ok(m.position, "position"));
  TETHER_TRY(in_unit_interval(m.gripper_opening, "gripper_opening"));
  TETHER_TRY(enum_ok(m.gate, joint_target_t::GATE_RELEASED, joint_target_t::GATE_TRACKING, "gate"));
  TETHER_TRY(nonnegative_finite(m.max_gap_rad, "max_gap_rad"));
  return std::nullopt;
}

Check validate(const hand_sample_t& m) {
  TETHER_TRY(seq_ok(m.seq));
  TETHER_TRY(validate(m.trace));
  TETHER_TRY(enum_ok(m.source, hand_sample_t::SOURCE_OPTICAL, hand_sample_t::SOURCE_GLOVE, "source"));
  if (m.source == hand_sample_t::SOURCE_OPTICAL && m.num_keypoints != 21)
    return bad("bad_size", "an optical hand has 21 keypoints, not " + std::to_string(m.num_keypoints));
  if (m.source == hand_sample_t::SOURCE_GLOVE && m.num_sensors <= 0) return bad("bad_size", "a glove sample has no sensors");
  if (m.num_keypoints != 0 && m.num_keypoints != 21) return bad("bad_size", "num_keypoints must be 0 or 21");
  for (const auto& k : m.keypoints) TETHER_TRY(check_position(k.data(), "keypoint"));
  for (float c : m.keypoint_confidence) TETHER_TRY(in_unit_interval(c, "keypoint_confidence"));
  if (m.num_sensors < 0) return bad("bad_size", "num_sensors is negative");
  TETHER_TRY(finite_vector(m.sensor_raw, "sensor_raw"));
  TETHER_TRY(enum_ok(m.tracking, device_sample_t::TRACKING_OK, device_sample_t::TRACKING_LOST, "tracking"));
  TETHER_TRY(in_unit_interval(m.confidence, "confidence"));
  return std::nullopt;
}

Check validate(const hand_target_t& m) {
  TETHER_TRY(seq_ok(m.seq));
  TETHER_TRY(validate(m.trace));
  if (m.num_joints <= 0) return bad("bad_size", "num_joints must be positive");
  TETHER_TRY(finite_vector(m.position, "position"));
  TETHER_TRY(enum_ok(m.method, hand_target_t::METHOD_OPTIMIZER, hand_target_t::METHOD_JOINT_COPY, "method"));
  TETHER_TRY(enum_ok(m.hold, hand_target_t::HOLD_NONE, hand_target_t::HOLD_AUTHORITY, "hold"));
  if (m.num_features < 0) return bad("bad_size", "num_features is negative");
  TETHER_TRY(finite_vector(m.feature_error, "feature_error"));
  if (!std::isfinite(m.min_self_distance_m)) return bad("non_finite", "min_self_distance_m is not finite");
  return std::nullopt;
}

Check validate(const follower_state_t& m) {
  TETHER_TRY(seq_ok(m.seq));
  TETHER_TRY(validate(m.trace));
  if (m.num_joints <= 0) return bad("bad_size", "num_joints must be positive");
  TETHER_TRY(finite_vector(m.position, "position"));
  TETHER_TRY(finite_vector(m.velocity, "velocity"));
  TETHER_TRY(finite_vector(m.effort, "effort"));
  TETHER_TRY(in_unit_interval(m.gripper_opening, "gripper_opening"));
  TETHER_TRY(check_pose(m.tcp_pose, "tcp_pose"));
  TETHER_TRY(enum_ok(m.mode, follower_state_t::MODE_IDLE, follower_state_t::MODE_READ_ONLY, "mode"));
  return std::nullopt;
}

Check validate(const task_state_t& m) {
  TETHER_TRY(seq_ok(m.seq));
  TETHER_TRY(validate(m.trace));
  TETHER_TRY(check_pose(m.object_pose, "object_pose"));
  TETHER_TRY(check_pose(m.goal_pose, "goal_pose"));
  TETHER_TRY(enum_ok(m.phase, task_state_t::PHASE_RESET, task_state_t::PHASE_DROPPED, "phase"));
  return std::nullopt;
}

Check validate(const image_t& m) {
  TETHER_TRY(seq_ok(m.seq));
  TETHER_TRY(validate(m.trace));
  if (m.width <= 0 || m.height <= 0 || m.width > 8192 || m.height > 8192)
    return bad("out_of_range", "image size " + std::to_string(m.width) + "x" + std::to_string(m.height));
  if (m.encoding != "jpeg" && m.encoding != "png" && m.encoding != "rgb8")
    return bad("bad_enum", "encoding '" + m.encoding + "' is not jpeg, png or rgb8");
  if (m.encoding == "rgb8" && static_cast<int64_t>(m.size) != int64_t{3} * m.width * m.height)
    return bad("bad_size", "rgb8 image data size does not match width*height*3");
  if (m.size <= 0) return bad("bad_size", "image has no data");
  return std::nullopt;
}

Check validate(const authority_t& m) {
  TETHER_TRY(seq_ok(m.seq));
  TETHER_TRY(enum_ok(m.state, authority_t::STATE_REVOKED, authority_t::STATE_DEGRADED, "state"));
  TETHER_TRY(in_unit_interval(m.scale, "scale"));
  if (m.state == authority_t::STATE_REVOKED && m.scale != 0.0)
    return bad("out_of_range", "REVOKED authority with a non-zero scale");
  if (std::isnan(m.sample_age_s)) return bad("non_finite", "sample_age_s is NaN");
  return std::nullopt;
}

Check validate(const command_lease_t& m) {
  TETHER_TRY(seq_ok(m.seq));
  TETHER_TRY(enum_ok(m.authority_state, authority_t::STATE_REVOKED, authority_t::STATE_DEGRADED, "authority_state"));
  if (m.num_instances < 0) return bad("out_of_range", "negative num_instances");
  if (m.num_instances != 1 && !m.holder.empty())
    return bad("out_of_range", "a holder named while " + std::to_string(m.num_instances) + " instances are live");
  return std::nullopt;
}

Check validate(const watchdog_event_t& m) {
  TETHER_TRY(seq_ok(m.seq));
  TETHER_TRY(enum_ok(m.from_state, authority_t::STATE_REVOKED, authority_t::STATE_DEGRADED, "from_state"));
  TETHER_TRY(enum_ok(m.to_state, authority_t::STATE_REVOKED, authority_t::STATE_DEGRADED, "to_state"));
  return std::nullopt;
}

Check validate(const operator_event_t& m) {
  TETHER_TRY(seq_ok(m.seq));
  TETHER_TRY(enum_ok(m.kind, operator_event_t::KIND_ACK, operator_event_t::KIND_EPISODE_STOP, "kind"));
  return std::nullopt;
}

Check validate(const episode_event_t& m) {
  TETHER_TRY(seq_ok(m.seq));
  TETHER_TRY(enum_ok(m.kind, episode_event_t::KIND_RESET, episode_event_t::KIND_LABEL, "kind"));
  TETHER_TRY(enum_ok(m.outcome, episode_event_t::OUTCOME_UNKNOWN, episode_event_t::OUTCOME_ABORTED, "outcome"));
  if (m.kind != episode_event_t::KIND_LABEL && m.episode_id.empty()) return bad("empty", "episode_id is empty");
  return std::nullopt;
}

Check validate(const calibration_t& m) {
  TETHER_TRY(seq_ok(m.seq));
  if (m.epoch < 1) return bad("bad_epoch", "calibration epoch " + std::to_string(m.epoch) + " is not >= 1");
  TETHER_TRY(check_pose(m.base_from_device, "base_from_device"));
  TETHER_TRY(enum_ok(m.handedness, calibration_t::HANDED_RIGHT, calibration_t::HANDED_LEFT, "handedness"));
  TETHER_TRY(nonnegative_finite(m.residual_rms_m, "residual_rms_m"));
  TETHER_TRY(nonnegative_finite(m.residual_max_m, "residual_max_m"));
  return std::nullopt;
}

Check validate(const heartbeat_t& m) {
  TETHER_TRY(seq_ok(m.seq));
  if (m.service.empty()) return bad("empty", "service is empty");
  TETHER_TRY(enum_ok(m.status, heartbeat_t::STATUS_OK, heartbeat_t::STATUS_STOPPING, "status"));
  return std::nullopt;
}

Check validate(const process_status_t& m) {
  TETHER_TRY(seq_ok(m.seq));
  if (m.service.empty()) return bad("empty", "service is empty");
  TETHER_TRY(enum_ok(m.state, process_status_t::STATE_STARTING, process_status_t::STATE_STOPPED, "state"));
  return std::nullopt;
}

Check validate(const process_status_v2_t& m) {
  TETHER_TRY(seq_ok(m.seq));
  if (m.service.empty()) return bad("empty", "service is empty");
  TETHER_TRY(enum_ok(m.state, process_status_t::STATE_STARTING, process_status_t::STATE_STOPPED, "state"));
  if (!std::isfinite(m.cpu_percent) || m.cpu_percent < 0) return bad("out_of_range", "cpu_percent must be finite and >= 0");
  if (!std::isfinite(m.uptime_s) || !std::isfinite(m.heartbeat_age_s))
    return bad("non_finite", "uptime_s/heartbeat_age_s not finite");
  return std::nullopt;
}

Check validate(const fault_event_t& m) {
  TETHER_TRY(seq_ok(m.seq));
  if (m.fault.empty()) return bad("empty", "fault is empty");
  TETHER_TRY(enum_ok(m.phase, fault_event_t::PHASE_INJECT, fault_event_t::PHASE_CLEAR, "phase"));
  return std::nullopt;
}

Check validate(const clock_exchange_t& m) {
  TETHER_TRY(seq_ok(m.seq));
  TETHER_TRY(enum_ok(m.kind, clock_exchange_t::KIND_REQUEST, clock_exchange_t::KIND_REPLY, "kind"));
  if (m.reference.empty() || m.reference_host.empty()) return bad("empty", "reference or reference_host is empty");
  if (m.t1 <= 0) return bad("out_of_range", "t1 = " + std::to_string(m.t1) + " is not a stamp");
  if (m.kind == clock_exchange_t::KIND_REPLY) {
    if (m.remote_host.empty()) return bad("empty", "a reply without remote_host");
    if (m.t2 <= 0 || m.t3 < m.t2)
      return bad("out_of_range",
                 "reply stamps t2 = " + std::to_string(m.t2) + ", t3 = " + std::to_string(m.t3) + " (t3 before t2, or no stamp)");
  }
  return std::nullopt;
}

Check validate(const clock_offset_t& m) {
  TETHER_TRY(seq_ok(m.seq));
  if (m.reference_host.empty() || m.remote_host.empty()) return bad("empty", "reference_host or remote_host is empty");
  for (double v : {m.offset_us, m.drift_ppm})
    if (!std::isfinite(v)) return bad("non_finite", "offset_us or drift_ppm is not finite");
  TETHER_TRY(nonnegative_finite(m.uncertainty_us, "uncertainty_us"));
  TETHER_TRY(nonnegative_finite(m.drift_error_ppm, "drift_error_ppm"));
  TETHER_TRY(nonnegative_finite(m.min_round_trip_us, "min_round_trip_us"));
  if (m.exchanges < 0 || m.steps < 0 || m.refused < 0) return bad("out_of_range", "a negative count");
  return std::nullopt;
}

Check validate(const plan_request_t& m) {
  TETHER_TRY(seq_ok(m.seq));
  TETHER_TRY(enum_ok(m.kind, plan_request_t::KIND_HOME, plan_request_t::KIND_CANCEL, "kind"));
  if (m.num_joints < 0) return bad("bad_size", "num_joints is negative");
  // Only a joint goal's arrays are read (lcm-gen's decode leaves a reused message's arrays as they
  // were when num_joints is 0, so they are not compared for the other kinds).
  if (m.kind == plan_request_t::KIND_JOINTS) {
    if (m.num_joints == 0) return bad("bad_size", "a joint goal needs its joints");
    TETHER_TRY(joint_positions_ok(m.position, "position"));
  }
  if (m.kind == plan_request_t::KIND_POSE) TETHER_TRY(validate(m.tcp_goal));  // finite, unit quaternion
  return std::nullopt;
}

Check validate(const plan_status_t& m) {
  TETHER_TRY(seq_ok(m.seq));
  TETHER_TRY(enum_ok(m.state, plan_status_t::STATE_IDLE, plan_status_t::STATE_ABORTED, "state"));
  TETHER_TRY(enum_ok(m.failure, plan_status_t::FAILURE_NONE, plan_status_t::FAILURE_BUSY, "failure"));
  TETHER_TRY(in_unit_interval(m.progress, "progress"));
  return std::nullopt;
}

}  // namespace tether

#pragma once
// Receipt validation for every wire type: what a node checks before a message may reach a core.
// Each returns nullopt or a Reason whose code becomes a counter ("rx.<CHANNEL>.<code>").
// Codes: non_finite, non_unit_quaternion, out_of_range, bad_enum, bad_size, negative_seq, empty.
#include <tether/all_types.hpp>

#include "common/frames.hpp"

namespace tether {

Check validate(const trace_t& m);
Check validate(const pose_t& m);
Check validate(const device_sample_t& m);
Check validate(const target_t& m);
Check validate(const joint_command_t& m);
Check validate(const joint_target_t& m);
Check validate(const hand_sample_t& m);
Check validate(const hand_target_t& m);
Check validate(const follower_state_t& m);
Check validate(const task_state_t& m);
Check validate(const image_t& m);
Check validate(const authority_t& m);
Check validate(const command_lease_t& m);
Check validate(const watchdog_event_t& m);
Check validate(const operator_event_t& m);
Check validate(const episode_event_t& m);
Check validate(const calibration_t& m);
Check validate(const heartbeat_t& m);
Check validate(const process_status_t& m);
Check validate(const process_status_v2_t& m);
Check validate(const fault_event_t& m);
Check validate(const clock_exchange_t& m);
Check validate(const clock_offset_t& m);
Check validate(const plan_request_t& m);
Check validate(const plan_status_t& m);

}  // namespace tether

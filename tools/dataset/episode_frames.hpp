#pragma once
// One recorded episode (a tether-logger .lcmlog) as training frames on one timeline at a declared
// rate. Every stream is placed by the stamp its producer wrote (follower state: utime_state, task:
// utime_state, target: utime_mapped, authority: utime), never by LCM's receive time. Frame k at
// t_k holds the newest state, task and target stamped at or before t_k, so an action never comes
// from the future of its observation.
//
// Clutch-open periods stay in the data as states: `engaged` is false while the operator is not
// moving the target (authority not ACTIVE/DEGRADED, or the clutch released, e.g. a recenter), and
// the action there is the held target relative to the TCP, not a zero. Training skips them.
#include <string>
#include <vector>

#include "services/policy/observation.hpp"

namespace tether {

struct EpisodeFrame {
  double t_s = 0;  // [s] from the first frame
  Observation obs;
  Action action;  // the mapped target relative to the TCP (tcp_delta)
  Action step;    // the next frame's target relative to this frame's (target_step)
  bool engaged = false;
  bool step_valid = false;  // engaged here and at the next frame
  bool planned = false;     // tether-planner led the arm (TETHER_PLAN: planning, executing, paused): not teleoperation
  bool success = false;     // the task's success predicate at this frame
  int8_t task_phase = 0;
};

struct RecordedEpisode {
  std::string id, file, outcome = "unknown", failure_reason;
  int64_t seed = -1;
  int num_joints = 0;
  std::vector<std::string> joint_names;
  Eigen::Isometry3d cube_start = Eigen::Isometry3d::Identity();  // object pose at the first task message
  std::vector<EpisodeFrame> frames;
  Micros first_active_us = 0;  // first ACTIVE authority stamp (0 = never armed)
  int planned_frames = 0;      // frames tether-planner led (labelled, never engaged)
};

// Reads path (and its .manifest.json beside it for the outcome). Frames run from the first
// ACTIVE authority state to the last follower state, every 1/rate_hz. Throws std::runtime_error
// with the reason for a file that cannot be read or has no state/task/target stream.
// gripper_lookahead_s: each frame's step carries the gripper commanded that much later.
// step_horizon_s: each frame's step is the mean step over that span ahead (at least one frame).
RecordedEpisode read_episode(const std::string& path, double rate_hz, double gripper_lookahead_s = 0, double step_horizon_s = 0);

// target_ahead labels: the mapped targets of frames k, k+1, ... k+chunk_steps-1 (the last frame
// repeats past the end) relative to frame k's TCP, each with the gripper commanded
// gripper_ahead_frames later. Element 0 is frame k's tcp_delta target. Anchored to what the policy
// sees at k, so executing a chunk never integrates the policy's own earlier outputs.
std::vector<Action> target_ahead_chunk(const RecordedEpisode& ep, size_t k, int chunk_steps, size_t gripper_ahead_frames);

// The card's training action of a frame, and whether the frame is trained on.
const Action& training_action(const EpisodeFrame& f, const std::string& action);
bool trains_on(const EpisodeFrame& f, const std::string& action);

// The start-region cell an episode's cube started in ("near_right", "far_left", ...): x splits
// at split_x_m (near = closer to the base), y at split_y_m (left = +y).
std::string placement_condition(const Eigen::Isometry3d& cube_start, double split_x_m, double split_y_m);

}  // namespace tether

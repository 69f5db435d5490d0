#pragma once
// A model of a person holding a tracked controller and doing the pick/place task by watching the
// robot. It stands in a device (tracking) frame that is rotated and offset from the robot base,
// sees the follower's TCP and the task with a reaction delay, and moves its hand to close the
// gap: speed-limited, with tremor. It holds the clutch to move, re-clutches when its hand leaves
// a comfortable reach (recentre), squeezes and releases the trigger, acknowledges faults, and can
// fail on purpose in labelled ways so failures exist in the data. Pure: time passed in.
#include <Eigen/Geometry>
#include <deque>
#include <string>
#include <vector>

#include <tether/all_types.hpp>

#include "common/channels.hpp"
#include "common/clock.hpp"
#include "common/config.hpp"

namespace tether {

struct OperatorConfig {
  // The tracking frame's convention: "z_up" (a runtime whose frame is z up, the person at the
  // robot's left facing it) or "webxr" (a WebXR local-floor space: y up, -z forward, the person
  // behind the robot facing its +x; the frame tether-device-webxr publishes).
  std::string device_frame = "z_up";
  Eigen::Isometry3d base_from_device = default_base_from_device();  // where the person stands
  Eigen::Vector3d chest = Eigen::Vector3d(0, 0, 1.1);               // device frame: where the hand rests (the home TCP)
  double scale_translation = 1.0;                                   // the mapper's scales (the person has learned them)
  double scale_rotation = 1.0;
  double reaction_delay_s = 0.15;       // [s] what it sees is this old
  double gain = 3.0;                    // [1/s] hand speed per metre of TCP error
  double max_hand_speed_m_s = 0.35;     // [m/s]
  double tremor_m = 0.0004;             // [m] std of hand tremor (low-passed)
  double comfort_radius_m = 0.22;       // [m] hand distance from the chest before re-clutching
  double position_tolerance_m = 0.006;  // [m] "close enough" for a waypoint
  double yaw_tolerance_rad = 0.05;
  double settle_s = 0.25;        // [s] a waypoint must hold this long
  std::string failure = "none";  // none | miss_grasp | drop | abort
  bool auto_ack = true;          // acknowledge faults by itself (false: a drill sends the ACKs)
  uint64_t seed = 1;

  static Eigen::Isometry3d default_base_from_device(const std::string& device_frame = "z_up");
  static OperatorConfig from(Config& cfg);
};

class ScriptedOperator {
 public:
  enum class Phase { kArm, kApproach, kDescend, kGrasp, kLift, kCarry, kLower, kRelease, kRetreat, kDone };

  explicit ScriptedOperator(OperatorConfig config);

  // A new episode: forget everything but the calibration; draw tremor from seed.
  void reset(uint64_t seed, const std::string& failure, Micros now_us);

  void observe_state(const follower_state_t& s, Micros now_us);
  void observe_task(const task_state_t& t, Micros now_us);
  void observe_authority(const authority_t& a, Micros now_us);
  // tether-planner's status: while it leads (planning, executing, paused), the operator holds the
  // clutch as the deadman and keeps the hand still; it lets go when the plan ends.
  void observe_plan(const plan_status_t& p, Micros now_us);

  // The next device sample (pose in the device frame, buttons, trigger), at the device rate.
  device_sample_t sample(Micros now_us);
  // Operator events since the last call (ACKs, labels, stop).
  std::vector<operator_event_t> take_events();

  Phase phase() const { return phase_; }
  bool done() const { return phase_ == Phase::kDone; }
  // "" while running; "success" or a failure label once done.
  const std::string& outcome() const { return outcome_; }
  Micros failure_onset_us() const { return failure_onset_us_; }
  int recenters() const { return recenters_; }
  static const char* phase_name(Phase p);

 private:
  struct Seen {
    Micros t;
    Eigen::Isometry3d tcp;
    double gripper;
  };
  void plan(Micros now);
  void advance(Phase next, Micros now);
  void fail(const std::string& label, Micros now);
  double uniform();
  double normal();

  OperatorConfig cfg_;
  std::deque<Seen> seen_;
  Seen view_{};
  bool have_view_ = false, have_task_ = false;
  task_state_t task_{};
  authority_t authority_{};
  bool have_authority_ = false;
  bool planner_leading_ = false;
  Micros plan_seen_us_ = -1;
  Micros plan_max_age_us_ = from_seconds(find_channel(channel::kPlan)->max_age_s);
  Phase phase_ = Phase::kArm;
  Micros phase_since_ = 0, in_tolerance_since_ = -1, last_us_ = 0, last_ack_us_ = -1;
  Eigen::Vector3d chest_;  // device frame: where the hand rests
  Eigen::Isometry3d hand_ = Eigen::Isometry3d::Identity();
  Eigen::Vector3d tremor_ = Eigen::Vector3d::Zero();
  bool clutch_ = false, recentering_ = false;
  float trigger_ = 0;
  Eigen::Vector3d goal_p_ = Eigen::Vector3d::Zero();
  double goal_yaw_ = 0;
  int64_t seq_ = 0, event_seq_ = 0;
  uint64_t rng_ = 1;
  std::vector<operator_event_t> events_;
  std::string outcome_;
  Micros failure_onset_us_ = 0;
  int recenters_ = 0;
  double cube_yaw_ = 0;
  bool dropped_on_purpose_ = false;
};

}  // namespace tether

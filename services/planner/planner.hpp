#pragma once
// tether-planner's core: requests in (home, a joint posture, a TCP pose, cancel), a plan from the
// measured state (motion_planner.hpp), and its execution as a stream of joint targets for the
// servo's joint mode, under the same authority as teleoperation:
//   - execution needs ACTIVE/DEGRADED (the operator holds the clutch: a deadman); DEGRADED slows
//     the trajectory's clock by the authority's scale;
//   - HOLD (clutch released, stop button) pauses: the trajectory's clock stops and the target
//     stays where it was; ACTIVE again resumes, the clock's rate ramping from zero so the target
//     starts from rest;
//   - REVOKED aborts (nothing resumes by itself);
//   - the clock also waits for the arm: it slows as its target gets ahead of the measured posture
//     and stops at track_bound_rad, and at rest at every vertex until the arm is there (the executed path is the
//     planned polyline, within the follower's tracking error).
// Pure: inputs in, time passed in; planning is synchronous (wall time measured, not used).
#include <Eigen/Dense>
#include <optional>
#include <string>

#include <tether/all_types.hpp>

#include "common/clock.hpp"
#include "common/config.hpp"
#include "services/planner/motion_planner.hpp"

namespace tether {

struct PlannerConfig {
  MotionPlannerConfig motion;
  double rate_hz = 500;                 // [Hz] joint targets while executing or paused (the servo's rate: it steps on each)
  double status_rate_hz = 10;           // [Hz] TETHER_PLAN (also on every change)
  double state_max_age_s = 0.05;        // [s] the measured state a plan starts from is at most this old
  double track_bound_rad = 0.1;         // [rad] the clock slows from half this gap (target - measured) and stops at it
  double vertex_tolerance_rad = 0.001;  // [rad] at each vertex the arm is this close before the next segment
  double goal_tolerance_rad = 0.001;    // [rad] success: every joint this close to the goal (a next plan starts there)
  double resume_ramp_s = 0.3;           // [s] the trajectory clock's rate ramps 0 -> 1 after every (re)start
  double stall_timeout_s = 3.0;         // [s] authorized but the clock has not moved: FAILED (tracking)
  double authority_timeout_s = 0.1;     // [s] no TETHER_AUTHORITY this long = REVOKED

  static PlannerConfig from(Config& cfg);
};

class Planner {
 public:
  Planner(const MotionPlanner& motion, PlannerConfig config, std::vector<double> home);

  void on_state(const follower_state_t& s, Micros now_us);
  void on_authority(const authority_t& a, Micros now_us);
  // Plans at once (synchronously) and starts executing (or fails with nothing moved). Returns why
  // the request was refused without being taken ("" when taken: a plan, a failure or a cancel).
  std::string on_request(const plan_request_t& r, Micros now_us);
  // The joint target for now while executing or paused (the planner's own message, valid until
  // the next step); nullptr otherwise.
  const joint_target_t* step(Micros now_us);
  plan_status_t status(Micros now_us) const;
  // Whether the authority now asks for a pause, a resume or an abort (the node steps at once then;
  // otherwise only on its timer, so the servo gets targets at one even rate).
  bool transition_due(Micros now_us) const;
  // True once per change of state (the node publishes the status at once).
  bool take_changed() {
    const bool c = changed_;
    changed_ = false;
    return c;
  }
  int8_t state() const { return state_; }
  bool leading() const {
    return state_ == plan_status_t::STATE_EXECUTING || state_ == plan_status_t::STATE_PAUSED ||
           state_ == plan_status_t::STATE_PLANNING;
  }
  const PlanOutcome& last_plan() const { return plan_; }
  const std::string& reason() const { return reason_; }
  double trajectory_time_s() const { return tau_; }
  const PlannerConfig& config() const { return cfg_; }

 private:
  void finish(int8_t state, int8_t failure, std::string reason);
  bool authorized(Micros now) const;
  Eigen::VectorXd goal_of(const plan_request_t& r, std::string* why) const;
  Eigen::VectorXd start_posture() const;

  const MotionPlanner& motion_;
  PlannerConfig cfg_;
  Eigen::VectorXd home_;
  std::vector<std::string> joint_names_;
  int n_;

  bool have_state_ = false;
  Eigen::VectorXd q_meas_;
  double gripper_meas_ = 1.0;
  Micros state_rx_ = -1, state_stamp_ = -1;
  authority_t authority_{};
  Micros authority_rx_ = -1;

  int8_t state_ = plan_status_t::STATE_IDLE;
  int8_t failure_ = plan_status_t::FAILURE_NONE;
  std::string reason_, label_;
  bool changed_ = true;
  int64_t plan_id_ = 0, request_seq_ = -1, target_seq_ = 0;
  joint_target_t target_{};  // what step() fills and returns (value-initialized: lcm-gen types have no defaults)
  PlanOutcome plan_;
  double gripper_hold_ = 1.0;
  double tau_ = 0;                            // trajectory time executed [s]
  double clock_rate_ = 0;                     // d tau / dt now: ramp, scale and governor, slew-limited
  std::optional<Eigen::VectorXd> last_goal_;  // the goal of the plan that just succeeded
  Micros last_step_ = -1;                     // the previous step's time
  Micros run_since_ = -1;                     // the clock's last (re)start, for the rate ramp
  Micros moved_at_ = -1;                      // the last time tau advanced (stall detection)
};

}  // namespace tether

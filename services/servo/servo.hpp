#pragma once
// The servo: TCP target -> joint command, at its own rate, on the KDL chain from the URDF.
//   pose error -> twist (gains, speed caps, x authority scale, x ramp-in after every grant)
//   -> damped least squares (damping grows as the smallest singular value falls)
//   -> limits, each reported as a reason bit with its scale in the command:
//      acceleration (uniform), velocity (uniform, keeps the direction), singularity (only motion
//      that raises the condition number is slowed: the arm can always leave), collision
//      (direction-aware velocity damper: a pair's closing speed is limited, falling to zero at the
//      stop distance; moving away is free),
//      joint position margins (a joint slows in its margin and stops at its limit; motion out of
//      the limit is free).
// It integrates its own commanded state (never stale feedback) and keeps it within a drift bound
// of the measured state; the drift correction is itself rate-limited, so a jump in the measured
// state cannot make the command jump. It follows one follower's state stream (seq continuous,
// stamp fresh); another stream (a second follower, a replayed log) is ignored and counted.
// Without ACTIVE/DEGRADED authority it commands HOLD (REVOKED: hold the measured position).
// Exactly one servo commands: the one the authority announces on TETHER_LEASE; a servo stands
// by only for another announced holder, never for an unknown owner on the bus.
#include <Eigen/Dense>
#include <kdl/chainjnttojacsolver.hpp>
#include <memory>
#include <optional>
#include <string>

#include <tether/all_types.hpp>

#include "common/clock.hpp"
#include "common/robot/collision_checker.hpp"
#include "common/config.hpp"
#include "common/robot/robot_model.hpp"

namespace tether {

struct ServoConfig {
  double rate_hz = 500;                    // [Hz] command rate when no new target arrives (the floor)
  bool command_on_target = true;           // also command at once on every new target / joint target
  bool shadow = false;                     // compute and publish on TETHER_COMMAND_SHADOW only, never TETHER_COMMAND
  double linear_gain = 8.0;                // [1/s] position error -> linear velocity
  double angular_gain = 8.0;               // [1/s] rotation error -> angular velocity
  double joint_gain = 25.0;                // [1/s] joint error -> joint velocity (joint targets: a leader's
                                           // posture; lag = joint speed / gain, 0.03 rad at 0.8 rad/s)
  double max_linear_m_s = 0.5;             // [m/s] TCP speed cap
  double max_angular_rad_s = 2.0;          // [rad/s]
  double damping_min = 0.005;              // DLS damping away from singularities
  double damping_max = 0.08;               // DLS damping at a singularity
  double damping_sigma = 0.05;             // smallest singular value under which damping grows
  double singularity_slow = 17;            // condition number: slow from here (MoveIt Servo default)
  double singularity_halt = 30;            // condition number: halt here (only motion that raises it)
  double joint_margin_rad = 0.1;           // [rad] slow-down zone before a joint limit (MoveIt: 0.1)
  double velocity_scale = 1.0;             // [-] fraction of the URDF velocity limits
  double max_joint_accel_rad_s2 = 10;      // [rad/s^2]
  double self_stop_m = 0.01;               // [m] self-collision stop distance (MoveIt: 0.01)
  double scene_stop_m = 0.02;              // [m] scene-collision stop distance (MoveIt: 0.02)
  double slow_band_m = 0.05;               // [m] slowing starts this far before the stop distance
  double collision_approach_m_s = 0.5;     // [m/s] approach speed allowed at the band's edge (0 at the stop)
  double collision_exact_margin_m = 0.01;  // [m] beyond stop + slow band + this, pair distances are sphere bounds (no FCL)
  double target_max_age_s = 0.1;           // [s] older targets are ignored (HOLD)
  double authority_timeout_s = 0.1;        // [s] no TETHER_AUTHORITY this long = REVOKED
  double ramp_time_s = 0.3;                // [s] twist ramps from 0 to 1 after every grant
  double drift_bound_rad = 0.05;           // [rad] commanded state stays this close to measured
  double lease_periods = 5;                // lease expiry = now + this many periods
  double state_max_age_s = 0.05;           // [s] a follower state stamped longer ago is ignored
  double state_rebind_s = 0.2;             // [s] the followed state stream silent this long: follow a new one

  static ServoConfig from(Config& cfg);
  Micros period_us() const { return period_from_rate_hz(rate_hz); }
  // The timer's floor after an event step, and the longest interval a step integrates over: 1.5
  // periods, so a target at the servo's own rate that comes a little late is not preceded by a
  // timer command on the previous one.
  Micros floor_us() const { return period_us() * 3 / 2; }
};

class Servo {
 public:
  // collision may be null (no collision limits). owner and lease_id identify this instance; an
  // older instance (smaller lease_id) keeps the command channel.
  Servo(const RobotModel& model, const CollisionChecker* collision, ServoConfig config, std::string owner, int64_t lease_id);

  void on_state(const follower_state_t& s, Micros now_us);
  void on_target(const target_t& t, Micros now_us);
  // A leader arm's joint target (TETHER_JOINT_TARGET): tracked in joint space when it is the
  // fresher input and engaged; joints matched by name.
  void on_joint_target(const joint_target_t& t, Micros now_us);
  void on_authority(const authority_t& a, Micros now_us);
  // The authority's announcement of who holds the command lease (TETHER_LEASE).
  void on_lease(const command_lease_t& l, Micros now_us);
  // Every TETHER_COMMAND heard, including our own (ignored).
  void on_command_heard(const joint_command_t& c, Micros now_us);

  // The command for this cycle; nullopt while standing by (no follower state yet, or another
  // servo holds the channel). Steps need not be periodic: each integrates over the time since the
  // last one (at most 1.5 periods), so a step on a target's arrival and the timer's floor mix.
  std::optional<joint_command_t> step(Micros now_us);
  // Event-driven stepping (servo.command_on_target): whether a step is due now, beside the timer.
  // A new target or joint target makes one due; a repeated packet (no newer acquire stamp) does
  // not. It stays pending until the authority's last verdict was reached at or after the input's
  // sample was acquired: a sample the authority revokes on must never move the arm because its
  // target overtook the verdict (the authority publishes a verdict per sample). Never twice at
  // one instant; any step clears it.
  bool step_due(Micros now_us) const;
  // Inputs that arrived before the authority's verdict on their sample and waited for it.
  int64_t awaited_verdicts() const { return awaited_verdicts_; }
  // What to send on the way out: HOLD at the commanded state.
  std::optional<joint_command_t> shutdown_command(Micros now_us);

  bool in_conflict() const { return conflict_; }
  // Follower states ignored: from another stream than the one followed, or stamped too long ago.
  int64_t foreign_states() const { return foreign_states_; }
  int64_t stale_states() const { return stale_states_; }
  int64_t stale_authority() const { return stale_authority_; }
  // Commands from another owner heard while the follower executes ours.
  int64_t intruder_commands() const { return intruder_commands_; }
  const std::string& intruder_owner() const { return intruder_owner_; }
  Micros intruder_seen_us() const { return intruder_seen_; }
  const std::string& conflict_owner() const { return conflict_owner_; }
  const Eigen::VectorXd& commanded() const { return q_cmd_; }
  int8_t effective_authority(Micros now_us) const;
  const ServoConfig& config() const { return cfg_; }

 private:
  joint_command_t base_command(Micros now, int8_t mode, int8_t authority);
  double condition_number(const Eigen::VectorXd& q) const;
  double limit_velocity_uniformly(Eigen::VectorXd& v, int32_t& limiting) const;
  Eigen::VectorXd cartesian_step(double dt, double ramp, joint_command_t& c, int32_t& limiting, double& s_vel);
  Eigen::VectorXd joint_step(double dt, double ramp, joint_command_t& c, int32_t& limiting, double& s_vel);
  // The stages of a step that need the arm's model (the pure ones are services/servo/servo_stages.hpp).
  Eigen::VectorXd singularity_stage(const Eigen::VectorXd& dq, double cond, const Eigen::Isometry3d& target, int32_t& limiting,
                                    joint_command_t& c) const;
  Eigen::VectorXd probe_out_of_singularity(const Eigen::JacobiSVD<Eigen::MatrixXd>& svd, double cond,
                                           const Eigen::Isometry3d& target, double dt, double ramp,
                                           const Eigen::VectorXd& blocked) const;
  double collision_stage(const Eigen::VectorXd& dq, double dt, joint_command_t& c, int32_t& limiting) const;

  const RobotModel& model_;
  const CollisionChecker* collision_;
  std::vector<double> pair_stop_m_;  // per collision pair: scene_stop_m or self_stop_m
  ServoConfig cfg_;
  std::string owner_;
  int64_t lease_id_;
  std::unique_ptr<KDL::ChainJntToJacSolver> jac_;
  int n_;

  bool have_state_ = false;
  int64_t state_seq_ = -1;  // seq of the last state of the followed stream
  Micros state_rx_ = -1;
  int64_t foreign_states_ = 0, stale_states_ = 0, stale_authority_ = 0;
  std::string lease_holder_;
  Micros lease_rx_ = -1;
  Eigen::VectorXd q_meas_, q_cmd_, v_prev_;
  std::vector<std::string> joint_names_;
  bool have_target_ = false;
  target_t target_{};
  Micros target_rx_ = 0;
  bool have_joint_target_ = false;
  joint_target_t joint_target_{};
  Micros joint_target_rx_ = 0;
  std::vector<int> joint_target_index_;  // per model joint: its index in the joint target, or -1
  authority_t authority_{};
  Micros authority_rx_ = -1;
  int64_t ramp_epoch_ = -1;
  Micros ramp_start_ = 0;
  Micros grant_time_ = 0;
  bool conflict_ = false;
  std::string accepted_owner_;  // the follower's, from its state
  int64_t intruder_commands_ = 0;
  std::string intruder_owner_;
  Micros intruder_seen_ = -1;
  std::string conflict_owner_;
  Micros conflict_seen_ = 0;
  int64_t seq_ = 0;
  bool verdict_covers(Micros acquire_us) const;
  Micros newest_input_acquire_us() const;  // the fresher of target and joint target
  void input_arrived(Micros acquire_us, Micros previous_acquire_us, bool first);
  Micros last_step_us_ = -1;
  bool step_pending_ = false;
  int64_t awaited_verdicts_ = 0;
};

}  // namespace tether

#pragma once
// The MuJoCo follower core: a pick/place scene with one arm, driven by joint commands from the
// current owner, holding by itself when commands go stale, and judging the task. Time is passed
// in (host microseconds); physics advances in fixed steps to the time it is given, so the same
// seed and command stream give a bitwise-identical state stream. No LCM, no threads, no clock.
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include <tether/follower_state_t.hpp>
#include <tether/task_state_t.hpp>

#include "common/config.hpp"
#include "common/robot/robot_description.hpp"
#include "sim/follower/command_gate.hpp"

// MuJoCo's model and data, declared as mujoco.h does: who only holds a follower needs no MuJoCo
// header (the session, the tests); who reads the model includes <mujoco/mujoco.h> itself.
typedef struct mjModel_ mjModel;
typedef struct mjData_ mjData;

namespace tether {

// Parameters, with defaults and units (services/follower_sim/README.md lists them).
struct FollowerConfig {
  std::string robot_config;          // sim/models/<robot>/<robot>.toml
  std::string scene;                 // MJCF scene that includes the robot
  double physics_rate_hz = 1000;     // [Hz] MuJoCo steps (timestep = 1 / rate)
  double command_rate_hz = 500;      // [Hz] nominal command rate (sets the stale default)
  double stale_timeout_s = 0;        // [s] 0 = 3 command periods
  double authority_timeout_s = 0.1;  // [s] position commands need ACTIVE/DEGRADED heard this recently
  double max_speed_factor = 1.5;     // [-] the control target moves at most this x the URDF
                                     //     velocity limit per physics step (a far command is slewed)
  bool gravity_compensation = true;  // arm joints get qfrc_bias, as a real arm's controller does
  bool reset_arm = true;             // a reset teleports the arm home; false: only the object and gripper
  bool read_only = false;            // publish state, refuse every command (commissioning a real arm)
  // Cube start region in the base frame (uniform), yaw uniform in [-yaw, yaw].
  double cube_x_min_m = 0.42, cube_x_max_m = 0.58;
  double cube_y_min_m = -0.02, cube_y_max_m = 0.18;
  double cube_yaw_max_rad = 0.5;
  // Success: cube center inside the goal zone, released, slower than rest_speed for hold time.
  double success_hold_s = 0.5;   // [s]
  double rest_speed_m_s = 0.01;  // [m/s]
  std::string cube_body = "cube", goal_geom = "goal_zone", table_geom = "table";
  // A stand-in for a real arm (tether-twin): how the plant differs from the model the stack
  // plans with. All zero / one: the model itself.
  struct Plant {
    double payload_kg = 0;                 // a weight at the hand the controller does not know (no gravity compensation for it)
    double friction_nm = 0;                // [N m] dry friction on every arm joint (MuJoCo frictionloss)
    double damping_scale = 1;              // arm joint damping x
    double gain_scale = 1;                 // arm position-actuator gain x
    std::vector<double> joint_offset_rad;  // encoder offset per joint: reported = true + offset (empty: none)
  } plant;

  // Reads [follower] keys; relative paths resolve against the config file's folder.
  static FollowerConfig from(Config& cfg, const std::string& base_dir);
  Micros stale_timeout_us() const;
  Micros authority_timeout_us() const { return from_seconds(authority_timeout_s); }
};

class MujocoFollower {
 public:
  // Throws std::runtime_error with a one-line reason (missing files, MJCF errors, names that are
  // not in the model).
  explicit MujocoFollower(const FollowerConfig& config);
  ~MujocoFollower();
  MujocoFollower(const MujocoFollower&) = delete;
  MujocoFollower& operator=(const MujocoFollower&) = delete;

  // Arm to home, gripper open, cube drawn from the start region with this seed; time origin now.
  void reset(int64_t seed, const std::string& episode_id, Micros now_us);
  // Steps physics until sim time reaches now (steps of the physics period).
  void advance_to(Micros now_us);
  // Gate + apply. Returns the verdict; rejected commands change nothing. A position command
  // also needs ACTIVE/DEGRADED authority heard within authority_timeout (else kNoAuthority, and
  // a following arm holds its measured position).
  CommandGate::Verdict apply_command(const joint_command_t& cmd, Micros now_us);
  // The authority's state (TETHER_AUTHORITY) and its lease announcement (TETHER_LEASE): the
  // follower's own check, whatever the servo does. REVOKED holds the measured position at once.
  // stamp_us is the message's own utime (the authority's clock): one older than the authority
  // timeout (a replayed log) is ignored and counted, never taken as permission.
  void on_authority(int8_t state, Micros stamp_us, Micros now_us);
  void on_lease(const std::string& holder, Micros stamp_us, Micros now_us);
  int64_t stale_authority() const { return stale_authority_; }
  // Whether position commands are allowed now (ACTIVE/DEGRADED heard within the timeout).
  bool motion_authorized(Micros now_us) const;

  follower_state_t state(Micros now_us) const;
  task_state_t task(Micros now_us) const;

  int8_t mode() const { return mode_; }
  const std::vector<std::string>& joint_names() const { return joint_names_; }
  const RobotDescription& robot() const { return robot_; }
  const mjModel* model() const { return m_; }
  mjData* data() { return d_; }
  int64_t steps() const { return steps_; }
  int64_t rejected() const { return rejected_; }
  int64_t stale_holds() const { return stale_holds_; }
  // Physics steps on which the control target was slewed (the command was farther than one
  // step's travel at max_speed_factor x the velocity limit), and position commands refused for
  // lack of authority.
  int64_t clamped_steps() const { return clamped_steps_; }
  int64_t refused_no_authority() const { return refused_no_authority_; }
  Micros physics_period_us() const { return dt_us_; }
  // Wall time spent inside mj_step since construction, and how many steps: the physics share of
  // a run (tether-bench-lockstep compares the loop with the physics of the same episodes).
  double mj_step_seconds() const { return mj_step_s_; }
  int64_t mj_steps_total() const { return mj_steps_total_; }
  // Called with the model and the data just before every mj_step (controls and applied forces
  // set): a benchmark records the run's inputs to replay the same physics bare. Empty = none.
  void set_step_observer(std::function<void(const mjModel*, const mjData*)> f) { step_observer_ = std::move(f); }
  std::vector<double> measured_positions() const;

 private:
  void step_once();
  void hold_measured();
  void slew_control();
  void refuse_motion();
  void update_task();
  bool cube_touches(int geom) const;

  FollowerConfig cfg_;
  RobotDescription robot_;
  mjModel* m_ = nullptr;
  mjData* d_ = nullptr;
  Micros dt_us_;
  Micros stale_timeout_us_;
  std::vector<std::string> joint_names_;
  std::vector<int> qpos_adr_, dof_adr_, actuator_;
  std::vector<double> goal_;                      // approved joint target; ctrl slews towards it
  std::vector<double> max_step_, lower_, upper_;  // per physics step [rad]; joint limits
  int gripper_qpos_ = -1, gripper_dof_ = -1, gripper_actuator_ = -1;
  int cube_body_ = -1, cube_qpos_ = -1, goal_geom_ = -1, cube_geom_ = -1;
  std::vector<int> finger_geoms_;
  CommandGate gate_;

  Micros t0_us_ = 0;  // host time at reset
  int64_t steps_ = 0;
  int8_t mode_ = follower_state_t::MODE_IDLE;
  bool measured_hold_latched_ = false;  // MODE_HOLD_MEASURED latched its pose already
  trace_t last_trace_{};
  int64_t rejected_ = 0, stale_holds_ = 0, clamped_steps_ = 0, refused_no_authority_ = 0, stale_authority_ = 0;
  int payload_body_ = -1;
  void apply_plant();
  double offset(size_t joint) const;
  double mj_step_s_ = 0;  // two steady-clock reads a step: about 60 ns of a 15-30 us step
  int64_t mj_steps_total_ = 0;
  std::function<void(const mjModel*, const mjData*)> step_observer_;
  int8_t authority_state_ = 0;  // authority_t::STATE_REVOKED until heard
  Micros authority_rx_ = -1, lease_rx_ = -1;
  std::string lease_holder_;
  double gripper_cmd_ = 1.0;

  // Task
  std::string episode_id_;
  int64_t seed_ = 0;
  bool grasped_ = false, in_goal_ = false, was_lifted_ = false, success_ = false;
  int8_t phase_ = task_state_t::PHASE_RESET;
  Micros rest_since_us_ = -1;
};

}  // namespace tether

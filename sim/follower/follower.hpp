#pragma once
// The MuJoCo follower core: a pick/place scene with one arm, driven by joint commands from the
// current owner, holding by itself when commands go stale, and judging the task. Time is passed
// in (host microseconds); physics advances in fixed steps to the time it is given, so the same
// seed and command stream give a bitwise-identical state stream. No LCM, no threads, no clock.
#include <mujoco/mujoco.h>

#include <memory>
#include <string>
#include <vector>

#include <tether/follower_state_t.hpp>
#include <tether/task_state_t.hpp>

#include "common/config.hpp"
#include "sim/follower/command_gate.hpp"

namespace tether {

// Parameters, with defaults and units (README "tether-follower-sim" lists them).
struct FollowerConfig {
  std::string robot_config;              // sim/models/<robot>/<robot>.toml
  std::string scene;                     // MJCF scene that includes the robot
  double physics_rate_hz = 1000;         // [Hz] MuJoCo steps (timestep = 1 / rate)
  double command_rate_hz = 500;          // [Hz] nominal command rate (sets the stale default)
  double stale_timeout_s = 0;            // [s] 0 = 3 command periods
  bool gravity_compensation = true;      // arm joints get qfrc_bias, as a real arm's controller does
  // Cube start region in the base frame (uniform), yaw uniform in [-yaw, yaw].
  double cube_x_min_m = 0.42, cube_x_max_m = 0.58;
  double cube_y_min_m = -0.02, cube_y_max_m = 0.18;
  double cube_yaw_max_rad = 0.5;
  // Success: cube center inside the goal zone, released, slower than rest_speed for hold time.
  double success_hold_s = 0.5;           // [s]
  double rest_speed_m_s = 0.01;          // [m/s]
  std::string cube_body = "cube", goal_geom = "goal_zone", table_geom = "table";
  std::vector<std::string> finger_geoms = {"finger_left_geom", "finger_right_geom"};

  // Reads [follower] keys; relative paths resolve against the config file's folder.
  static FollowerConfig from(Config& cfg, const std::string& base_dir);
  Micros stale_timeout_us() const;
};

struct RobotDescription {
  std::string name, urdf, mjcf, base_link, tip_link, gripper_joint, gripper_actuator;
  double gripper_travel_m = 0.04;
  std::vector<double> home;
  static RobotDescription load(const std::string& toml_path);  // paths made absolute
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
  // Gate + apply. Returns the verdict; rejected commands change nothing.
  CommandGate::Verdict apply_command(const joint_command_t& cmd, Micros now_us);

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
  Micros physics_period_us() const { return dt_us_; }
  std::vector<double> measured_positions() const;

 private:
  void step_once();
  void hold_measured();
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
  int gripper_qpos_ = -1, gripper_dof_ = -1, gripper_actuator_ = -1;
  int cube_body_ = -1, cube_qpos_ = -1, goal_geom_ = -1, cube_geom_ = -1;
  std::vector<int> finger_geoms_;
  CommandGate gate_;

  Micros t0_us_ = 0;       // host time at reset
  int64_t steps_ = 0;
  int8_t mode_ = follower_state_t::MODE_IDLE;
  bool measured_hold_latched_ = false;  // MODE_HOLD_MEASURED latched its pose already
  trace_t last_trace_{};
  int64_t rejected_ = 0, stale_holds_ = 0;
  double gripper_cmd_ = 1.0;

  // Task
  std::string episode_id_;
  int64_t seed_ = 0;
  bool grasped_ = false, in_goal_ = false, was_lifted_ = false, success_ = false;
  int8_t phase_ = task_state_t::PHASE_RESET;
  Micros rest_since_us_ = -1;
};

}  // namespace tether

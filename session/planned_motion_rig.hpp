#pragma once
// Planned motion through the whole loop in lockstep, and the judge of what was executed: the
// session (authority, servo, MuJoCo follower) plus tether-planner's node and a deadman operator
// (and the mapper when asked), in a scene of choice (the pillar scene by default). Shared by
// tests/planner/test_planned_motion.cpp and tether-bench-planner, which judge the executed motion
// the same way: MuJoCo's own contacts, and the commanded positions against the limits.
#include <functional>
#include <memory>
#include <string>

#include "services/planner/planner_node.hpp"
#include "session/deadman_operator.hpp"
#include "session/lockstep_session.hpp"

namespace tether {

struct PlannedMotionRig {
  struct Options {
    std::string robot = "arm7";
    std::string scene;  // "" = the robot's planner_scene (the shipped arms: sim/scenes/pick_place_<robot>_pillar.xml)
    bool with_mapper = false;
    PlannerConfig planner;
    Config* overrides = nullptr;  // [sections] on top of the shipped session defaults
  };
  explicit PlannedMotionRig(Options options);
  ~PlannedMotionRig();

  // Runs in 2 ms steps, judging contacts after each, until pred holds or the time is up.
  bool run(double seconds, const std::function<bool()>& pred = {});
  // Waits for the last request to be taken (a new plan id), then for the state.
  bool run_until_state(int8_t state, double seconds);
  // The progress of the plan asked for last (0 until the planner has taken the request).
  double progress_of_new_plan() const;
  // The plan asked for last has ended (succeeded, failed or aborted).
  bool new_plan_finished() const;
  void request_joints(const Eigen::VectorXd& q, const std::string& label);
  void request_home();

  const Planner& core() const { return planner->core(); }
  const MotionPlanner& motion() const { return planner->motion(); }
  MujocoFollower& follower() { return session->follower().core(); }
  Eigen::VectorXd measured();
  Eigen::VectorXd home() const;

  // The executed motion's judge. Contacts: robot geoms touching anything that is not the robot
  // (MuJoCo's contacts with negative distance), looked at every 2 ms of simulated time.
  int contacts = 0;
  std::string first_contact;
  // The motion commands seen since the last reset_judge(), read every 10 ms (linearly between the
  // commands around each instant) and differenced: the peak joint velocity as a fraction of the
  // URDF limit times the servo's velocity_scale, and the peak joint acceleration [rad/s^2].
  struct CommandPeaks {
    double velocity_ratio = 0, acceleration = 0;
    int64_t motion_commands = 0;
    int32_t limiting_at_peak = 0;  // the servo's limit bits on the command at the acceleration peak
    Micros peak_at_us = 0;
    double target_acceleration = 0;  // the planner's joint targets read the same way (what the servo was asked)
  };
  CommandPeaks command_peaks() const;
  void reset_judge();

  SessionOptions options;
  DeadmanOperator op;
  std::unique_ptr<MapperNode> mapper;
  std::unique_ptr<PlannerNode> planner;
  std::unique_ptr<LockstepSession> session;

 private:
  void count_contacts();
  struct Recorder;
  std::unique_ptr<Recorder> commands_;
  int64_t plans_before_ = 0;
};

}  // namespace tether

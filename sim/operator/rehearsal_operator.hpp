#pragma once
// A person doing the calibration rehearsal with a tracked controller, as the prompts of
// tether-calibrate ask: at the calibration mark, each step of the plan physically (the base
// direction the prompt names), hold still, pull the trigger to capture, back to neutral. It
// repeats the plan `runs` times, pressing RECENTER in between, then waits at neutral. When a new
// rehearsal record appears on TETHER_CALIBRATION it runs the dynamic step test under the
// authority: ACK, engage the clutch, step-like moves along each device axis, let go.
// The device frame is the scripted operator's stance (OperatorConfig::base_from_device); the
// readings can carry one of the classic convention mistakes (sim/operator/device_conventions).
// Pure: time passed in.
#include <Eigen/Geometry>
#include <string>
#include <vector>

#include <tether/all_types.hpp>

#include "common/clock.hpp"
#include "tools/calibrate/rehearsal_plan.hpp"

namespace tether {

struct RehearsalOperatorConfig {
  Eigen::Isometry3d base_from_device = Eigen::Isometry3d::Identity();  // the truth (where the person stands)
  RehearsalPlan plan;
  std::string device_id = "scripted_vr_right";
  std::string convention = "correct";    // a device_conventions name
  double move_s = 0.8;                   // [s] min-jerk move between poses
  double hold_s = 0.9;                   // [s] still before the trigger is pulled
  double position_noise_m = 0.0003;      // [m] tracker noise per sample (std)
  double orientation_noise_rad = 0.001;  // [rad] tracker noise per sample (std)
  int runs = 2;                          // rehearsals per start, RECENTER between; 0 = only the step
                                         // test, against the first rehearsal record heard (verify)
  // What RECENTER does to the tracking frame (VR runtimes re-origin it): yaw [rad] and shift [m]
  // of the device frame. 0 = a stable frame.
  double recenter_yaw_rad = 0, recenter_shift_m = 0;
  double step_m = 0.04;       // [m] dynamic step test: each step along a device axis
  double step_move_s = 0.12;  // [s] how fast a step is made (step-like)
  double step_hold_s = 0.8;   // [s]
  uint64_t seed = 1;
};

class RehearsalOperator {
 public:
  enum class Phase { kRehearse, kRecenter, kWait, kArm, kStepTest, kDone };
  explicit RehearsalOperator(RehearsalOperatorConfig config, Micros now_us = 0);

  void observe_authority(const authority_t& a, Micros now_us);
  void observe_calibration(const calibration_t& c, Micros now_us);
  device_sample_t sample(Micros now_us);
  std::vector<operator_event_t> take_events();

  Phase phase() const { return phase_; }
  int run() const { return run_; }
  // The truth in use now (after any recenter shifts).
  const Eigen::Isometry3d& base_from_device() const { return base_from_device_; }

 private:
  struct Pose {
    Eigen::Vector3d p;
    Eigen::Matrix3d R;
  };
  Pose step_pose(size_t step) const;  // the grip in the base frame
  Pose step_test_pose(size_t k) const;
  void start_move(const Pose& to, double move_s, Micros now);
  Pose current(Micros now) const;
  double normal();

  RehearsalOperatorConfig cfg_;
  Eigen::Isometry3d base_from_device_;
  Phase phase_ = Phase::kRehearse;
  size_t step_ = 0, test_step_ = 0;
  int run_ = 0;
  Pose from_{}, to_{};
  Micros move_start_ = 0, move_end_ = 0, phase_since_ = 0, last_ack_ = -1;
  double move_s_ = 0;
  bool captured_ = false;
  Micros started_us_ = 0;
  int64_t tested_epoch_ = -1;
  bool test_pending_ = false;
  authority_t authority_{};
  uint64_t rng_;
  int64_t seq_ = 0, event_seq_ = 0;
  std::vector<operator_event_t> events_;
};

}  // namespace tether

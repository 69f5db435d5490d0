#pragma once
// The dynamic step test, after a calibration: the operator makes step-like moves along each
// device axis with the clutch engaged. Per step: does the mapped target move along the base
// direction the new record says (the known-axis test), and how long do the target and the
// follower's TCP take to get half- and nine-tenths of the way (from the device sample that
// started the step). Stage ages and jitter come from tether-latency's analyzer on the recorded
// step-test log. Pure: messages in.
#include <Eigen/Geometry>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include <tether/all_types.hpp>

#include "common/clock.hpp"

namespace tether {

struct StepTestStep {
  std::string axis;                                      // "+x", "-y" (device, dominant)
  Eigen::Vector3d device_m = Eigen::Vector3d::Zero();    // device frame, as read
  Eigen::Vector3d expected_m = Eigen::Vector3d::Zero();  // base: record rotation x device step x scale
  Eigen::Vector3d target_m = Eigen::Vector3d::Zero();    // base: what the mapped target did
  double angle_error_deg = 0, magnitude_ratio = 0;
  double target_50_ms = -1, target_90_ms = -1, state_50_ms = -1, state_90_ms = -1;  // -1: never got there
  // Progress along the expected direction (0 = start, 1 = the expected step) against time since
  // the step began [ms], for the step-response plot (not in the JSON).
  std::vector<double> target_t_ms, target_progress, state_t_ms, state_progress;
};

struct StepTestResult {
  std::vector<StepTestStep> steps;
  int64_t epoch_seen = -1;     // calibration_epoch on the targets during the test
  bool known_axis_ok = false;  // every step within the tolerances below
  double max_angle_error_deg = 0;
  nlohmann::json latency;  // tether-latency's JSON report of the step-test log
  nlohmann::json to_json() const;
  std::string to_text() const;
};

class StepTestAnalyzer {
 public:
  static constexpr double kMaxAngleErrorDeg = 2.0;
  static constexpr double kMagnitudeTolerance = 0.15;  // |target| / |expected| within 1 -+ this
  StepTestAnalyzer(Eigen::Matrix3d base_R_device, bool xyzw, bool left_handed, int64_t epoch)
      : R_(std::move(base_R_device)), xyzw_(xyzw), left_(left_handed), epoch_(epoch) {}
  void on_device(const device_sample_t& s);
  void on_target(const target_t& t);
  void on_state(const follower_state_t& s);
  // Engaged, then released after at least one step: the operator is done.
  bool finished() const { return released_after_steps_; }
  StepTestResult result() const;

 private:
  struct Timed {
    Micros t;
    Eigen::Vector3d p;
  };
  struct Segment {
    Micros onset;
    Eigen::Vector3d from, to;  // the means of the holds before and after
    bool closed;
  };
  Eigen::Matrix3d R_;
  bool xyzw_, left_;
  int64_t epoch_;
  std::vector<Timed> targets_, states_;
  std::vector<Segment> segments_;
  double scale_ = 1;
  int64_t epoch_seen_ = -1;
  // Step detection on the device stream, while engaged.
  bool engaged_ = false, moving_ = false, released_after_steps_ = false;
  Eigen::Vector3d anchor_ = Eigen::Vector3d::Zero();
  Eigen::Vector3d ref_ = Eigen::Vector3d::Zero();  // stillness reference while moving
  Eigen::Vector3d hold_sum_ = Eigen::Vector3d::Zero();
  int hold_n_ = 0;
  Micros still_since_ = 0, last_t_ = 0;
};

}  // namespace tether

#pragma once
// From captures to a device->base transform, or to a named mistake. Per run: the classic
// convention mistakes are checked first (units, axis swaps and sign flips, a left-handed frame,
// degrees as radians, the quaternion order, a tool frame that only looks right in one pose); only
// a run without any is fitted, with Eigen's Umeyama (rotation and translation, no scale), and its
// residuals are checked per step. Runs are then compared (after recenter, after a device restart)
// and pooled. A result with any mistake must not be written as a record.
#include <Eigen/Geometry>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "tools/calibrate/rehearsal.hpp"

namespace tether {

struct FitTolerances {
  double residual_max_m = 0.005;        // [m] a capture this far from its reference after the fit
  double rotation_error_max_deg = 3.0;  // [deg] rotation step: axis or angle off the prompt
  double pivot_max_m = 0.006;           // [m] grip point motion during a pure rotation
  double scale_tolerance = 0.10;        // [-] translation length off the prompt (fraction)
  double axis_cone_deg = 35.0;          // [deg] a step further than this from every device axis is a mount mismatch
  double repeat_position_m = 0.002;     // [m] repeats must agree at the mark
  double repeat_rotation_deg = 0.25;    // [deg]
};

struct CalibrationMistake {
  std::string code;  // units_cm_as_m, swapped_axes, sign_flip, left_handed, degrees_as_radians, xyzw_as_wxyz, ...
  std::string text;  // one line: what was measured and what to fix
};

struct StepEvidence {
  std::string step;
  Eigen::Vector3d device_motion = Eigen::Vector3d::Zero();  // vs the run's previous neutral: [m] or rotation vector [rad]
  double residual_m = 0;                                    // after the fit: |T p - reference|
  double rotation_error_deg = 0;  // rotation steps: the fitted base axis and the angle against the prompt
  double pivot_motion_m = 0;      // rotation steps: grip point motion
};

struct RunFit {
  std::string run;
  std::vector<CalibrationMistake> mistakes;
  bool fitted = false;
  Eigen::Isometry3d base_from_device = Eigen::Isometry3d::Identity();
  std::vector<StepEvidence> steps;
  Eigen::Matrix3Xd device_points, base_points;  // the pairs the fit used
  double residual_rms_m = 0, residual_max_m = 0, rotation_error_max_deg = 0, from_nominal_deg = 0;
  int samples = 0;
};

struct CalibrationResult {
  bool ok = false;
  std::vector<CalibrationMistake> mistakes;                            // every run's, and the repeat comparison's
  Eigen::Isometry3d base_from_device = Eigen::Isometry3d::Identity();  // pooled over the runs
  std::vector<RunFit> runs;
  nlohmann::json repeats = nlohmann::json::array();  // each run against the first
  double residual_rms_m = 0, residual_max_m = 0;
  int samples = 0;

  nlohmann::json to_json() const;
  std::string to_text() const;  // the report: per-step table, mistakes, repeats
};

RunFit fit_run(const RehearsalPlan& plan, const RehearsalRun& run, bool xyzw, bool left_handed, const FitTolerances& tol = {});
CalibrationResult combine_runs(const RehearsalPlan& plan, std::vector<RunFit> runs, const FitTolerances& tol = {});
// Both in one: every complete run of the core.
CalibrationResult fit_rehearsal(const RehearsalCore& core, const FitTolerances& tol = {});

}  // namespace tether

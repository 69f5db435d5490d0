#pragma once
// The calibration rehearsal: a fixed sequence of separated motions of the operator's device,
// each starting from and returning to a neutral pose at the rig's calibration mark. Translations
// along, and rotations about, each device axis in both directions. Before each step the operator
// is told which way that is in the robot base, by the rig's nominal mount (its drawing); the
// operator moves that way physically, holds still and pulls the trigger to capture. The base-frame
// reference of each capture is therefore the mark moved by the step the operator was asked for:
// that is what the fit pairs with what the device measured.
#include <Eigen/Geometry>
#include <string>
#include <vector>

#include "common/config.hpp"

namespace tether {

struct RehearsalStep {
  enum class Kind { kNeutral, kTranslate, kRotate };
  Kind kind = Kind::kNeutral;
  int axis = 0;       // device axis by the nominal mount: 0 x, 1 y, 2 z
  double amount = 0;  // [m] or [rad], signed
  std::string name;   // "neutral", "translate +x 0.10 m", "rotate -z 30 deg"
};

struct RehearsalPlan {
  double translation_m = 0.10;   // [m] each translation step
  double rotation_rad = 0.5236;  // [rad] each rotation step (30 deg)
  // The calibration mark: where the neutral pose holds the device's grip point [m, base frame].
  Eigen::Vector3d mark_in_base{0.45, 0.0, 0.25};
  // The rig's nominal mount (mount drawing): the device frame's axes in the base frame. Only
  // used to tell the operator which way to move and to name mistakes; the fit measures the truth.
  Eigen::Matrix3d nominal_base_R_device = Eigen::Matrix3d::Identity();
  std::string mount_revision = "nominal";
  std::vector<RehearsalStep> steps;  // neutral, step, neutral, step, ... neutral

  // Neutral, then +x -x +y -y +z -z translations and rotations, each followed by neutral.
  static RehearsalPlan standard(double translation_m, double rotation_rad);
  // [calibration] translation_m, rotation_deg, mark_m, nominal.orientation_wxyz, mount_revision.
  static RehearsalPlan from(Config& cfg);

  // The step's motion in the base frame by the nominal mount: the direction (translation) or
  // axis (rotation), times the signed amount.
  Eigen::Vector3d expected_base_motion(const RehearsalStep& s) const;
  // Where the grip point is at this step in the base frame (the mark, or the mark moved).
  Eigen::Vector3d reference_in_base(const RehearsalStep& s) const;
  // "translate +x 0.10 m: move the device 0.10 m toward base +Y (left)" and the like.
  std::string prompt(const RehearsalStep& s) const;
};

// "+X (forward)", "-Y (right)", "+Z (up)" for the dominant axis of a base-frame vector, with
// the angle off it when more than 5 degrees.
std::string base_direction_words(const Eigen::Vector3d& v);
// "+x", "-z" ... for the dominant axis of a device-frame vector.
std::string device_axis_words(const Eigen::Vector3d& v);

}  // namespace tether

#pragma once
// Hand retargeting in task space (the core of tether-retarget; no I/O, no clock).
//
// Per frame, NLopt's SLSQP minimizes over the hand's independent joints
//     w_tip   * sum |tip_f - target_f|^2                        fingertip positions
//   + w_pinch * sum c_f |(tip_f - tip_thumb) - target vector|^2 thumb-to-finger vectors
//   + w_aperture * (aperture - target)^2                        grasp aperture
//   + w_smooth * |v - v_last|^2                                 temporal smoothness
// with c_f ramping (smoothstep) from 1 to 1 + pinch_close_gain as the human's pinch closes (DexPilot's
// observation: a near pinch matters more than an open hand's shape; an open hand is matched
// by its fingertips, so a thumb the robot cannot place does not drag the fingers after it), subject to the joint
// limits (mimic couplings folded into the bounds) and one inequality per pair of parts (palm,
// fingers): the nearest checked link pair's FCL distance >= collision_margin_m, with analytic gradients from the nearest points.
// It is warm-started from the last solution, and each joint moves at most max_step_rad per frame (a solve cannot jump to another
// basin, such as the far side of a finger). A result that still penetrates (SLSQP can stop early) is not published: the last
// solution is kept and counted.
//
// Holding: an occluded finger's joints stay where they are (its variables are not optimized),
// and its features drop out of the cost; without a palm nothing is solved.
//
// JointCopyRetargeter is the naive baseline: human joint angles (estimated from keypoints, or a
// glove's) copied onto the robot's joints of the same name, optionally clamped.
#include <Eigen/Core>
#include <memory>
#include <vector>

#include "common/config.hpp"
#include "common/hand/hand_model.hpp"
#include "common/hand/human_hand.hpp"
#include "services/retarget/hand_features.hpp"

namespace nlopt {
class opt;
}

namespace tether {

struct RetargetConfig {
  double w_tip = 1.0;                    // fingertip position (costs are in cm^2)
  double w_pinch = 0.1;                  // thumb-to-finger vectors of an open hand
  double pinch_close_m = 0.05;           // [m] robot-scale pinch distance under which c_f ramps up
  double pinch_close_gain = 100.0;       // c_f = 1 + gain at a closed pinch (w_pinch * c_f = 10)
  double w_aperture = 0.5;               // grasp aperture
  double w_smooth = 50.0;                // per rad^2 of change from the last solution (1 rad costs as 1 cm of tip error at w 1)
  double collision_margin_m = 0.001;     // [m] every checked pair stays this far apart
  double collision_activation_m = 0.02;  // [m] pairs farther apart than this get no FCL call
  int max_evaluations = 60;              // SLSQP evaluations per frame
  double xtol_rad = 1e-4;                // [rad] SLSQP stops when no variable moves more than this
  double max_step_rad = 0.08;            // [rad] per joint and frame (7 rad/s at 90 Hz): no jump to another basin
  static RetargetConfig from(Config& cfg);  // [retarget] keys of the same names
};

struct RetargetResult {
  Eigen::VectorXd variables;  // independent joints
  Eigen::VectorXd joints;     // every joint (mimics applied), within limits
  int evaluations = 0;
  int status = 0;          // NLopt's result code (negative: failure)
  bool kept_last = false;  // the solve was rejected (penetration, non-finite) and the last one kept
  double min_self_distance_m = 0;
};

class Retargeter {
 public:
  Retargeter(const HandModel& hand, RetargetConfig config);
  ~Retargeter();
  // held_fingers: robot finger indices whose joints must not move (occluded).
  RetargetResult solve(const HandTargets& targets, const std::vector<bool>& held_fingers);
  // The warm start / held configuration (variables). Starts at the hand's rest (zeros clamped).
  const Eigen::VectorXd& last() const { return last_; }
  const RetargetConfig& config() const { return cfg_; }
  int rejected() const { return rejected_; }

  // The objective and its gradient (over all variables) at v, exposed for tests.
  double objective(const Eigen::VectorXd& v, const HandTargets& t, Eigen::VectorXd* gradient) const {
    return objective(v, hand_.kinematics(v, true), t, gradient);
  }
  double objective(const Eigen::VectorXd& v, const HandModel::Kinematics& k, const HandTargets& t,
                   Eigen::VectorXd* gradient) const;
  struct Problem;  // NLopt's view of one solve (retargeter.cpp)

 private:
  const HandModel& hand_;
  RetargetConfig cfg_;
  Eigen::VectorXd last_;
  Eigen::Vector3d palm_centre_;  // the aperture's reference
  int rejected_ = 0;
  std::vector<int> cached_free_;
  std::unique_ptr<nlopt::opt> opt_;
  std::unique_ptr<Problem> problem_;
};

// Joint copy: the human's angles onto the robot joints named <finger>_<joint>; a coupled joint
// follows its leader (the robot cannot copy the human's DIP). clamp=false leaves limits broken.
Eigen::VectorXd joint_copy(const HandModel& hand, const HumanHandAngles& human, bool clamp);

}  // namespace tether

#pragma once
// Planned global motion, the pure part: a collision-free joint-space path from a start to a goal
// posture with OMPL (RRTConnect by default, then OMPL's shortcutting), checked with the project's
// own robot model and collision checker (the servo's FCL pairs and scene obstacles) at a
// clearance, and timed under the joint velocity and acceleration limits (trajectory.hpp).
//
// Motion between two checked postures is certified, not sampled: every checked pair's distance
// can change by at most sum_j |dq_j| w_pair_j, where w_pair_j bounds how far joint j can move a
// point of the pair's shapes per radian (from the chain's fixed joint-to-joint offsets, so it
// holds in every configuration). From a posture whose pairs are d_p apart, the next check is as
// far along the segment as keeps every pair above clearance - certify_tolerance_m; so a planned
// path keeps at least that clearance everywhere, not only at its samples.
// Deterministic for a seed in one process: OMPL's generator is seeded once (RNG::setSeed), the
// simplifier runs a fixed number of rounds; only a search that hits its time budget is not.
#include <Eigen/Dense>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "common/config.hpp"
#include "common/robot/collision_checker.hpp"
#include "common/robot/robot_model.hpp"
#include "services/planner/trajectory.hpp"

namespace tether {

struct MotionPlannerConfig {
  double scene_clearance_m = 0.03;       // [m] the path keeps this from scene obstacles (servo stops at 0.02)
  double self_clearance_m = 0.015;       // [m] and this between the arm's own links (servo stops at 0.01)
  double certify_tolerance_m = 0.003;    // [m] between checked postures the clearance is certified to clearance - this
  double time_budget_s = 1.0;            // [s] wall time for the search (the whole plan: search + shortcutting + timing)
  std::string algorithm = "rrtconnect";  // rrtconnect | rrt | bitrrt (OMPL planners; tether-bench-planner compares)
  double range_rad = 0;                  // [rad] the tree's step (0 = OMPL's default, a fifth of the space's extent)
  int simplify_rounds = 6;               // shortcutting rounds at most (each: reduceVertices, shortcutPath, collapse)
  double velocity_scale = 0.3;           // [-] fraction of the URDF velocity limits the trajectory uses
  double acceleration_rad_s2 = 2.0;      // [rad/s^2] per joint
  int ik_attempts = 40;                  // pose goals: random restarts of KDL's Newton-Raphson solver
  double ik_tolerance_m = 1e-4;          // [m] a pose goal's IK solution is this close (and 1e-3 rad)
  uint32_t seed = 1;                     // OMPL's generator (once per process) and the IK restarts

  static MotionPlannerConfig from(Config& cfg);
};

struct PlanOutcome {
  enum class Failure { kNone, kStartInCollision, kGoalInCollision, kGoalOutsideLimits, kNoIk, kNoPath, kBadRequest };
  Failure failure = Failure::kNone;
  std::string reason;                      // one line when failed
  std::vector<Eigen::VectorXd> waypoints;  // start .. goal, simplified
  std::optional<Trajectory> trajectory;
  double planning_time_s = 0;      // [s] wall
  double path_length_rad = 0;      // sum of segment norms
  double straight_length_rad = 0;  // |goal - start|
  double min_clearance_m = 0;      // certified lower bound over the path
  double start_clearance_m = 0;    // the start's nearest pair (the path is allowed to leave a closer start)
  int checks = 0;                  // collision queries made
  bool ok() const { return failure == Failure::kNone; }
};

class MotionPlanner {
 public:
  MotionPlanner(const RobotModel& model, const CollisionChecker& collision, MotionPlannerConfig config);
  ~MotionPlanner();

  PlanOutcome plan(const Eigen::VectorXd& start, const Eigen::VectorXd& goal) const;
  // A pose goal: IK (KDL Newton-Raphson within the joint limits; collision-free; the nearest to the
  // start of several restarts), then plan.
  PlanOutcome plan_to_pose(const Eigen::VectorXd& start, const Eigen::Isometry3d& tcp_goal) const;
  std::optional<Eigen::VectorXd> solve_ik(const Eigen::VectorXd& seed, const Eigen::Isometry3d& tcp_goal,
                                          std::string* why = nullptr) const;

  // Whether every checked pair keeps its clearance at q (and q is within the joint limits). With
  // why: the nearest offending pair and its distance.
  bool valid(const Eigen::VectorXd& q, std::string* why = nullptr) const;
  // The certified walk from a to b: true when the whole segment keeps clearance - tolerance.
  // min_clearance receives the certified lower bound over the segment.
  bool segment_valid(const Eigen::VectorXd& a, const Eigen::VectorXd& b, double* min_clearance = nullptr,
                     int* checks = nullptr) const;
  // Per pair and joint: how far one radian of the joint can move the pair's shapes apart or together.
  const std::vector<Eigen::VectorXd>& pair_motion_bounds() const { return pair_weights_; }
  const MotionPlannerConfig& config() const { return cfg_; }
  const RobotModel& model() const { return model_; }
  const CollisionChecker& collision() const { return collision_; }

 private:
  const RobotModel& model_;
  const CollisionChecker& collision_;
  MotionPlannerConfig cfg_;
  std::vector<Eigen::VectorXd> pair_weights_;
  std::vector<double> clearances_;  // per pair: scene or self clearance
  double query_band_m_ = 0;
};

const char* plan_failure_name(PlanOutcome::Failure f);

}  // namespace tether

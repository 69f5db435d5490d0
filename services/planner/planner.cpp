#include "services/planner/planner.hpp"

#include <algorithm>
#include <cmath>
#include <sstream>

#include "common/frames.hpp"

namespace tether {

PlannerConfig PlannerConfig::from(Config& cfg) {
  PlannerConfig c;
  c.motion = MotionPlannerConfig::from(cfg);
  c.rate_hz = cfg.get_double({"planner.rate_hz", "Hz", "joint targets while a plan executes or is paused"}, c.rate_hz, 10, 2000);
  c.status_rate_hz =
      cfg.get_double({"planner.status_rate_hz", "Hz", "`TETHER_PLAN` status (and on every change)"}, c.status_rate_hz, 1, 100);
  c.state_max_age_s = cfg.get_double({"planner.state_max_age_s", "s", "a plan starts from a measured state at most this old"},
                                     c.state_max_age_s, 0.001, 10);
  c.track_bound_rad = cfg.get_double(
      {"planner.track_bound_rad", "rad",
       "the trajectory's clock slows as its target gets ahead of the measured posture (from half this) and stops at this"},
      c.track_bound_rad, 0.001, 3);
  c.vertex_tolerance_rad =
      cfg.get_double({"planner.vertex_tolerance_rad", "rad",
                      "at every vertex of the path the arm comes this close before the next segment starts (no corner is cut)"},
                     c.vertex_tolerance_rad, 1e-4, 1);
  c.goal_tolerance_rad = cfg.get_double({"planner.goal_tolerance_rad", "rad", "success: every joint this close to the goal"},
                                        c.goal_tolerance_rad, 1e-5, 1);
  c.resume_ramp_s = cfg.get_double(
      {"planner.resume_ramp_s", "s", "after every start and resume the trajectory clock's rate ramps from 0 to 1 over this"},
      c.resume_ramp_s, 0, 10);
  c.stall_timeout_s = cfg.get_double(
      {"planner.stall_timeout_s", "s", "authorized, but the arm does not follow for this long: FAILED (`tracking`)"},
      c.stall_timeout_s, 0.1, 600);
  c.authority_timeout_s =
      cfg.get_double({"planner.authority_timeout_s", "s", "no `TETHER_AUTHORITY` this long counts as REVOKED (aborts)"},
                     c.authority_timeout_s, 0.001, 10);
  return c;
}

namespace {
int8_t failure_code(PlanOutcome::Failure f) {
  switch (f) {
    case PlanOutcome::Failure::kNone:
      return plan_status_t::FAILURE_NONE;
    case PlanOutcome::Failure::kStartInCollision:
      return plan_status_t::FAILURE_START_IN_COLLISION;
    case PlanOutcome::Failure::kGoalInCollision:
      return plan_status_t::FAILURE_GOAL_IN_COLLISION;
    case PlanOutcome::Failure::kGoalOutsideLimits:
      return plan_status_t::FAILURE_GOAL_OUTSIDE_LIMITS;
    case PlanOutcome::Failure::kNoIk:
      return plan_status_t::FAILURE_NO_IK;
    case PlanOutcome::Failure::kNoPath:
      return plan_status_t::FAILURE_NO_PATH;
    case PlanOutcome::Failure::kBadRequest:
      return plan_status_t::FAILURE_BAD_REQUEST;
  }
  return plan_status_t::FAILURE_BAD_REQUEST;
}
}  // namespace

Planner::Planner(const MotionPlanner& motion, PlannerConfig config, std::vector<double> home)
    : motion_(motion), cfg_(std::move(config)), joint_names_(motion.model().joint_names()), n_(motion.model().num_joints()) {
  if (static_cast<int>(home.size()) != n_)
    throw std::runtime_error("planner: the robot's home posture has " + std::to_string(home.size()) + " joints, the chain " +
                             std::to_string(n_));
  home_ = Eigen::Map<const Eigen::VectorXd>(home.data(), n_);
  q_meas_ = Eigen::VectorXd::Zero(n_);
  target_.trace.device_seq = -1;  // no device sample behind it: the planner is the leader
  target_.num_joints = static_cast<int16_t>(n_);
  target_.joint_names = joint_names_;
  target_.position.assign(static_cast<size_t>(n_), 0.0);
  target_.engaged = true;
  target_.gate = joint_target_t::GATE_TRACKING;
}

void Planner::on_state(const follower_state_t& s, Micros now) {
  if (s.joint_names != joint_names_ || static_cast<int>(s.position.size()) != n_) return;  // not our robot
  for (int i = 0; i < n_; ++i) q_meas_[i] = s.position[static_cast<size_t>(i)];
  gripper_meas_ = s.gripper_opening;
  state_rx_ = now;
  state_stamp_ = s.trace.utime_state;
  have_state_ = true;
}

void Planner::on_authority(const authority_t& a, Micros now) {
  if (!stamp_fresh(a.utime, now, from_seconds(cfg_.authority_timeout_s))) return;  // a replayed verdict is not permission
  authority_ = a;
  authority_rx_ = now;
}

bool Planner::authorized(Micros now) const {
  return authority_rx_ >= 0 && now - authority_rx_ <= from_seconds(cfg_.authority_timeout_s) &&
         (authority_.state == authority_t::STATE_ACTIVE || authority_.state == authority_t::STATE_DEGRADED);
}

void Planner::finish(int8_t state, int8_t failure, std::string reason) {
  if (state != plan_status_t::STATE_SUCCEEDED) last_goal_.reset();  // a new plan, a failure or an abort: measured
  state_ = state;
  failure_ = failure;
  reason_ = std::move(reason);
  changed_ = true;
}

Eigen::VectorXd Planner::goal_of(const plan_request_t& r, std::string* why) const {
  if (r.kind == plan_request_t::KIND_HOME) return home_;
  Eigen::VectorXd goal = Eigen::VectorXd::Constant(n_, std::numeric_limits<double>::quiet_NaN());
  if (r.num_joints != static_cast<int>(r.joint_names.size()) || r.num_joints != static_cast<int>(r.position.size())) {
    *why = "the joint goal's arrays disagree with num_joints";
    return goal;
  }
  for (int i = 0; i < n_; ++i)
    for (int k = 0; k < r.num_joints; ++k)
      if (r.joint_names[static_cast<size_t>(k)] == joint_names_[static_cast<size_t>(i)])
        goal[i] = r.position[static_cast<size_t>(k)];
  for (int i = 0; i < n_; ++i)
    if (!std::isfinite(goal[i])) {
      *why = "the joint goal gives no finite position for " + joint_names_[static_cast<size_t>(i)];
      return goal;
    }
  return goal;
}

// Where a plan starts: the measured posture; or, right after a plan that reached its goal, that
// goal when the arm is there within the goal tolerance (it is the servo's last target: starting
// from the measured posture instead would step the target back by the arm's last millirad).
Eigen::VectorXd Planner::start_posture() const {
  if (last_goal_ && (*last_goal_ - q_meas_).cwiseAbs().maxCoeff() <= cfg_.goal_tolerance_rad) return *last_goal_;
  return q_meas_;
}

std::string Planner::on_request(const plan_request_t& r, Micros now) {
  if (r.kind == plan_request_t::KIND_CANCEL) {
    if (leading()) finish(plan_status_t::STATE_ABORTED, plan_status_t::FAILURE_CANCELLED, "cancelled by " + r.source);
    return "";
  }
  if (leading()) return "a plan is executing (cancel it first)";  // one plan at a time
  ++plan_id_;
  request_seq_ = r.seq;
  label_ = r.label.empty() ? (r.kind == plan_request_t::KIND_HOME ? "home" : "goal") : r.label;
  plan_ = PlanOutcome{};
  tau_ = 0;
  state_ = plan_status_t::STATE_PLANNING;
  changed_ = true;
  if (!have_state_ || now - state_rx_ > from_seconds(cfg_.state_max_age_s) ||
      !stamp_fresh(state_stamp_, now, from_seconds(cfg_.state_max_age_s))) {
    finish(plan_status_t::STATE_FAILED, plan_status_t::FAILURE_NO_STATE,
           "no follower state within " + std::to_string(static_cast<int>(cfg_.state_max_age_s * 1000)) +
               " ms: nothing to plan from");
    return "";
  }
  if (authority_rx_ < 0 || now - authority_rx_ > from_seconds(cfg_.authority_timeout_s) ||
      authority_.state == authority_t::STATE_REVOKED) {
    finish(plan_status_t::STATE_FAILED, plan_status_t::FAILURE_REVOKED,
           "motion authority is REVOKED: acknowledge, hold the clutch, then ask again");
    return "";
  }
  if (r.kind == plan_request_t::KIND_POSE) {
    const auto& o = r.tcp_goal.orientation;
    const double norm = std::sqrt(o[0] * o[0] + o[1] * o[1] + o[2] * o[2] + o[3] * o[3]);
    const auto& p = r.tcp_goal.position;
    if (!std::isfinite(norm) || std::abs(norm - 1.0) > 1e-3 || !std::isfinite(p[0] + p[1] + p[2])) {
      finish(plan_status_t::STATE_FAILED, plan_status_t::FAILURE_BAD_REQUEST,
             "the pose goal is not finite or its quaternion is not unit length");
      return "";
    }
    plan_ = motion_.plan_to_pose(start_posture(), to_isometry(r.tcp_goal));
  } else if (r.kind == plan_request_t::KIND_HOME || r.kind == plan_request_t::KIND_JOINTS) {
    std::string why;
    const Eigen::VectorXd goal = goal_of(r, &why);
    if (!why.empty()) {
      finish(plan_status_t::STATE_FAILED, plan_status_t::FAILURE_BAD_REQUEST, why);
      return "";
    }
    plan_ = motion_.plan(start_posture(), goal);
  } else {
    finish(plan_status_t::STATE_FAILED, plan_status_t::FAILURE_BAD_REQUEST, "unknown request kind " + std::to_string(r.kind));
    return "";
  }
  if (!plan_.ok()) {
    finish(plan_status_t::STATE_FAILED, failure_code(plan_.failure), plan_.reason);
    return "";
  }
  gripper_hold_ = gripper_meas_;
  clock_rate_ = 0;
  last_step_ = now;
  run_since_ = now;
  moved_at_ = now;
  const bool go = authorized(now);
  finish(go ? plan_status_t::STATE_EXECUTING : plan_status_t::STATE_PAUSED, plan_status_t::FAILURE_NONE,
         go ? "" : "waiting for ACTIVE authority (hold the clutch)");
  return "";
}

bool Planner::transition_due(Micros now) const {
  if (state_ != plan_status_t::STATE_EXECUTING && state_ != plan_status_t::STATE_PAUSED) return false;
  const bool revoked = authority_rx_ < 0 || now - authority_rx_ > from_seconds(cfg_.authority_timeout_s) ||
                       authority_.state == authority_t::STATE_REVOKED;
  return revoked || authorized(now) != (state_ == plan_status_t::STATE_EXECUTING);
}

const joint_target_t* Planner::step(Micros now) {
  if (state_ != plan_status_t::STATE_EXECUTING && state_ != plan_status_t::STATE_PAUSED) return nullptr;
  const Trajectory& traj = *plan_.trajectory;
  const double dt = last_step_ < 0 ? 0 : std::max(0.0, to_seconds(now - last_step_));
  last_step_ = now;
  const bool revoked = authority_rx_ < 0 || now - authority_rx_ > from_seconds(cfg_.authority_timeout_s) ||
                       authority_.state == authority_t::STATE_REVOKED;
  if (revoked) {
    std::ostringstream why;
    why << "authority REVOKED at " << static_cast<int>(100 * tau_ / std::max(traj.duration(), 1e-9)) << " % of the path: aborted";
    finish(plan_status_t::STATE_ABORTED, plan_status_t::FAILURE_REVOKED, why.str());
    return nullptr;
  }
  const bool go = authorized(now);
  if (!go && state_ == plan_status_t::STATE_EXECUTING) {
    finish(plan_status_t::STATE_PAUSED, plan_status_t::FAILURE_NONE, "paused: authority HOLD (clutch released)");
    clock_rate_ = 0;  // the servo holds at once (HOLD); the clock restarts from rest
  }
  if (go && state_ == plan_status_t::STATE_PAUSED) {
    finish(plan_status_t::STATE_EXECUTING, plan_status_t::FAILURE_NONE, "");
    run_since_ = now;
    moved_at_ = now;
    clock_rate_ = 0;
  }
  auto gap_to = [&](const Eigen::VectorXd& q) { return (q - q_meas_).cwiseAbs().maxCoeff(); };
  if (state_ == plan_status_t::STATE_EXECUTING) {
    const double ramp = cfg_.resume_ramp_s > 0 ? std::clamp(to_seconds(now - run_since_) / cfg_.resume_ramp_s, 0.0, 1.0) : 1.0;
    const double scale = authority_.state == authority_t::STATE_DEGRADED ? std::clamp(authority_.scale, 0.0, 1.0) : 1.0;
    // The governor: the clock slows smoothly as the target gets ahead of the measured posture
    // (half the track bound and beyond) and stops at the bound, so a follower that cannot keep up
    // sets the pace without the servo's drift bound clamping joints one by one (which would bend
    // the executed path off the planned line).
    const Trajectory::Sample here = traj.at(tau_);
    const double gap_now = gap_to(here.position);
    const double governor = std::clamp((cfg_.track_bound_rad - gap_now) / (0.5 * cfg_.track_bound_rad), 0.0, 1.0);
    // The clock's rate moves toward what the ramp, the authority's scale and the governor ask at
    // most as fast as keeps the target's extra acceleration (rate' x velocity) within the plan's
    // acceleration limit: a governor that bites does not jerk the arm.
    const double want = ramp * scale * governor;
    const double speed = here.velocity.cwiseAbs().maxCoeff();
    const double max_change = speed > 1e-9 ? cfg_.motion.acceleration_rad_s2 * dt / speed : 1.0;
    clock_rate_ += std::clamp(want - clock_rate_, -max_change, max_change);
    double next = std::min(traj.duration(), tau_ + dt * clock_rate_);
    // At rest at every vertex until the arm is there: no corner is cut.
    const auto& points = traj.waypoints();
    for (int i = 0; i < traj.segments(); ++i) {
      const double end = traj.segment_end(i);
      if (end < tau_ - 1e-12) continue;
      if (next > end) {
        if (i + 1 < traj.segments() && gap_to(points[static_cast<size_t>(i) + 1]) <= cfg_.vertex_tolerance_rad) continue;
        next = end;
      }
      break;
    }
    // Never further ahead of the arm than the track bound.
    if (next > tau_ && gap_to(traj.at(next).position) > cfg_.track_bound_rad) next = tau_;
    if (next > tau_) moved_at_ = now;
    tau_ = next;
    if (tau_ >= traj.duration()) {
      // Done when the arm is there; this step still sends the goal, then the servo's input goes
      // quiet and it holds.
      if (gap_to(points.back()) <= cfg_.goal_tolerance_rad) {
        finish(plan_status_t::STATE_SUCCEEDED, plan_status_t::FAILURE_NONE, "");
        last_goal_ = points.back();
      }
    }
    if (state_ == plan_status_t::STATE_EXECUTING && now - moved_at_ > from_seconds(cfg_.stall_timeout_s)) {
      std::ostringstream why;
      why.precision(3);
      why << "the arm has not followed for " << cfg_.stall_timeout_s << " s (" << gap_to(traj.at(tau_).position)
          << " rad from the target): aborted";
      finish(plan_status_t::STATE_FAILED, plan_status_t::FAILURE_TRACKING, why.str());
      return nullptr;
    }
  }
  const Eigen::VectorXd q = traj.at(tau_).position;
  // One message, filled once with the names and resized once: a step at 500 Hz writes numbers only.
  joint_target_t& t = target_;
  t.seq = target_seq_++;
  t.trace.utime_mapped = now;
  for (int i = 0; i < n_; ++i) t.position[static_cast<size_t>(i)] = q[i];
  t.gripper_opening = gripper_hold_;
  t.max_gap_rad = gap_to(q);
  return &t;
}

plan_status_t Planner::status(Micros now) const {
  plan_status_t s{};
  s.utime = now;
  s.plan_id = plan_id_;
  s.request_seq = request_seq_;
  s.label = label_;
  s.state = state_;
  s.failure = failure_;
  s.reason = reason_;
  s.planning_time_s = plan_.planning_time_s;
  s.path_length_rad = plan_.path_length_rad;
  s.straight_length_rad = plan_.straight_length_rad;
  s.min_clearance_m = plan_.ok() ? plan_.min_clearance_m : 0;
  s.waypoints = static_cast<int32_t>(plan_.waypoints.size());
  s.duration_s = plan_.trajectory ? plan_.trajectory->duration() : 0;
  s.progress = plan_.trajectory && plan_.trajectory->duration() > 0 ? std::min(1.0, tau_ / plan_.trajectory->duration())
               : state_ == plan_status_t::STATE_SUCCEEDED           ? 1.0
                                                                    : 0.0;
  return s;
}

}  // namespace tether

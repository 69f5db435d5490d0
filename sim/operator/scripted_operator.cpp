#include "sim/operator/scripted_operator.hpp"

#include <algorithm>
#include <cmath>

#include "common/frames.hpp"
#include "common/random.hpp"

namespace tether {
namespace {

double yaw_of(const Eigen::Matrix3d& R) {
  return std::atan2(R(1, 0), R(0, 0));
}
double wrap(double a) {
  return std::atan2(std::sin(a), std::cos(a));
}

Eigen::Matrix3d pointing_down(double yaw) {
  return (Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()) * Eigen::AngleAxisd(M_PI, Eigen::Vector3d::UnitX()))
      .toRotationMatrix();
}

}  // namespace

Eigen::Isometry3d OperatorConfig::default_base_from_device(const std::string& device_frame) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  if (device_frame == "webxr") {
    // local-floor: WebXR -z (forward) = base +x, x (right) = base -y, y (up) = base +z; the hand
    // at (0, 1.1, -0.3) is the home TCP (deploy/calibration/webxr_local_floor.json is this stance).
    T.linear() << 0, 0, -1, -1, 0, 0, 0, 1, 0;
    T.translation() = Eigen::Vector3d(0.15, 0.0, -0.85);
    return T;
  }
  // The person stands at the robot's left, facing it (device x = base +y ... device frame yawed
  // +90 degrees), with the tracking origin on the floor; the chest (0, 0, 1.1) maps to the home TCP.
  T.linear() = Eigen::AngleAxisd(M_PI / 2, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  T.translation() = Eigen::Vector3d(0.45, 0.0, -0.85);
  return T;
}

OperatorConfig OperatorConfig::from(Config& cfg) {
  OperatorConfig c;
  c.device_frame = cfg.get_choice({"operator.device_frame", "",
                                   "the tracking frame's convention: `z_up`, or `webxr` (local-floor: y up, -z forward; "
                                   "the person behind the robot)"},
                                  c.device_frame, {"z_up", "webxr"});
  c.base_from_device = default_base_from_device(c.device_frame);
  if (c.device_frame == "webxr")  // the home TCP in that frame, before the stance moves (z_up keeps its exact (0, 0, 1.1))
    c.chest = c.base_from_device.inverse() * Eigen::Vector3d(0.45, 0.0, 0.25);
  // Where the person really stands, off the default stance: what a calibration must find.
  const double yaw = cfg.get_double({"operator.stance_yaw_deg", "deg",
                                     "where the person really stands, off the default stance (what a calibration must find)"},
                                    0, -180, 180) *
                     M_PI / 180;
  const auto off = cfg.get_doubles(
      {"operator.stance_offset_m", "m", "where the person really stands, off the default stance (what a calibration must find)"},
      {0, 0, 0}, 3);
  c.base_from_device.linear() = Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()).toRotationMatrix() * c.base_from_device.linear();
  c.base_from_device.translation() += Eigen::Vector3d(off[0], off[1], off[2]);
  c.reaction_delay_s =
      cfg.get_double({"operator.reaction_delay_s", "s", "what the operator sees is this old"}, c.reaction_delay_s, 0, 2);
  c.gain = cfg.get_double({"operator.gain", "1/s", "hand speed per metre of TCP error"}, c.gain, 0.1, 50);
  c.max_hand_speed_m_s =
      cfg.get_double({"operator.max_hand_speed_m_s", "m/s", "the simulated hand's top speed"}, c.max_hand_speed_m_s, 0.01, 5);
  c.tremor_m = cfg.get_double({"operator.tremor_m", "m", "hand tremor (low-passed)"}, c.tremor_m, 0, 0.05);
  c.comfort_radius_m = cfg.get_double({"operator.comfort_radius_m", "m", "reach before the operator re-clutches (recentre)"},
                                      c.comfort_radius_m, 0.05, 2);
  c.position_tolerance_m =
      cfg.get_double({"operator.position_tolerance_m", "m", "\"there\" for a waypoint"}, c.position_tolerance_m, 0.0005, 0.1);
  c.auto_ack =
      cfg.get_bool({"operator.auto_ack", "", "false: the operator never acknowledges; a fault drill sends the ACKs"}, c.auto_ack);
  c.failure = cfg.get_choice({"operator.failure", "", "`miss_grasp`, `drop` (label `slip`), `abort`"}, c.failure,
                             {"none", "miss_grasp", "drop", "abort"});
  c.seed = static_cast<uint64_t>(
      cfg.get_int({"operator.seed", "", "the scripted operator's seed until an episode reset seeds it"}, 1, 0));
  return c;
}

const char* ScriptedOperator::phase_name(Phase p) {
  switch (p) {
    case Phase::kArm:
      return "arm";
    case Phase::kApproach:
      return "approach";
    case Phase::kDescend:
      return "descend";
    case Phase::kGrasp:
      return "grasp";
    case Phase::kLift:
      return "lift";
    case Phase::kCarry:
      return "carry";
    case Phase::kLower:
      return "lower";
    case Phase::kRelease:
      return "release";
    case Phase::kRetreat:
      return "retreat";
    case Phase::kDone:
      return "done";
  }
  return "?";
}

ScriptedOperator::ScriptedOperator(OperatorConfig config) : cfg_(std::move(config)), chest_(cfg_.chest) {
  reset(cfg_.seed, cfg_.failure, 0);
}

void ScriptedOperator::reset(uint64_t seed, const std::string& failure, Micros now) {
  cfg_.failure = failure;
  rng_ = seed * 0x9E3779B97F4A7C15ull + 7;
  seen_.clear();
  have_view_ = have_task_ = have_authority_ = false;
  phase_ = Phase::kArm;
  phase_since_ = now;
  in_tolerance_since_ = -1;
  hand_ = Eigen::Isometry3d::Identity();
  hand_.translation() = chest_;
  tremor_.setZero();
  clutch_ = recentering_ = false;
  trigger_ = 0;
  outcome_.clear();
  failure_onset_us_ = 0;
  recenters_ = 0;
  dropped_on_purpose_ = false;
  last_ack_us_ = -1;
}

double ScriptedOperator::uniform() {
  return uniform01(rng_);
}
double ScriptedOperator::normal() {
  return normal01(rng_);
}

void ScriptedOperator::observe_state(const follower_state_t& s, Micros now) {
  seen_.push_back({now, to_isometry(s.tcp_pose), s.gripper_opening});
  while (seen_.size() > 2 && seen_[1].t <= now - from_seconds(cfg_.reaction_delay_s)) seen_.pop_front();
}

void ScriptedOperator::observe_task(const task_state_t& t, Micros) {
  task_ = t;
  have_task_ = true;
}

void ScriptedOperator::observe_authority(const authority_t& a, Micros) {
  authority_ = a;
  have_authority_ = true;
}

void ScriptedOperator::observe_plan(const plan_status_t& p, Micros now) {
  planner_leading_ = p.state == plan_status_t::STATE_PLANNING || p.state == plan_status_t::STATE_EXECUTING ||
                     p.state == plan_status_t::STATE_PAUSED;
  plan_seen_us_ = now;
}

std::vector<operator_event_t> ScriptedOperator::take_events() {
  std::vector<operator_event_t> e;
  e.swap(events_);
  return e;
}

void ScriptedOperator::advance(Phase next, Micros now) {
  phase_ = next;
  phase_since_ = now;
  in_tolerance_since_ = -1;
}

void ScriptedOperator::fail(const std::string& label, Micros now) {
  outcome_ = label;
  failure_onset_us_ = failure_onset_us_ ? failure_onset_us_ : now;
  operator_event_t e{};
  e.seq = event_seq_++;
  e.utime = now;
  e.source = "scripted_operator";
  e.kind = operator_event_t::KIND_LABEL;
  e.label = label;
  events_.push_back(e);
  advance(Phase::kDone, now);
}

void ScriptedOperator::plan(Micros now) {
  const double t_phase = to_seconds(now - phase_since_);
  const Eigen::Isometry3d cube = to_isometry(task_.object_pose);
  const Eigen::Vector3d goal_zone(task_.goal_pose.position[0], task_.goal_pose.position[1], task_.goal_pose.position[2]);
  const double half = 0.02;
  const double tcp_yaw = yaw_of(view_.tcp.linear());
  // Fingers close along the TCP y axis: any yaw of the cube plus a multiple of 90 degrees works;
  // take the one nearest to where the wrist already is.
  auto aligned_yaw = [&](double cube_yaw) {
    double best = cube_yaw, best_d = 10;
    for (int k = -2; k <= 2; ++k) {
      const double y = cube_yaw + k * M_PI / 2;
      if (std::abs(wrap(y - tcp_yaw)) < best_d) {
        best_d = std::abs(wrap(y - tcp_yaw));
        best = tcp_yaw + wrap(y - tcp_yaw);
      }
    }
    return best;
  };
  auto reached = [&](double tol) {
    const bool in =
        (goal_p_ - view_.tcp.translation()).norm() < tol && std::abs(wrap(goal_yaw_ - tcp_yaw)) < cfg_.yaw_tolerance_rad;
    if (!in) {
      in_tolerance_since_ = -1;
      return false;
    }
    if (in_tolerance_since_ < 0) in_tolerance_since_ = now;
    return to_seconds(now - in_tolerance_since_) >= cfg_.settle_s;
  };

  switch (phase_) {
    case Phase::kArm:
      if (authority_.state == authority_t::STATE_ACTIVE) advance(Phase::kApproach, now);
      goal_p_ = view_.tcp.translation();
      goal_yaw_ = tcp_yaw;
      break;
    case Phase::kApproach: {
      cube_yaw_ = yaw_of(cube.linear());
      Eigen::Vector3d above = cube.translation();
      if (cfg_.failure == "miss_grasp") above += cube.linear() * Eigen::Vector3d(0.045, 0, 0);  // a misjudged reach
      above.z() = 0.10;
      goal_p_ = above;
      goal_yaw_ = aligned_yaw(cube_yaw_);
      if (cfg_.failure == "abort" && t_phase > 1.0) return fail("operator_abort", now);
      if (reached(cfg_.position_tolerance_m)) advance(Phase::kDescend, now);
      break;
    }
    case Phase::kDescend:
      goal_p_.z() = cube.translation().z();
      if (reached(cfg_.position_tolerance_m) || t_phase > 4.0) advance(Phase::kGrasp, now);
      break;
    case Phase::kGrasp:
      trigger_ = 1.0f;
      if (t_phase > 0.8) advance(Phase::kLift, now);
      break;
    case Phase::kLift:
      goal_p_.z() = 0.15;
      if (reached(2 * cfg_.position_tolerance_m)) {
        if (!task_.grasp_detected) return fail("missed_grasp", now);
        advance(Phase::kCarry, now);
      }
      break;
    case Phase::kCarry: {
      goal_p_ = Eigen::Vector3d(goal_zone.x(), goal_zone.y(), 0.15);
      goal_yaw_ = aligned_yaw(yaw_of(cube.linear()));
      if (cfg_.failure == "drop" && !dropped_on_purpose_ && (goal_p_ - view_.tcp.translation()).head<2>().norm() < 0.2) {
        trigger_ = 0.0f;  // the hand relaxes halfway: the cube slips out
        dropped_on_purpose_ = true;
        failure_onset_us_ = now;
      }
      if (dropped_on_purpose_ && !task_.grasp_detected && task_.object_pose.position[2] < half + 0.005) return fail("slip", now);
      if (!dropped_on_purpose_ && reached(2 * cfg_.position_tolerance_m)) advance(Phase::kLower, now);
      break;
    }
    case Phase::kLower:
      goal_p_.z() = half + 0.006;
      if (reached(cfg_.position_tolerance_m) || t_phase > 4.0) advance(Phase::kRelease, now);
      break;
    case Phase::kRelease:
      trigger_ = 0.0f;
      if (t_phase > 0.6) advance(Phase::kRetreat, now);
      break;
    case Phase::kRetreat:
      goal_p_.z() = 0.15;
      if (reached(2 * cfg_.position_tolerance_m)) {
        if (task_.success) {
          outcome_ = "success";
          advance(Phase::kDone, now);
        } else if (t_phase > 3.0) {
          return fail(task_.object_in_goal ? "placement_unsettled" : "placement_missed", now);
        }
      }
      break;
    case Phase::kDone:
      break;
  }
}

device_sample_t ScriptedOperator::sample(Micros now) {
  const double dt = last_us_ > 0 ? std::clamp(to_seconds(now - last_us_), 1e-4, 0.1) : 1.0 / 90;
  last_us_ = now;
  // What the person sees is reaction_delay old.
  const Micros seen_at = now - from_seconds(cfg_.reaction_delay_s);
  for (const auto& s : seen_)
    if (s.t <= seen_at || !have_view_) {
      view_ = s;
      have_view_ = true;
    }

  bool want_clutch = false;
  const bool moving = authority_.state == authority_t::STATE_ACTIVE || authority_.state == authority_t::STATE_DEGRADED;
  if (!moving && phase_ != Phase::kArm) phase_since_ += from_seconds(dt);  // a person waits out a fault
  if (have_view_ && have_task_ && have_authority_) {
    if (authority_.state == authority_t::STATE_REVOKED) {
      // Let go, and acknowledge once the fault is a reaction time old.
      // ... and press again after a second if nothing happened (the fault went on).
      const bool due = last_ack_us_ < authority_.since_utime || now - last_ack_us_ > kMicrosPerSecond;
      if (cfg_.auto_ack && due && !clutch_ && now - authority_.since_utime > from_seconds(cfg_.reaction_delay_s)) {
        operator_event_t e{};
        e.seq = event_seq_++;
        e.utime = now;
        e.source = "scripted_operator";
        e.kind = operator_event_t::KIND_ACK;
        events_.push_back(e);
        last_ack_us_ = now;
      }
    } else {
      plan(now);
      want_clutch = phase_ != Phase::kDone;
    }
  }
  // Planned motion: hold the deadman, hand still (a planner silent for its channel's max age no longer leads).
  const bool deadman = planner_leading_ && plan_seen_us_ >= 0 && now - plan_seen_us_ <= plan_max_age_us_ && have_authority_ &&
                       authority_.state != authority_t::STATE_REVOKED;
  if (deadman) {
    want_clutch = true;
    recentering_ = false;
  }

  // Recentre: when the hand is at the edge of its reach, let go, bring it back, grab again.
  if (want_clutch && !recentering_ && (hand_.translation() - chest_).norm() > cfg_.comfort_radius_m) recentering_ = true;
  if (recentering_) {
    want_clutch = false;
    const Eigen::Vector3d back = chest_ - hand_.translation();
    const double step = cfg_.max_hand_speed_m_s * dt;
    if (back.norm() <= step) {
      hand_.translation() = chest_;
      recentering_ = false;
      ++recenters_;
    } else {
      hand_.translation() += back.normalized() * step;
    }
  }
  if (want_clutch != clutch_) {
    operator_event_t e{};
    e.seq = event_seq_++;
    e.utime = now;
    e.source = "scripted_operator";
    e.kind = want_clutch ? operator_event_t::KIND_CLUTCH_ENGAGE : operator_event_t::KIND_CLUTCH_RELEASE;
    if (recentering_) e.label = "recenter";
    events_.push_back(e);
  }
  clutch_ = want_clutch;

  // Close the loop on the seen TCP while the clutch is held (the robot moves with the hand).
  if (clutch_ && !deadman && authority_.state != authority_t::STATE_HOLD) {
    const Eigen::Matrix3d R_db = cfg_.base_from_device.linear().transpose();
    Eigen::Vector3d v = R_db * (cfg_.gain * (goal_p_ - view_.tcp.translation())) / cfg_.scale_translation;
    if (v.norm() > cfg_.max_hand_speed_m_s) v *= cfg_.max_hand_speed_m_s / v.norm();
    hand_.translation() += v * dt;
    const Eigen::AngleAxisd e(pointing_down(goal_yaw_) * view_.tcp.linear().transpose());
    Eigen::Vector3d w = cfg_.gain * e.angle() * e.axis() / std::max(cfg_.scale_rotation, 1e-6);
    if (w.norm() > 1.5) w *= 1.5 / w.norm();
    const Eigen::Vector3d w_dev = R_db * w;
    if (w_dev.norm() > 1e-12)
      hand_.linear() = Eigen::AngleAxisd(w_dev.norm() * dt, w_dev.normalized()).toRotationMatrix() * hand_.linear();
  }

  // Tremor: low-passed noise on what the tracker reports (the hand itself stays where it is).
  for (int i = 0; i < 3; ++i) tremor_[i] = 0.9 * tremor_[i] + std::sqrt(1 - 0.81) * cfg_.tremor_m * normal();

  device_sample_t s{};
  s.seq = seq_++;
  s.trace.utime_device = now + 123'456;  // the controller's own clock
  s.trace.utime_acquire = now;
  s.trace.device_seq = s.seq;
  s.device_id = "scripted_vr_right";
  s.device_kind = device_sample_t::KIND_TRACKED_CONTROLLER;
  Eigen::Isometry3d reported = hand_;
  reported.translation() += tremor_;
  s.pose = to_pose(reported);
  s.pose_valid = true;
  s.buttons = clutch_ ? device_sample_t::BUTTON_CLUTCH : 0;
  s.trigger = trigger_;
  s.tracking = device_sample_t::TRACKING_OK;
  s.confidence = 1.0f;
  return s;
}

}  // namespace tether

#include "sim/operator/rehearsal_operator.hpp"

#include <cmath>

#include "common/random.hpp"
#include "sim/operator/device_conventions.hpp"

namespace tether {
namespace {

double min_jerk(double s) {
  s = std::clamp(s, 0.0, 1.0);
  return s * s * s * (10 - 15 * s + 6 * s * s);
}

constexpr double kTriggerPull_s = 0.15;  // how long the capture trigger is held
constexpr double kRecenterPress_s = 0.3;

}  // namespace

RehearsalOperator::RehearsalOperator(RehearsalOperatorConfig config, Micros now)
    : cfg_(std::move(config)), base_from_device_(cfg_.base_from_device), rng_(cfg_.seed * 0x9E3779B97F4A7C15ull + 11) {
  from_ = to_ = step_pose(0);
  move_start_ = move_end_ = phase_since_ = started_us_ = now;
  if (cfg_.runs == 0) phase_ = Phase::kWait;
}

double RehearsalOperator::normal() {
  return normal01(rng_);
}

RehearsalOperator::Pose RehearsalOperator::step_pose(size_t i) const {
  const RehearsalStep& s = cfg_.plan.steps.at(i);
  const Eigen::Matrix3d R0 = base_from_device_.linear();  // neutral: device axes as the frame's
  Pose p{cfg_.plan.reference_in_base(s), R0};
  if (s.kind == RehearsalStep::Kind::kRotate)
    p.R = Eigen::AngleAxisd(s.amount, cfg_.plan.nominal_base_R_device.col(s.axis)).toRotationMatrix() * R0;
  return p;
}

// Step test k: 0 = neutral, then +x, back, +y, back, +z, back (device axes).
RehearsalOperator::Pose RehearsalOperator::step_test_pose(size_t k) const {
  Pose p = step_pose(0);
  if (k % 2 == 1) p.p += base_from_device_.linear().col(static_cast<int>(k / 2)) * cfg_.step_m;
  return p;
}

void RehearsalOperator::start_move(const Pose& to, double move_s, Micros now) {
  from_ = current(now);
  to_ = to;
  move_start_ = now;
  move_s_ = move_s;
  move_end_ = now + from_seconds(move_s);
  captured_ = false;
}

RehearsalOperator::Pose RehearsalOperator::current(Micros now) const {
  if (now >= move_end_ || move_s_ <= 0) return to_;
  const double s = min_jerk(to_seconds(now - move_start_) / move_s_);
  const Eigen::Quaterniond qa(from_.R), qb(to_.R);
  return {from_.p + s * (to_.p - from_.p), qa.slerp(s, qb).toRotationMatrix()};
}

void RehearsalOperator::observe_authority(const authority_t& a, Micros) {
  authority_ = a;
}

void RehearsalOperator::observe_calibration(const calibration_t& c, Micros) {
  // A rehearsal record made after this person started: the calibration is done, so test it.
  if (c.method == "rehearsal" && (c.utime > started_us_ || cfg_.runs == 0) && c.epoch > tested_epoch_) {
    test_pending_ = true;
    tested_epoch_ = c.epoch;
  }
}

std::vector<operator_event_t> RehearsalOperator::take_events() {
  std::vector<operator_event_t> e;
  e.swap(events_);
  return e;
}

device_sample_t RehearsalOperator::sample(Micros now) {
  device_sample_t s{};
  bool clutch = false;
  const double since_move_end = to_seconds(now - move_end_);
  if (test_pending_ && (phase_ == Phase::kRehearse || phase_ == Phase::kRecenter || phase_ == Phase::kWait) && now >= move_end_) {
    test_pending_ = false;
    phase_ = Phase::kArm;
    phase_since_ = now;
    start_move(step_test_pose(0), cfg_.move_s, now);
  }
  switch (phase_) {
    case Phase::kRehearse: {
      const bool holding = now >= move_end_;
      if (holding && since_move_end >= cfg_.hold_s && since_move_end < cfg_.hold_s + kTriggerPull_s) {
        s.trigger = 1.0f;
        captured_ = true;
      }
      if (holding && captured_ && since_move_end >= cfg_.hold_s + kTriggerPull_s + 0.1) {
        if (step_ + 1 < cfg_.plan.steps.size()) {
          start_move(step_pose(++step_), cfg_.move_s, now);
        } else {
          phase_ = ++run_ < cfg_.runs ? Phase::kRecenter : Phase::kWait;
          phase_since_ = now;
        }
      }
      break;
    }
    case Phase::kRecenter:
      if (to_seconds(now - phase_since_) < kRecenterPress_s) {
        s.buttons |= device_sample_t::BUTTON_RECENTER;
      } else {
        // The runtime re-origins its tracking frame on RECENTER: the device frame moves in the base.
        Eigen::Isometry3d shift = Eigen::Isometry3d::Identity();
        // A yaw about the world's vertical: the device axis that is the base's +z (z itself for
        // a z-up runtime, y for WebXR).
        const Eigen::Vector3d tilted_up = base_from_device_.linear().transpose() * Eigen::Vector3d::UnitZ();
        Eigen::Index axis = 0;
        tilted_up.cwiseAbs().maxCoeff(&axis);
        const Eigen::Vector3d up = Eigen::Vector3d::Unit(axis) * (tilted_up[axis] < 0 ? -1.0 : 1.0);
        shift.linear() = Eigen::AngleAxisd(cfg_.recenter_yaw_rad, up).toRotationMatrix();
        shift.translation() = Eigen::Vector3d(cfg_.recenter_shift_m, 0, 0);
        base_from_device_ = base_from_device_ * shift;
        phase_ = Phase::kRehearse;
        step_ = 0;
        start_move(step_pose(0), cfg_.move_s, now);
      }
      break;
    case Phase::kArm:
      // Let go and acknowledge while REVOKED (once a second); engage in HOLD; ACTIVE starts the test.
      if (authority_.state == authority_t::STATE_REVOKED) {
        if (last_ack_ < 0 || now - last_ack_ > kMicrosPerSecond) {
          operator_event_t e{};
          e.seq = event_seq_++;
          e.utime = now;
          e.source = "rehearsal_operator";
          e.kind = operator_event_t::KIND_ACK;
          events_.push_back(e);
          last_ack_ = now;
        }
      } else if (authority_.state == authority_t::STATE_HOLD && now >= move_end_) {
        clutch = true;
      } else if (authority_.state == authority_t::STATE_ACTIVE) {
        clutch = true;
        phase_ = Phase::kStepTest;
        test_step_ = 0;
        start_move(step_test_pose(0), 0, now);
      }
      break;
    case Phase::kStepTest:
      clutch = true;
      if (now >= move_end_ && since_move_end >= cfg_.step_hold_s) {
        if (++test_step_ < 7) {
          start_move(step_test_pose(test_step_), cfg_.step_move_s, now);
        } else {
          clutch = false;
          phase_ = Phase::kDone;
        }
      }
      break;
    case Phase::kWait:
    case Phase::kDone:
      break;
  }
  if (clutch) s.buttons |= device_sample_t::BUTTON_CLUTCH;

  // What the tracker reports: the grip in the device frame, with noise, through the driver's convention.
  const Pose hand = current(now);
  Eigen::Isometry3d grip = Eigen::Isometry3d::Identity();
  grip.linear() = hand.R;
  grip.translation() = hand.p;
  // Noise goes on what the driver reports (so a degrees-as-radians driver does not also blow up
  // the tracker's noise 57 times, which would only make every capture refuse as "moving").
  s.pose = apply_device_convention(cfg_.convention, base_from_device_.inverse() * grip);
  const Eigen::Vector3d dp(normal(), normal(), normal()), dr(normal(), normal(), normal());
  for (int i = 0; i < 3; ++i) s.pose.position[i] += cfg_.position_noise_m * dp[i];
  const Eigen::Vector3d rv = cfg_.orientation_noise_rad * dr;
  if (rv.norm() > 0) {
    const bool xyzw = cfg_.convention == "xyzw_as_wxyz";
    double* o = s.pose.orientation;
    const Eigen::Quaterniond q = xyzw ? Eigen::Quaterniond(o[3], o[0], o[1], o[2]) : Eigen::Quaterniond(o[0], o[1], o[2], o[3]);
    const Eigen::Quaterniond n = (Eigen::Quaterniond(Eigen::AngleAxisd(rv.norm(), rv.normalized())) * q).normalized();
    const double v[4] = {n.w(), n.x(), n.y(), n.z()};
    for (int i = 0; i < 4; ++i) o[i] = xyzw ? v[(i + 1) % 4] : v[i];
  }
  s.seq = seq_++;
  s.trace.utime_device = now;
  s.trace.utime_acquire = now;
  s.trace.device_seq = s.seq;
  s.device_id = cfg_.device_id;
  s.device_kind = device_sample_t::KIND_TRACKED_CONTROLLER;
  s.pose_valid = true;
  s.tracking = device_sample_t::TRACKING_OK;
  s.confidence = 1.0f;
  return s;
}

}  // namespace tether

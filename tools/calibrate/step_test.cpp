#include "tools/calibrate/step_test.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <cstdio>
#include <sstream>

#include "common/frames.hpp"

namespace tether {
namespace {

constexpr double kOnset_m = 0.003;  // the device left its hold (tracker noise is ~0.3 mm)
constexpr double kStill_m = 0.003;  // ... and is holding again: within this for kStill_us
constexpr Micros kStill_us = 300'000;
constexpr double kMinStep_m = 0.01;

}  // namespace

void StepTestAnalyzer::on_device(const device_sample_t& s) {
  if (!s.pose_valid) return;
  const bool engaged = s.buttons & device_sample_t::BUTTON_CLUTCH;
  const Eigen::Vector3d p = device_pose_as_read(s.pose, xyzw_, left_).translation();
  const Micros t = s.trace.utime_acquire;
  auto close_segment = [this] {
    if (!segments_.empty() && !segments_.back().closed && hold_n_ > 0) {
      segments_.back().to = hold_sum_ / hold_n_;
      segments_.back().closed = true;
    }
  };
  if (!engaged) {
    if (engaged_) {
      if (!moving_) close_segment();
      if (!segments_.empty()) released_after_steps_ = true;
    }
    engaged_ = moving_ = false;
    return;
  }
  if (!engaged_) {
    engaged_ = true;
    moving_ = false;
    anchor_ = p;
    hold_sum_ = p;
    hold_n_ = 1;
    last_t_ = t;
    return;
  }
  if (!moving_) {
    if ((p - anchor_).norm() > kOnset_m) {
      // The hold before the step ends here: its mean is where the step starts (and where the
      // step before it ended).
      close_segment();
      moving_ = true;
      segments_.push_back({last_t_, hold_sum_ / hold_n_, Eigen::Vector3d::Zero(), false});
      ref_ = p;
      still_since_ = t;
    } else {
      hold_sum_ += p;
      ++hold_n_;
    }
  } else if ((p - ref_).norm() > kStill_m) {
    ref_ = p;
    still_since_ = t;
  } else if (t - still_since_ >= kStill_us) {
    moving_ = false;
    anchor_ = p;
    hold_sum_ = p;
    hold_n_ = 1;
  }
  last_t_ = t;
}

void StepTestAnalyzer::on_target(const target_t& t) {
  if (!t.clutch_engaged) return;
  epoch_seen_ = t.calibration_epoch;
  if (t.scale_translation > 0) scale_ = t.scale_translation;
  targets_.push_back(
      {t.trace.utime_mapped, Eigen::Vector3d(t.tcp_target.position[0], t.tcp_target.position[1], t.tcp_target.position[2])});
}

void StepTestAnalyzer::on_state(const follower_state_t& s) {
  states_.push_back(
      {s.trace.utime_state, Eigen::Vector3d(s.tcp_pose.position[0], s.tcp_pose.position[1], s.tcp_pose.position[2])});
}

StepTestResult StepTestAnalyzer::result() const {
  StepTestResult r;
  r.epoch_seen = epoch_seen_;
  // The position of a series at time t (the latest at or before it) and when it first got a
  // fraction of the way along the expected direction after t0.
  auto at = [](const std::vector<Timed>& v, Micros t) -> const Timed* {
    const Timed* best = nullptr;
    for (const auto& x : v)
      if (x.t <= t) best = &x;
    return best;
  };
  auto reach_ms = [](const std::vector<Timed>& v, Micros t0, const Eigen::Vector3d& from, const Eigen::Vector3d& dir, double dist,
                     double frac, Micros until) {
    for (const auto& x : v)
      if (x.t >= t0 && x.t <= until && (x.p - from).dot(dir) >= frac * dist) return to_seconds(x.t - t0) * 1e3;
    return -1.0;
  };
  r.known_axis_ok = epoch_seen_ == epoch_;
  for (size_t i = 0; i < segments_.size(); ++i) {
    const Segment& s = segments_[i];
    if (!s.closed || (s.to - s.from).norm() < kMinStep_m) continue;
    const Micros until = i + 1 < segments_.size() ? segments_[i + 1].onset : std::numeric_limits<Micros>::max();
    const Timed* q0 = at(targets_, s.onset);
    const Timed* q1 =
        at(targets_, until == std::numeric_limits<Micros>::max() ? (targets_.empty() ? 0 : targets_.back().t) : until);
    const Timed* x0 = at(states_, s.onset);
    StepTestStep st;
    st.device_m = s.to - s.from;
    int b = 0;
    st.device_m.cwiseAbs().maxCoeff(&b);
    st.axis = std::string(st.device_m[b] >= 0 ? "+" : "-") + static_cast<char>('x' + b);
    st.expected_m = scale_ * (R_ * st.device_m);
    if (q0 && q1) {
      st.target_m = q1->p - q0->p;
      const double n = st.target_m.norm() * st.expected_m.norm();
      st.angle_error_deg = n > 0 ? std::acos(std::clamp(st.target_m.dot(st.expected_m) / n, -1.0, 1.0)) * 180 / M_PI : 180;
      st.magnitude_ratio = st.target_m.norm() / st.expected_m.norm();
      const Eigen::Vector3d dir = st.expected_m.normalized();
      const double dist = st.expected_m.norm();
      st.target_50_ms = reach_ms(targets_, s.onset, q0->p, dir, dist, 0.5, until);
      st.target_90_ms = reach_ms(targets_, s.onset, q0->p, dir, dist, 0.9, until);
      if (x0) {
        st.state_50_ms = reach_ms(states_, s.onset, x0->p, dir, dist, 0.5, until);
        st.state_90_ms = reach_ms(states_, s.onset, x0->p, dir, dist, 0.9, until);
      }
      const Micros window = std::min<Micros>(until - s.onset, 1'000'000);
      for (const auto& x : targets_)
        if (x.t >= s.onset && x.t <= s.onset + window) {
          st.target_t_ms.push_back(to_seconds(x.t - s.onset) * 1e3);
          st.target_progress.push_back((x.p - q0->p).dot(dir) / dist);
        }
      for (size_t k = 0; x0 && k < states_.size(); k += 5)  // 500 Hz: every 5th is plenty for a plot
        if (states_[k].t >= s.onset && states_[k].t <= s.onset + window) {
          st.state_t_ms.push_back(to_seconds(states_[k].t - s.onset) * 1e3);
          st.state_progress.push_back((states_[k].p - x0->p).dot(dir) / dist);
        }
    } else {
      st.angle_error_deg = 180;
    }
    r.max_angle_error_deg = std::max(r.max_angle_error_deg, st.angle_error_deg);
    if (st.angle_error_deg > kMaxAngleErrorDeg || std::abs(st.magnitude_ratio - 1) > kMagnitudeTolerance) r.known_axis_ok = false;
    r.steps.push_back(st);
  }
  if (r.steps.empty()) r.known_axis_ok = false;
  return r;
}

nlohmann::json StepTestResult::to_json() const {
  auto vec = [](const Eigen::Vector3d& v) { return nlohmann::json::array({v.x(), v.y(), v.z()}); };
  nlohmann::json j{{"known_axis_ok", known_axis_ok},
                   {"epoch_seen", epoch_seen},
                   {"max_angle_error_deg", max_angle_error_deg},
                   {"latency", latency}};
  j["steps"] = nlohmann::json::array();
  for (const auto& s : steps)
    j["steps"].push_back({{"axis", s.axis},
                          {"device_m", vec(s.device_m)},
                          {"expected_base_m", vec(s.expected_m)},
                          {"target_base_m", vec(s.target_m)},
                          {"angle_error_deg", s.angle_error_deg},
                          {"magnitude_ratio", s.magnitude_ratio},
                          {"target_50_ms", s.target_50_ms},
                          {"target_90_ms", s.target_90_ms},
                          {"state_50_ms", s.state_50_ms},
                          {"state_90_ms", s.state_90_ms}});
  return j;
}

std::string StepTestResult::to_text() const {
  std::ostringstream o;
  char b[256];
  o << "step test (calibration epoch on the targets: " << epoch_seen << ")\n";
  o << "  step  device [m]  target moved along base          angle err  ratio  target 50/90 %   TCP 50/90 %\n";
  for (const auto& s : steps) {
    std::snprintf(b, sizeof b,
                  "  %-4s  %.3f      (%+.3f, %+.3f, %+.3f)           %5.2f deg  %5.2f  %5.0f/%5.0f ms  %5.0f/%5.0f ms\n",
                  s.axis.c_str(), s.device_m.norm(), s.target_m.x(), s.target_m.y(), s.target_m.z(), s.angle_error_deg,
                  s.magnitude_ratio, s.target_50_ms, s.target_90_ms, s.state_50_ms, s.state_90_ms);
    o << b;
  }
  o << "known-axis test: " << (known_axis_ok ? "PASS" : "FAIL") << " (largest angle error ";
  std::snprintf(b, sizeof b, "%.2f deg)\n", max_angle_error_deg);
  o << b;
  return o.str();
}

}  // namespace tether

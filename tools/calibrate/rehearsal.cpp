#include "tools/calibrate/rehearsal.hpp"

#include <cmath>
#include <cstdio>

#include "common/frames.hpp"

#include <Eigen/SVD>

namespace tether {

RehearsalCore::RehearsalCore(RehearsalPlan plan, RehearsalOptions options)
    : plan_(std::move(plan)), options_(std::move(options)) {
  if (options_.repeats.empty()) options_.repeats = {"initial"};
  for (const auto& r : options_.repeats) runs_.push_back({r, {}, false});
}

std::string RehearsalCore::current_prompt() const {
  char head[64];
  std::snprintf(head, sizeof head, "[%s %zu/%zu] ", runs_[run_].name.c_str(), step_ + 1, plan_.steps.size());
  switch (waiting_) {
    case Waiting::kCapture:
      return head + plan_.prompt(plan_.steps[step_]);
    case Waiting::kRecenter:
      return "[" + runs_[run_].name + "] press RECENTER on the device, then repeat the rehearsal";
    case Waiting::kRestart:
      return "[" + runs_[run_].name + "] restart the device process (e.g. tether-supervisor restart device-sim), then repeat";
    case Waiting::kDone:
      return "rehearsal complete";
  }
  return "";
}

std::vector<std::string> RehearsalCore::on_sample(const device_sample_t& s, Micros now) {
  std::vector<std::string> out;
  if (device_id_.empty()) device_id_ = s.device_id;
  const bool restarted = last_seq_ >= 0 && s.seq < last_seq_;  // a new device process numbers from 0 again
  last_seq_ = s.seq;
  const bool recenter = s.buttons & device_sample_t::BUTTON_RECENTER;
  const bool recenter_edge = recenter && !last_recenter_;
  last_recenter_ = recenter;
  const bool pull = s.trigger >= options_.trigger_threshold && last_trigger_ < options_.trigger_threshold;
  last_trigger_ = s.trigger;

  if (waiting_ == Waiting::kRecenter && recenter_edge) {
    waiting_ = Waiting::kCapture;
    window_.clear();
    out.push_back("recenter seen");
    out.push_back(current_prompt());
    return out;
  }
  if (waiting_ == Waiting::kRestart && restarted) {
    waiting_ = Waiting::kCapture;
    window_.clear();
    out.push_back("device restart seen (its seq started again)");
    out.push_back(current_prompt());
    return out;
  }
  if (waiting_ != Waiting::kCapture || !s.pose_valid) return out;
  if (pull) return capture(now);
  window_.emplace_back(now, s.pose);
  while (!window_.empty() && window_.front().first < now - from_seconds(options_.capture_window_s)) window_.pop_front();
  return out;
}

std::vector<std::string> RehearsalCore::capture(Micros now) {
  std::vector<std::string> out;
  if (window_.size() < 5) {
    ++refused_;
    out.push_back("  capture refused: too few samples before the trigger (" + std::to_string(window_.size()) +
                  "); hold, then pull again");
    return out;
  }
  Capture c;
  c.step = step_;
  c.utime = now;
  c.samples = static_cast<int>(window_.size());
  const double* q0 = window_.front().second.orientation;
  for (const auto& [t, p] : window_) {
    const double dot = q0[0] * p.orientation[0] + q0[1] * p.orientation[1] + q0[2] * p.orientation[2] + q0[3] * p.orientation[3];
    const double sign = dot < 0 ? -1 : 1;  // q and -q are one rotation: average one hemisphere
    for (int i = 0; i < 3; ++i) c.raw_mean.position[i] += p.position[i] / c.samples;
    for (int i = 0; i < 4; ++i) c.raw_mean.orientation[i] += sign * p.orientation[i] / c.samples;
  }
  const double n =
      std::sqrt(c.raw_mean.orientation[0] * c.raw_mean.orientation[0] + c.raw_mean.orientation[1] * c.raw_mean.orientation[1] +
                c.raw_mean.orientation[2] * c.raw_mean.orientation[2] + c.raw_mean.orientation[3] * c.raw_mean.orientation[3]);
  for (double& v : c.raw_mean.orientation) v /= n;
  // Still = the first and second halves of the window agree (their means), which tells motion
  // from tracker noise: a noisy tracker averages out, a drifting hand does not.
  const Eigen::Isometry3d mean = device_pose_as_read(c.raw_mean, options_.xyzw, options_.left_handed);
  Eigen::Vector3d half_p[2] = {Eigen::Vector3d::Zero(), Eigen::Vector3d::Zero()};
  Eigen::Matrix3d half_R[2] = {Eigen::Matrix3d::Zero(), Eigen::Matrix3d::Zero()};
  const size_t mid = window_.size() / 2;
  for (size_t i = 0; i < window_.size(); ++i) {
    const Eigen::Isometry3d T = device_pose_as_read(window_[i].second, options_.xyzw, options_.left_handed);
    half_p[i >= mid] += T.translation();
    half_R[i >= mid] += T.linear();
  }
  auto project = [](const Eigen::Matrix3d& M) {  // the nearest rotation to a sum of rotations
    Eigen::JacobiSVD<Eigen::Matrix3d> svd(M, Eigen::ComputeFullU | Eigen::ComputeFullV);
    return Eigen::Matrix3d(svd.matrixU() * svd.matrixV().transpose());
  };
  c.spread_m = (half_p[0] / static_cast<double>(mid) - half_p[1] / static_cast<double>(window_.size() - mid)).norm();
  double scatter2 = 0;  // the tracker's noise, for the refusal text
  for (const auto& [t, p] : window_)
    scatter2 += (device_pose_as_read(p, options_.xyzw, options_.left_handed).translation() - mean.translation()).squaredNorm();
  const double scatter_m = std::sqrt(scatter2 / static_cast<double>(window_.size()));
  c.spread_rad = Eigen::AngleAxisd(project(half_R[0]) * project(half_R[1]).transpose()).angle();
  window_.clear();
  if (c.spread_m > options_.still_position_m || c.spread_rad > options_.still_rotation_rad) {
    ++refused_;
    char buf[160];
    std::snprintf(buf, sizeof buf,
                  "  capture refused: the device drifted %.1f mm / %.2f deg within the last %.1f s (tracker scatter %.1f mm "
                  "rms); hold still, "
                  "pull again",
                  c.spread_m * 1e3, c.spread_rad * 180 / M_PI, options_.capture_window_s, scatter_m * 1e3);
    out.push_back(buf);
    return out;
  }
  runs_[run_].captures.push_back(c);
  out.push_back("  measured: " + describe(c));
  next_step(out);
  return out;
}

// What the capture measured against the run's previous neutral, and where the nominal mount
// says that goes in the base: the operator compares it with the prompt.
std::string RehearsalCore::describe(const Capture& c) const {
  const RehearsalStep& s = plan_.steps[c.step];
  char buf[200];
  const Eigen::Isometry3d T = device_pose_as_read(c.raw_mean, options_.xyzw, options_.left_handed);
  const Capture* neutral = nullptr;
  for (const auto& k : runs_[run_].captures)
    if (plan_.steps[k.step].kind == RehearsalStep::Kind::kNeutral && k.step < c.step) neutral = &k;
  if (s.kind == RehearsalStep::Kind::kNeutral || !neutral) {
    std::snprintf(buf, sizeof buf, "device at (%.3f, %.3f, %.3f) m, %d samples, drift %.2f mm", T.translation().x(),
                  T.translation().y(), T.translation().z(), c.samples, c.spread_m * 1e3);
    return buf;
  }
  const Eigen::Isometry3d N = device_pose_as_read(neutral->raw_mean, options_.xyzw, options_.left_handed);
  const bool translate = s.kind == RehearsalStep::Kind::kTranslate;
  const Eigen::AngleAxisd dR(T.linear() * N.linear().transpose());
  const Eigen::Vector3d motion =
      translate ? Eigen::Vector3d(T.translation() - N.translation()) : Eigen::Vector3d(dR.axis() * dR.angle());
  const Eigen::Vector3d base = plan_.nominal_base_R_device * motion;
  const Eigen::Vector3d expected = plan_.expected_base_motion(s);
  const bool as_expected = base.normalized().dot(expected.normalized()) > std::cos(20 * M_PI / 180);
  if (translate)
    std::snprintf(buf, sizeof buf, "device %s %.3f m -> by the mount: base %s %s", device_axis_words(motion).c_str(),
                  motion.norm(), base_direction_words(base).c_str(), as_expected ? "(as expected)" : "(NOT as expected)");
  else
    std::snprintf(buf, sizeof buf, "device turned %.1f deg about %s -> by the mount: about base %s %s",
                  motion.norm() * 180 / M_PI, device_axis_words(motion).c_str(), base_direction_words(base).c_str(),
                  as_expected ? "(as expected)" : "(NOT as expected)");
  return buf;
}

void RehearsalCore::next_step(std::vector<std::string>& out) {
  if (++step_ < plan_.steps.size()) {
    out.push_back(current_prompt());
    return;
  }
  runs_[run_].complete = true;
  step_ = 0;
  if (++run_ >= runs_.size()) {
    run_ = runs_.size() - 1;
    waiting_ = Waiting::kDone;
    out.push_back("rehearsal complete: " + std::to_string(runs_.size()) + " run(s)");
    return;
  }
  waiting_ = runs_[run_].name == "recenter"  ? Waiting::kRecenter
             : runs_[run_].name == "restart" ? Waiting::kRestart
                                             : Waiting::kCapture;
  out.push_back(current_prompt());
}

}  // namespace tether

#include "services/planner/trajectory.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>

namespace tether {

Trajectory::Trajectory(const std::vector<Eigen::VectorXd>& waypoints, const Eigen::VectorXd& max_velocity,
                       const Eigen::VectorXd& max_acceleration) {
  if (waypoints.empty()) throw std::invalid_argument("trajectory: no waypoints");
  if ((max_velocity.array() <= 0).any() || (max_acceleration.array() <= 0).any())
    throw std::invalid_argument("trajectory: velocity and acceleration limits must be positive");
  points_.push_back(waypoints.front());
  for (size_t i = 1; i < waypoints.size(); ++i)
    if ((waypoints[i] - points_.back()).cwiseAbs().maxCoeff() > 1e-12) points_.push_back(waypoints[i]);
  double t = 0;
  for (size_t i = 0; i + 1 < points_.size(); ++i) {
    const Eigen::VectorXd d = (points_[i + 1] - points_[i]).cwiseAbs();
    Segment s{};
    s.sd_max = std::numeric_limits<double>::infinity();
    s.sdd_max = std::numeric_limits<double>::infinity();
    for (int j = 0; j < d.size(); ++j) {
      if (d[j] <= 0) continue;
      s.sd_max = std::min(s.sd_max, max_velocity[j] / d[j]);
      s.sdd_max = std::min(s.sdd_max, max_acceleration[j] / d[j]);
    }
    // Trapezoid over s in [0,1]: accelerate to sd_max, cruise, decelerate; a triangle when the
    // segment is too short to reach sd_max.
    const double t_acc_full = s.sd_max / s.sdd_max;
    if (s.sdd_max * t_acc_full * t_acc_full >= 1.0) {
      s.t_acc = std::sqrt(1.0 / s.sdd_max);
      s.t_flat = 0;
      s.sd_max = s.sdd_max * s.t_acc;
    } else {
      s.t_acc = t_acc_full;
      s.t_flat = (1.0 - s.sdd_max * s.t_acc * s.t_acc) / s.sd_max;
    }
    s.duration = 2 * s.t_acc + s.t_flat;
    segs_.push_back(s);
    t += s.duration;
    ends_.push_back(t);
  }
}

int Trajectory::segment_at(double t) const {
  for (size_t i = 0; i < ends_.size(); ++i)
    if (t < ends_[i]) return static_cast<int>(i);
  return std::max(0, static_cast<int>(ends_.size()) - 1);
}

Trajectory::Sample Trajectory::at(double t) const {
  const int n = static_cast<int>(points_.front().size());
  Sample out{points_.back(), Eigen::VectorXd::Zero(n), Eigen::VectorXd::Zero(n)};
  if (segs_.empty() || t >= duration()) return out;
  t = std::max(0.0, t);
  const int i = segment_at(t);
  const Segment& s = segs_[static_cast<size_t>(i)];
  const double local = t - (i == 0 ? 0 : ends_[static_cast<size_t>(i - 1)]);
  double p, v, a;  // path parameter, its rate and acceleration
  if (local < s.t_acc) {
    p = 0.5 * s.sdd_max * local * local;
    v = s.sdd_max * local;
    a = s.sdd_max;
  } else if (local < s.t_acc + s.t_flat) {
    p = 0.5 * s.sdd_max * s.t_acc * s.t_acc + s.sd_max * (local - s.t_acc);
    v = s.sd_max;
    a = 0;
  } else {
    const double r = std::max(0.0, s.duration - local);  // time left
    p = 1.0 - 0.5 * s.sdd_max * r * r;
    v = s.sdd_max * r;
    a = -s.sdd_max;
  }
  const Eigen::VectorXd d = points_[static_cast<size_t>(i) + 1] - points_[static_cast<size_t>(i)];
  out.position = points_[static_cast<size_t>(i)] + std::clamp(p, 0.0, 1.0) * d;
  out.velocity = v * d;
  out.acceleration = a * d;
  return out;
}

}  // namespace tether

#pragma once
// Time parameterization of a joint-space polyline: on every segment, all joints move together
// along the straight line (one path parameter s in [0,1]) with a trapezoidal (or triangular)
// profile of s that starts and ends at rest, as fast as the tightest joint's velocity and
// acceleration limits allow. The arm therefore stops at every vertex: simpler and slower than
// time-optimal parameterization along a blended path (TOTG, Kunz & Stilman 2012), but the path
// followed is exactly the planned polyline (no blend leaves it), and a joint never exceeds its
// limits. After shortcutting a path has few vertices (tether-bench-planner prints how many).
#include <Eigen/Dense>
#include <vector>

namespace tether {

class Trajectory {
 public:
  struct Sample {
    Eigen::VectorXd position, velocity, acceleration;
  };
  // max_velocity and max_acceleration per joint (> 0). waypoints: at least one; repeated
  // neighbours are merged.
  Trajectory(const std::vector<Eigen::VectorXd>& waypoints, const Eigen::VectorXd& max_velocity,
             const Eigen::VectorXd& max_acceleration);

  double duration() const { return ends_.empty() ? 0 : ends_.back(); }
  Sample at(double t) const;  // clamped to [0, duration]
  // The vertex the trajectory rests at time t (or just reached), and whether t is at rest there.
  int segment_at(double t) const;
  int segments() const { return static_cast<int>(segs_.size()); }
  const std::vector<Eigen::VectorXd>& waypoints() const { return points_; }
  double segment_end(int i) const { return ends_[static_cast<size_t>(i)]; }

 private:
  struct Segment {
    double sd_max, sdd_max;  // path parameter limits for this segment
    double t_acc, t_flat;    // acceleration (= deceleration) and cruise durations
    double duration;
  };
  std::vector<Eigen::VectorXd> points_;
  std::vector<Segment> segs_;
  std::vector<double> ends_;  // cumulative end time of each segment
};

}  // namespace tether

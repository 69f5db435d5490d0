#pragma once
// The One Euro filter (Casiez, Roussel, Vogel, CHI 2012): a low-pass whose cutoff rises with
// speed, so a hand at rest is smoothed hard and a moving hand lags little. Position uses the
// norm of the velocity for the cutoff (one alpha for all axes, so the direction is kept);
// orientation slerps with the cutoff driven by the angular speed.
#include <Eigen/Geometry>
#include <cmath>

namespace tether {

struct OneEuroParams {
  double min_cutoff_hz = 1.0;  // smoothing at rest (lower = smoother, more lag)
  double beta = 0.5;           // cutoff growth per unit of speed (m/s or rad/s)
  double d_cutoff_hz = 1.0;    // smoothing of the speed estimate
};

inline double one_euro_alpha(double cutoff_hz, double dt) {
  const double tau = 1.0 / (2.0 * M_PI * cutoff_hz);
  return 1.0 / (1.0 + tau / dt);
}

class OneEuroPose {
 public:
  OneEuroPose(OneEuroParams position = {}, OneEuroParams rotation = {1.0, 0.3, 1.0}) : pp_(position), rp_(rotation) {}
  void reset(const Eigen::Vector3d& p, const Eigen::Quaterniond& q) {
    p_ = p;
    q_ = q;
    dp_ = 0;
    dq_ = 0;
    started_ = true;
  }
  bool started() const { return started_; }
  // dt in seconds (> 0). Returns the filtered pose.
  void filter(const Eigen::Vector3d& p, Eigen::Quaterniond q, double dt) {
    if (!started_ || !(dt > 0)) {
      reset(p, q);
      return;
    }
    if (q.dot(q_) < 0) q.coeffs() *= -1;  // same hemisphere
    const double speed = (p - p_).norm() / dt;
    dp_ += one_euro_alpha(pp_.d_cutoff_hz, dt) * (speed - dp_);
    const double a = one_euro_alpha(pp_.min_cutoff_hz + pp_.beta * dp_, dt);
    p_ += a * (p - p_);
    const double ang_speed = q_.angularDistance(q) / dt;
    dq_ += one_euro_alpha(rp_.d_cutoff_hz, dt) * (ang_speed - dq_);
    const double ar = one_euro_alpha(rp_.min_cutoff_hz + rp_.beta * dq_, dt);
    q_ = q_.slerp(ar, q).normalized();
  }
  const Eigen::Vector3d& position() const { return p_; }
  const Eigen::Quaterniond& orientation() const { return q_; }

 private:
  OneEuroParams pp_, rp_;
  Eigen::Vector3d p_ = Eigen::Vector3d::Zero();
  Eigen::Quaterniond q_ = Eigen::Quaterniond::Identity();
  double dp_ = 0, dq_ = 0;
  bool started_ = false;
};

}  // namespace tether

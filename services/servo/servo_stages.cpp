#include "services/servo/servo_stages.hpp"

#include <algorithm>
#include <cmath>

namespace tether::servo {

namespace {
// lambda^2 of the damped least squares: damping_min^2, plus up to damping_max^2 as the smallest
// singular value falls under damping_sigma.
double damping_squared(double smin, double damping_min, double damping_max, double damping_sigma) {
  double lambda2 = damping_min * damping_min;
  if (smin < damping_sigma) {
    const double r = smin / damping_sigma;
    lambda2 += (1.0 - r * r) * damping_max * damping_max;
  }
  return lambda2;
}
}  // namespace

Twist pose_error_twist(const Eigen::Isometry3d& tcp, const Eigen::Isometry3d& target, double linear_gain, double angular_gain,
                       double max_linear_m_s, double max_angular_rad_s) {
  Eigen::Vector3d v = linear_gain * (target.translation() - tcp.translation());
  const Eigen::AngleAxisd err_R(target.linear() * tcp.linear().transpose());
  Eigen::Vector3d w = angular_gain * err_R.angle() * err_R.axis();
  if (v.norm() > max_linear_m_s) v *= max_linear_m_s / v.norm();
  if (w.norm() > max_angular_rad_s) w *= max_angular_rad_s / w.norm();
  Twist twist;
  twist << v, w;
  return twist;
}

double task_error(const Eigen::Isometry3d& target, const Eigen::Isometry3d& tcp) {
  return (target.translation() - tcp.translation()).norm() +
         0.1 * Eigen::AngleAxisd(target.linear() * tcp.linear().transpose()).angle();
}

double condition_number(const Eigen::VectorXd& s) {
  return s[s.size() - 1] > 1e-12 ? s[0] / s[s.size() - 1] : 1e12;
}

JacobianGram::JacobianGram(const Eigen::MatrixXd& J, bool with_vectors) : J_(J), wide_(J.cols() >= 6) {
  const int k = wide_ ? 6 : static_cast<int>(J.cols());
  const int options = with_vectors ? Eigen::ComputeEigenvectors : Eigen::EigenvaluesOnly;
  if (wide_) {
    using Matrix6d = Eigen::Matrix<double, 6, 6>;
    const Matrix6d G = J * J.transpose();
    Eigen::SelfAdjointEigenSolver<Matrix6d> es(G, options);
    lambda_ = es.eigenvalues();
    if (with_vectors) vectors_ = es.eigenvectors();
  } else {
    const Eigen::MatrixXd G = J.transpose() * J;
    Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> es(G, options);
    lambda_ = es.eigenvalues();
    if (with_vectors) vectors_ = es.eigenvectors();
  }
  sigma_.resize(k);
  for (int i = 0; i < k; ++i) sigma_[i] = std::sqrt(std::max(lambda_[k - 1 - i], 0.0));
}

// With J = U S V^T: V S (S^2 + l^2)^-1 U^T dx = J^T U (S^2 + l^2)^-1 U^T dx (wide), or
// V (S^2 + l^2)^-1 V^T J^T dx (narrow); the SVD's answer without the SVD.
Eigen::VectorXd JacobianGram::damped_least_squares(const Twist& dx, double damping_min, double damping_max,
                                                   double damping_sigma) const {
  const double lambda2 = damping_squared(sigma_[sigma_.size() - 1], damping_min, damping_max, damping_sigma);
  const Eigen::VectorXd inv = (lambda_.array() + lambda2).inverse();
  if (wide_) return J_.transpose() * (vectors_ * (inv.asDiagonal() * (vectors_.transpose() * dx)));
  return vectors_ * (inv.asDiagonal() * (vectors_.transpose() * (J_.transpose() * dx)));
}

double singularity_scale(double condition, double slow, double halt) {
  if (condition <= slow) return 1.0;
  return std::clamp((halt - condition) / (halt - slow), 0.0, 1.0);
}

Eigen::VectorXd without_uphill_component(const Eigen::VectorXd& dq, const Eigen::VectorXd& grad) {
  Eigen::VectorXd free = dq;
  const double g2 = grad.squaredNorm();
  if (g2 > 0 && std::isfinite(g2) && dq.dot(grad) > 0) free -= (dq.dot(grad) / g2) * grad;
  return free;
}

std::vector<Eigen::VectorXd> null_probe_directions(const Eigen::MatrixXd& V, const Eigen::VectorXd& sig, double damping_sigma) {
  const int last = static_cast<int>(sig.size()) - 1;
  std::vector<Eigen::VectorXd> dirs;
  const Eigen::VectorXd v1 = V.col(last);
  dirs.push_back(v1);
  dirs.push_back(-v1);
  if (last >= 1 && sig[last - 1] < damping_sigma) {
    const Eigen::VectorXd v2 = V.col(last - 1);
    for (double a : {1.0, -1.0})
      for (double b : {1.0, -1.0}) dirs.push_back((a * v1 + b * v2).normalized());
    dirs.push_back(v2);
    dirs.push_back(-v2);
  }
  return dirs;
}

double limit_velocity_uniformly(Eigen::VectorXd& v, const std::vector<JointLimits>& limits, double velocity_scale) {
  double s = 1.0;
  for (int i = 0; i < v.size(); ++i) {
    const double vmax = limits[static_cast<size_t>(i)].velocity * velocity_scale;
    if (std::abs(v[i]) > vmax) s = std::min(s, vmax / std::abs(v[i]));
  }
  v *= s;
  return s;
}

bool cap_joint_velocities(Eigen::VectorXd& v, const std::vector<JointLimits>& limits, double velocity_scale, double& scale) {
  bool limited = false;
  for (int i = 0; i < v.size(); ++i) {
    const double vmax = limits[static_cast<size_t>(i)].velocity * velocity_scale;
    if (std::abs(v[i]) > vmax) {
      scale *= vmax / std::abs(v[i]);
      v *= vmax / std::abs(v[i]);
      limited = true;
    }
  }
  return limited;
}

double collision_scale(const std::vector<double>& d_now, const std::vector<double>& d_next, const std::vector<double>& stop_m,
                       double slow_band_m, double edge_approach_m, size_t& nearest) {
  double s_col = 1.0;
  nearest = 0;
  for (size_t k = 0; k < d_now.size(); ++k) {
    if (d_now[k] < d_now[nearest]) nearest = k;
    // Moving away or parallel is free. The epsilon keeps a pair at constant distance (noise in the
    // last digits) from flickering into "approaching" and throttling every other cycle.
    const double approach = d_now[k] - d_next[k];
    if (approach <= 1e-7) continue;
    const double room = d_now[k] - stop_m[k];
    if (room >= slow_band_m) continue;  // outside the band: free (the step's motion is inside the exact band)
    // At most edge x room / band of approach this step: below the band's edge by the room left.
    const double allowed = edge_approach_m * std::max(room, 0.0) / slow_band_m;
    s_col = std::min(s_col, std::min(1.0, allowed / approach));
  }
  return s_col;
}

double joint_margin_stage(Eigen::VectorXd& dq, const Eigen::VectorXd& q, const std::vector<JointLimits>& limits,
                          double margin_rad) {
  double s_jl = 1.0;
  for (int i = 0; i < dq.size(); ++i) {
    const auto& lim = limits[static_cast<size_t>(i)];
    if (lim.continuous || dq[i] == 0.0) continue;
    const double room = dq[i] > 0 ? lim.upper - q[i] : q[i] - lim.lower;
    if (room < margin_rad) {
      const double s = std::max(room, 0.0) / std::max(margin_rad, 1e-12);
      dq[i] *= s;
      s_jl = std::min(s_jl, s);
    }
    const double next = std::clamp(q[i] + dq[i], lim.lower, lim.upper);
    dq[i] = next - q[i];
  }
  return s_jl;
}

double limit_acceleration(Eigen::VectorXd& v_out, const Eigen::VectorXd& v_prev, const Eigen::VectorXd& q,
                          const std::vector<JointLimits>& limits, double max_accel_rad_s2, double dt) {
  double s_acc = 1.0;
  if (!(v_out.norm() > v_prev.norm())) return s_acc;  // slowing down and stopping are never delayed
  const Eigen::VectorXd dv = v_out - v_prev;
  for (int i = 0; i < v_out.size(); ++i)
    if (std::abs(dv[i]) > max_accel_rad_s2 * dt) s_acc = std::min(s_acc, max_accel_rad_s2 * dt / std::abs(dv[i]));
  v_out = v_prev + s_acc * dv;
  for (int i = 0; i < v_out.size(); ++i) {  // the blend must not step past a limit either
    const auto& lim = limits[static_cast<size_t>(i)];
    if (!lim.continuous) v_out[i] = std::clamp(q[i] + v_out[i] * dt, lim.lower, lim.upper) / dt - q[i] / dt;
  }
  return s_acc;
}

void drift_bounded_update(Eigen::VectorXd& q_cmd, const Eigen::VectorXd& dq, const Eigen::VectorXd& q_meas,
                          const std::vector<JointLimits>& limits, double velocity_scale, double drift_bound_rad, double dt) {
  for (int i = 0; i < q_cmd.size(); ++i) {
    const double vmax_step = limits[static_cast<size_t>(i)].velocity * velocity_scale * dt;
    const double next = std::clamp(q_cmd[i] + dq[i], q_meas[i] - drift_bound_rad, q_meas[i] + drift_bound_rad);
    q_cmd[i] += std::clamp(next - q_cmd[i], -vmax_step, vmax_step);
  }
}

}  // namespace tether::servo

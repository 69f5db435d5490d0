#pragma once
// The servo's stages as pure functions, in the order Servo::step applies them (MoveIt Servo's
// utils/common.hpp is the model): each takes the step so far and returns it limited, with the
// scale it applied, so each can be tested alone (tests/services/test_servo_stages.cpp).
#include <Eigen/Dense>
#include <Eigen/Geometry>

#include <vector>

#include "common/robot/robot_model.hpp"

namespace tether::servo {

using Twist = Eigen::Matrix<double, 6, 1>;

// Pose error at the commanded TCP -> twist (linear; angular as axis * angle), each part capped
// at its speed, its direction kept.
Twist pose_error_twist(const Eigen::Isometry3d& tcp, const Eigen::Isometry3d& target, double linear_gain, double angular_gain,
                       double max_linear_m_s, double max_angular_rad_s);

// How far a TCP pose is from the target, for comparing candidate steps: metres plus 0.1 m per
// radian of rotation error.
double task_error(const Eigen::Isometry3d& target, const Eigen::Isometry3d& tcp);

// The condition number from singular values (largest / smallest); 1e12 when the smallest is 0.
double condition_number(const Eigen::VectorXd& singular_values);

// Damped least squares: the damping grows from damping_min as the smallest singular value falls
// under damping_sigma (to damping_max at 0). The singular values and the step a Jacobi SVD of the
// 6 x n Jacobian would give (the test holds it to one), from one fixed-size symmetric eigen-decomposition of its Gram matrix (J
// J^T, 6 x 6; J^T J when the arm has fewer than 6 joints): the servo's every cycle. The squared singular values lose nothing the
// servo uses (it damps below 0.05 and halts at a condition of 30); the probe out of an exact singularity, which needs the
// joint-space null directions, keeps the SVD.
class JacobianGram {
 public:
  explicit JacobianGram(const Eigen::MatrixXd& J, bool with_vectors = true);
  // Descending, min(6, n) of them, as JacobiSVD::singularValues().
  const Eigen::VectorXd& singular_values() const { return sigma_; }
  Eigen::VectorXd damped_least_squares(const Twist& dx, double damping_min, double damping_max, double damping_sigma) const;

 private:
  Eigen::MatrixXd J_;        // a copy: KDL's 6 x n Jacobian binds to a temporary MatrixXd
  bool wide_;                // n >= 6: the Gram matrix is J J^T
  Eigen::VectorXd lambda_;   // its eigenvalues, ascending
  Eigen::MatrixXd vectors_;  // and eigenvectors (columns)
  Eigen::VectorXd sigma_;
};

// The singularity stage's scale: 1 below `slow`, 0 at `halt`, linear between.
double singularity_scale(double condition, double slow, double halt);

// dq without its component along grad when it moves up grad (what raises the condition number).
Eigen::VectorXd without_uphill_component(const Eigen::VectorXd& dq, const Eigen::VectorXd& grad);

// Near-null joint directions to probe out of an exact singularity: +-v for the least singular
// direction and, at a double singularity (the next singular value also under damping_sigma),
// +-v for the next one and the four +-/+- combinations.
std::vector<Eigen::VectorXd> null_probe_directions(const Eigen::MatrixXd& V, const Eigen::VectorXd& singular_values,
                                                   double damping_sigma);

// Scales v down uniformly until every joint is within velocity * velocity_scale; returns the scale.
double limit_velocity_uniformly(Eigen::VectorXd& v, const std::vector<JointLimits>& limits, double velocity_scale);

// The final step's velocity cap, joint by joint: each joint over velocity * velocity_scale scales
// the whole step down to its limit, and `scale` accumulates the factors. Returns whether any did.
bool cap_joint_velocities(Eigen::VectorXd& v, const std::vector<JointLimits>& limits, double velocity_scale, double& scale);

// Collision stage, a velocity damper: for each pair its distance now, after the step, and its
// stop distance. Pairs moving apart (or parallel, within 1e-7 m) are free; inside the slow band an
// approaching pair may close by at most edge_approach_m x (d - stop) / slow_band this step (the
// allowed approach speed falls linearly to 0 at the stop, so the distance converges to the stop
// and never crosses it); the step is scaled just enough for that. A motion that barely closes a
// pair keeps its speed. Returns the scale and the index of the nearest pair now.
double collision_scale(const std::vector<double>& d_now, const std::vector<double>& d_next, const std::vector<double>& stop_m,
                       double slow_band_m, double edge_approach_m, size_t& nearest);

// Joint position margins: a joint moving into its last `margin_rad` slows in proportion to the
// room left, and no step passes a limit; moving out is free. Returns the smallest scale.
double joint_margin_stage(Eigen::VectorXd& dq, const Eigen::VectorXd& q, const std::vector<JointLimits>& limits,
                          double margin_rad);

// Speeding up only: the change of velocity limited to max_accel * dt per joint (uniformly, so
// its direction is kept), and the blend kept inside the joint limits. Returns the scale.
double limit_acceleration(Eigen::VectorXd& v, const Eigen::VectorXd& v_prev, const Eigen::VectorXd& q,
                          const std::vector<JointLimits>& limits, double max_accel_rad_s2, double dt);

// The commanded state's update: at most drift_bound from the measured state, and no joint moved
// faster than its velocity limit by the correction.
void drift_bounded_update(Eigen::VectorXd& q_cmd, const Eigen::VectorXd& dq, const Eigen::VectorXd& q_meas,
                          const std::vector<JointLimits>& limits, double velocity_scale, double drift_bound_rad, double dt);

}  // namespace tether::servo

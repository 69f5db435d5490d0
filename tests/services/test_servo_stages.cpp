// The servo's stages one by one (services/servo/servo_stages.hpp): each limit does what its
// comment says on inputs chosen so that a wrong stage gives a different number.
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "services/servo/servo_stages.hpp"

using namespace tether;
using namespace tether::servo;

namespace {
std::vector<JointLimits> limits(int n, double lower = -1, double upper = 1, double velocity = 2) {
  std::vector<JointLimits> l;
  for (int i = 0; i < n; ++i) {
    std::string name = "j";  // not "j" + std::string&&: GCC 12 flags that with a false -Wrestrict
    name += std::to_string(i);
    l.push_back({name, lower, upper, velocity, 10, false});
  }
  return l;
}
Eigen::VectorXd vec(std::initializer_list<double> v) {
  Eigen::VectorXd x(static_cast<Eigen::Index>(v.size()));
  int i = 0;
  for (double d : v) x[i++] = d;
  return x;
}
}  // namespace

TEST(ServoStages, PoseErrorTwistIsTheGainTimesTheErrorCappedWithItsDirectionKept) {
  Eigen::Isometry3d tcp = Eigen::Isometry3d::Identity(), target = Eigen::Isometry3d::Identity();
  target.translation() = Eigen::Vector3d(0.01, 0, 0);
  target.linear() = Eigen::AngleAxisd(0.1, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  Twist t = pose_error_twist(tcp, target, 8, 8, 0.5, 2.0);
  EXPECT_NEAR(t[0], 0.08, 1e-12);
  EXPECT_NEAR(t[5], 0.8, 1e-12);
  EXPECT_NEAR(t.segment<2>(1).norm() + t.segment<2>(3).norm(), 0, 1e-12);
  target.translation() = Eigen::Vector3d(0.3, 0.4, 0);  // 0.5 m away: 4 m/s uncapped
  t = pose_error_twist(tcp, target, 8, 8, 0.5, 2.0);
  EXPECT_NEAR(t.head<3>().norm(), 0.5, 1e-12);
  EXPECT_NEAR(t[0] / t[1], 0.75, 1e-12) << "capped, not clipped per axis";
}

TEST(ServoStages, TaskErrorCountsATenthOfAMetrePerRadian) {
  Eigen::Isometry3d tcp = Eigen::Isometry3d::Identity(), target = Eigen::Isometry3d::Identity();
  target.translation() = Eigen::Vector3d(0, 0.03, 0);
  target.linear() = Eigen::AngleAxisd(0.2, Eigen::Vector3d::UnitX()).toRotationMatrix();
  EXPECT_NEAR(task_error(target, tcp), 0.05, 1e-12);
}

TEST(ServoStages, ConditionNumberAndTheDampingThatGrowsNearASingularity) {
  EXPECT_DOUBLE_EQ(condition_number(vec({3, 2, 1})), 3);
  EXPECT_DOUBLE_EQ(condition_number(vec({3, 2, 0})), 1e12);
  Eigen::MatrixXd J = Eigen::MatrixXd::Identity(6, 6);
  Twist dx;
  dx << 1, 2, 3, 4, 5, 6;
  EXPECT_NEAR((JacobianGram(J).damped_least_squares(dx, 0, 0.08, 0.05) - dx).norm(), 0, 1e-12) << "no damping: the exact inverse";
  J(5, 5) = 1e-4;  // one direction nearly lost
  const Eigen::VectorXd dq = JacobianGram(J).damped_least_squares(dx, 0.005, 0.08, 0.05);
  EXPECT_LT(std::abs(dq[5]), 0.2) << "the undamped answer would be 60000";
  EXPECT_NEAR(dq[0], 1.0 / (1 + 0.005 * 0.005 + (1 - 4e-6) * 0.0064), 1e-6) << "the damping applies to every direction";
}

TEST(ServoStages, SingularityScaleIsOneBelowSlowZeroAtHaltLinearBetween) {
  EXPECT_EQ(singularity_scale(10, 17, 30), 1.0);
  EXPECT_EQ(singularity_scale(17, 17, 30), 1.0);
  EXPECT_NEAR(singularity_scale(23.5, 17, 30), 0.5, 1e-12);
  EXPECT_EQ(singularity_scale(30, 17, 30), 0.0);
  EXPECT_EQ(singularity_scale(1e12, 17, 30), 0.0);
}

TEST(ServoStages, OnlyTheUphillComponentIsRemoved) {
  const Eigen::VectorXd grad = vec({1, 0, 0});
  const Eigen::VectorXd up = without_uphill_component(vec({0.5, 0.2, 0}), grad);
  EXPECT_NEAR(up.dot(grad), 0, 1e-15);
  EXPECT_NEAR(up[1], 0.2, 1e-15);
  EXPECT_EQ(without_uphill_component(vec({-0.5, 0.2, 0}), grad), vec({-0.5, 0.2, 0})) << "downhill is kept whole";
  EXPECT_EQ(without_uphill_component(vec({0.5, 0.2, 0}), vec({0, 0, 0})), vec({0.5, 0.2, 0}));
}

TEST(ServoStages, ProbeDirectionsAreTheNullDirectionsAndTheirCombinationsAtADoubleSingularity) {
  const Eigen::MatrixXd V = Eigen::MatrixXd::Identity(3, 3);
  auto single = null_probe_directions(V, vec({1, 0.5, 1e-6}), 0.05);
  ASSERT_EQ(single.size(), 2u);
  EXPECT_EQ(single[0], vec({0, 0, 1}));
  EXPECT_EQ(single[1], vec({0, 0, -1}));
  auto twice = null_probe_directions(V, vec({1, 0.01, 1e-6}), 0.05);
  ASSERT_EQ(twice.size(), 8u);
  for (const auto& d : twice) EXPECT_NEAR(d.norm(), 1, 1e-12);
  EXPECT_NEAR(twice[2][1], std::sqrt(0.5), 1e-12);
}

TEST(ServoStages, VelocityLimitsUniformKeepsDirectionPerJointCapAccumulates) {
  Eigen::VectorXd v = vec({4, 1, -0.5});
  EXPECT_NEAR(limit_velocity_uniformly(v, limits(3), 0.5), 0.25, 1e-15);  // vmax = 1
  EXPECT_NEAR(v[0], 1, 1e-15);
  EXPECT_NEAR(v[1], 0.25, 1e-15);
  Eigen::VectorXd w = vec({0.5, 0.2});
  EXPECT_EQ(limit_velocity_uniformly(w, limits(2), 0.5), 1.0);
  double scale = 0.5;
  Eigen::VectorXd u = vec({3, 0.5});
  EXPECT_TRUE(cap_joint_velocities(u, limits(2), 0.5, scale));
  EXPECT_NEAR(u[0], 1, 1e-15);
  EXPECT_NEAR(scale, 0.5 / 3, 1e-15) << "the factors multiply into the scale already there";
  double untouched = 1;
  EXPECT_FALSE(cap_joint_velocities(w, limits(2), 0.5, untouched));
  EXPECT_EQ(untouched, 1.0);
}

TEST(ServoStages, CollisionScaleFreesRecedingPairsSlowsApproachingOnesAndNeverCrossesTheStop) {
  size_t nearest = 99;
  const double edge = 0.001;  // [m per step] approach allowed at the band's edge (0.5 m/s x 2 ms)
  // pair 0 recedes from 1 cm; pair 1 approaches 1 mm a step from stop + half the band; pair 2 is far.
  EXPECT_NEAR(collision_scale({0.01, 0.025 + 0.005, 0.5}, {0.02, 0.029, 0.49}, {0.005, 0.005, 0.005}, 0.05, edge, nearest), 0.5,
              1e-12);
  EXPECT_EQ(nearest, 0u) << "the nearest pair is reported even when it is free";
  // A step that would cross the stop distance is cut well before it.
  EXPECT_NEAR(collision_scale({0.0055}, {0.0045}, {0.005}, 0.05, edge, nearest), 0.01, 1e-9);
  // Constant distance up to noise is not approaching.
  EXPECT_EQ(collision_scale({0.006}, {0.006 - 1e-8}, {0.005}, 0.05, edge, nearest), 1.0);
}

// The velocity damper: what is limited is the approach speed, to edge x (d - stop) / band, not
// the whole motion. A motion that barely closes a pair (a wrist pair sitting in the band at
// home, passed nearly parallel) keeps its speed; the old rule scaled it by (d - stop) / band
// however slowly it approached (arm7's link5:link7 at 43 mm: every step slowed to 0.66,
// tether-bench-step). Iterated at full request, the distance converges to the stop, never past.
TEST(ServoStages, CollisionScaleLimitsTheApproachSpeedNotTheMotionAndConvergesToTheStop) {
  size_t nearest = 0;
  const double stop = 0.01, band = 0.05, edge = 0.001;
  EXPECT_EQ(collision_scale({0.043}, {0.043 - 2e-6}, {stop}, band, edge, nearest), 1.0) << "1 mm/s of approach is not slowed";
  for (double d : {0.011, 0.02, 0.035, 0.059})
    for (double request : {1e-6, 1e-4, 1e-3, 5e-3}) {
      const double s = collision_scale({d}, {d - request}, {stop}, band, edge, nearest);
      EXPECT_LE(s * request, edge * (d - stop) / band + 1e-15) << d << " " << request;
      EXPECT_TRUE(s == 1.0 || s * request >= edge * (d - stop) / band - 1e-15) << "slowed more than needed at " << d;
    }
  double d = 0.06;
  for (int k = 0; k < 5000; ++k) d -= collision_scale({d}, {d - 0.004}, {stop}, band, edge, nearest) * 0.004;
  EXPECT_GT(d, stop);
  EXPECT_LT(d, stop + 1e-6) << "it must still get there";
}

TEST(ServoStages, JointMarginsSlowIntoALimitAndNeverPastItMovingOutIsFree) {
  Eigen::VectorXd dq = vec({0.01, -0.01, 0.5});
  const Eigen::VectorXd q = vec({0.95, 0.95, 0.7});
  const double s = joint_margin_stage(dq, q, limits(3), 0.1);
  EXPECT_NEAR(dq[0], 0.01 * 0.5, 1e-12) << "half the margin left: half the step";
  EXPECT_NEAR(dq[1], -0.01, 1e-15) << "moving out of the margin is free";
  EXPECT_NEAR(q[2] + dq[2], 1.0, 1e-12) << "clamped at the limit";
  EXPECT_NEAR(s, 0.5, 1e-12);
}

TEST(ServoStages, AccelerationLimitsSpeedingUpOnly) {
  const Eigen::VectorXd q = vec({0, 0});
  Eigen::VectorXd slower = vec({0.1, 0}), v_prev = vec({1, 0});
  EXPECT_EQ(limit_acceleration(slower, v_prev, q, limits(2), 5, 0.002), 1.0);
  EXPECT_EQ(slower, vec({0.1, 0})) << "stopping is never delayed";
  Eigen::VectorXd faster = vec({1, 1});
  const double s = limit_acceleration(faster, vec({0, 0}), q, limits(2), 5, 0.002);
  EXPECT_NEAR(s, 0.01, 1e-12);
  EXPECT_NEAR(faster[0], 0.01, 1e-12);
  EXPECT_NEAR(faster[1], 0.01, 1e-12);
}

TEST(ServoStages, TheCommandFollowsAMeasuredJumpNoFasterThanTheVelocityLimit) {
  Eigen::VectorXd q_cmd = vec({0, 0});
  drift_bounded_update(q_cmd, vec({0, 0.001}), vec({0.5, 0}), limits(2), 0.5, 0.05, 0.002);
  EXPECT_NEAR(q_cmd[0], 0.002, 1e-15) << "1 rad/s x 2 ms toward the jumped state, not 0.45 rad";
  EXPECT_NEAR(q_cmd[1], 0.001, 1e-15);
  Eigen::VectorXd ahead = vec({0.0});
  drift_bounded_update(ahead, vec({0.002}), vec({-0.0495}), limits(1), 0.5, 0.05, 0.002);
  EXPECT_NEAR(ahead[0], 0.0005, 1e-12) << "no further than the drift bound ahead of the measured state";
}

namespace {
// The textbook form, for reference: V S / (S^2 + l^2) U^T dx through a Jacobi SVD, with the
// servo's damping law written out again.
Eigen::VectorXd svd_damped_least_squares(const Eigen::MatrixXd& J, const Twist& dx, double damping_min, double damping_max,
                                         double damping_sigma) {
  const Eigen::JacobiSVD<Eigen::MatrixXd> svd(J, Eigen::ComputeThinU | Eigen::ComputeThinV);
  const Eigen::VectorXd sig = svd.singularValues();
  const double smin = sig[sig.size() - 1];
  double lambda2 = damping_min * damping_min;
  if (smin < damping_sigma) lambda2 += (1.0 - (smin / damping_sigma) * (smin / damping_sigma)) * damping_max * damping_max;
  Eigen::VectorXd sinv(sig.size());
  for (int i = 0; i < sig.size(); ++i) sinv[i] = sig[i] / (sig[i] * sig[i] + lambda2);
  return svd.matrixV() * sinv.asDiagonal() * svd.matrixU().transpose() * dx;
}
}  // namespace

// The servo's per-cycle decomposition must give what the Jacobi SVD gives: singular values and the
// damped least-squares step, for wide (7 joints), square (6) and narrow (5) arms, well
// conditioned and one direction from lost, damped and not.
TEST(ServoStages, TheGramDecompositionAgreesWithTheJacobiSvd) {
  std::mt19937 rng(7);
  std::normal_distribution<double> n01;
  for (int n : {7, 6, 5}) {
    for (int trial = 0; trial < 200; ++trial) {
      Eigen::MatrixXd J(6, n);
      for (int r = 0; r < 6; ++r)
        for (int c = 0; c < n; ++c) J(r, c) = n01(rng);
      if (trial % 2) {  // nearly singular: shrink the least singular direction to 1e-3 .. 1e-6
        Eigen::JacobiSVD<Eigen::MatrixXd> svd(J, Eigen::ComputeFullU | Eigen::ComputeFullV);
        Eigen::VectorXd s = svd.singularValues();
        s[s.size() - 1] = std::pow(10.0, -3 - trial % 4);
        Eigen::MatrixXd S = Eigen::MatrixXd::Zero(6, n);
        for (int i = 0; i < s.size(); ++i) S(i, i) = s[i];
        J = svd.matrixU() * S * svd.matrixV().transpose();
      }
      Twist dx;
      for (int i = 0; i < 6; ++i) dx[i] = n01(rng) * 0.01;
      Eigen::JacobiSVD<Eigen::MatrixXd> svd(J, Eigen::ComputeThinU | Eigen::ComputeThinV);
      const JacobianGram gram(J);
      ASSERT_EQ(gram.singular_values().size(), svd.singularValues().size());
      for (int i = 0; i < svd.singularValues().size(); ++i)
        EXPECT_NEAR(gram.singular_values()[i], svd.singularValues()[i], 1e-9 * svd.singularValues()[0]) << n << " joints";
      // Squaring costs relative precision in the least singular value (1e-9 absolute above): the
      // condition number is exact where the servo reads it (it halts at 30) and far past that
      // only needs to stay far past it.
      const double want_cond = condition_number(svd.singularValues());
      if (want_cond < 1e4)
        EXPECT_NEAR(condition_number(gram.singular_values()), want_cond, 1e-6 * want_cond);
      else
        EXPECT_GT(condition_number(gram.singular_values()), 1e3);
      for (double damping_min : {0.0, 0.005}) {
        const Eigen::VectorXd want = svd_damped_least_squares(J, dx, damping_min, 0.08, 0.05);
        const Eigen::VectorXd got = gram.damped_least_squares(dx, damping_min, 0.08, 0.05);
        EXPECT_LT((got - want).norm(), 1e-9 * (1 + want.norm())) << n << " joints, trial " << trial;
      }
      const JacobianGram values_only(J, false);
      EXPECT_NEAR(values_only.singular_values()[0], svd.singularValues()[0], 1e-9 * svd.singularValues()[0]);
    }
  }
}

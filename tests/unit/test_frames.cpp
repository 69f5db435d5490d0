#include <gtest/gtest.h>

#include <cmath>
#include <limits>

#include "common/frames.hpp"

using namespace tether;

TEST(Frames, UnitQuaternionAcceptedWithinTolerance) {
  const double q[4] = {1, 0, 0, 0};
  EXPECT_FALSE(check_quaternion_wxyz(q));
  const double slightly_off[4] = {1.0 + 0.9e-3, 0, 0, 0};
  EXPECT_FALSE(check_quaternion_wxyz(slightly_off));
}

TEST(Frames, NonUnitQuaternionRejectedWithReason) {
  const double q[4] = {0.5, 0.5, 0.5, 0.6};  // norm 1.054
  auto r = check_quaternion_wxyz(q, "pose.orientation");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->code, "non_unit_quaternion");
  EXPECT_NE(r->text.find("pose.orientation"), std::string::npos);
  EXPECT_NE(r->text.find("1.05"), std::string::npos) << r->text;
  const double zero[4] = {0, 0, 0, 0};
  EXPECT_EQ(check_quaternion_wxyz(zero)->code, "non_unit_quaternion");
}

TEST(Frames, NonFiniteBeatsEverythingElse) {
  const double q[4] = {std::numeric_limits<double>::quiet_NaN(), 0, 0, 0};
  EXPECT_EQ(check_quaternion_wxyz(q)->code, "non_finite");
  const double p[3] = {0, std::numeric_limits<double>::infinity(), 0};
  auto r = check_position(p, "target");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->code, "non_finite");
  EXPECT_NE(r->text.find("target[1]"), std::string::npos);
}

TEST(Frames, PositionOutOfRange) {
  const double p[3] = {0, 0, 250.0};
  auto r = check_position(p);
  ASSERT_TRUE(r);
  EXPECT_EQ(r->code, "out_of_range");
}

TEST(Frames, PoseRoundTripKeepsTransform) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.rotate(Eigen::AngleAxisd(1.2, Eigen::Vector3d(1, 2, 3).normalized()));
  T.pretranslate(Eigen::Vector3d(0.3, -0.1, 0.7));
  const pose_t p = to_pose(T);
  EXPECT_FALSE(check_pose(p));
  const Eigen::Isometry3d back = to_isometry(p);
  EXPECT_LT(translation_distance_m(T, back), 1e-12);
  EXPECT_LT(rotation_distance_rad(Eigen::Quaterniond(T.rotation()), Eigen::Quaterniond(back.rotation())), 1e-12);
}

TEST(Frames, QuaternionOrderIsWxyz) {
  // 90 degrees about z: w = cos(45), z = sin(45).
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.rotate(Eigen::AngleAxisd(M_PI / 2, Eigen::Vector3d::UnitZ()));
  const pose_t p = to_pose(T);
  EXPECT_NEAR(p.orientation[0], std::sqrt(0.5), 1e-12);
  EXPECT_NEAR(p.orientation[3], std::sqrt(0.5), 1e-12);
  EXPECT_NEAR(p.orientation[1], 0, 1e-12);
  // x axis maps to y.
  const Eigen::Vector3d y = to_isometry(p).linear() * Eigen::Vector3d::UnitX();
  EXPECT_NEAR(y.y(), 1.0, 1e-12);
}

TEST(Frames, RotationDistanceHandlesDoubleCover) {
  const Eigen::Quaterniond a(1, 0, 0, 0), b(-1, 0, 0, 0);
  EXPECT_NEAR(rotation_distance_rad(a, b), 0.0, 1e-12);
  const Eigen::Quaterniond c(Eigen::AngleAxisd(0.3, Eigen::Vector3d::UnitX()));
  EXPECT_NEAR(rotation_distance_rad(a, c), 0.3, 1e-12);
}

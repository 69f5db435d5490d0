// The closed-form primitive distances the collision checker answers most pairs with: never above
// the distance (FCL's GJK, itself an upper bound, is the reference), certified answers within
// 0.1 mm of it, and the textbook cases exactly.
#include <gtest/gtest.h>

#include <cmath>

#include <fcl/geometry/shape/box.h>
#include <fcl/geometry/shape/capsule.h>
#include <fcl/geometry/shape/cylinder.h>
#include <fcl/geometry/shape/sphere.h>
#include <fcl/narrowphase/distance.h>

#include "common/random.hpp"
#include "common/robot/primitive_distance.hpp"

using namespace tether;

namespace {

std::shared_ptr<fcl::CollisionGeometry<double>> random_shape(uint64_t& rng, int kind) {
  auto size = [&] { return 0.02 + 0.13 * uniform01(rng); };
  switch (kind) {
    case 0:
      return std::make_shared<fcl::Boxd>(size(), size(), size());
    case 1:
      return std::make_shared<fcl::Cylinderd>(size() / 2, size());
    case 2:
      return std::make_shared<fcl::Capsuled>(size() / 2, size());
    default:
      return std::make_shared<fcl::Sphered>(size() / 2);
  }
}

Eigen::Isometry3d random_pose(uint64_t& rng, double spread) {
  Eigen::Quaterniond r(uniform01(rng) - 0.5, uniform01(rng) - 0.5, uniform01(rng) - 0.5, uniform01(rng) - 0.5);
  r.normalize();
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = r.toRotationMatrix();
  T.translation() = spread * Eigen::Vector3d(uniform01(rng) - 0.5, uniform01(rng) - 0.5, uniform01(rng) - 0.5);
  return T;
}

double fcl_distance(const fcl::CollisionGeometry<double>* a, const Eigen::Isometry3d& Ta, const fcl::CollisionGeometry<double>* b,
                    const Eigen::Isometry3d& Tb) {
  fcl::DistanceRequestd req;
  req.gjk_solver_type = fcl::GST_INDEP;
  fcl::DistanceResultd res;
  fcl::distance(a, fcl::Transform3d(Ta.matrix()), b, fcl::Transform3d(Tb.matrix()), req, res);
  return res.min_distance;
}

}  // namespace

TEST(PrimitiveDistance, NeverAboveFclAndCertifiedAnswersAgreeWithIt) {
  uint64_t rng = 3;
  int exact = 0, apart = 0;
  for (int k = 0; k < 4000; ++k) {
    const int ka = k % 4, kb = (k / 4) % 4;
    auto ga = random_shape(rng, ka), gb = random_shape(rng, kb);
    const Eigen::Isometry3d Ta = random_pose(rng, 0.3), Tb = random_pose(rng, 0.3);
    const double f = fcl_distance(ga.get(), Ta, gb.get(), Tb);
    if (f <= 1e-4) continue;  // touching: the checker asks FCL for a penetration depth there
    ++apart;
    const PrimitiveDistance d = primitive_distance(posed(primitive_of(*ga), Ta), posed(primitive_of(*gb), Tb));
    EXPECT_LE(d.value, f + 1e-9) << "kinds " << ka << "," << kb << " sample " << k << ": a bound above the distance";
    if (d.exact) {
      ++exact;
      EXPECT_GT(d.value, 0);
      EXPECT_NEAR(d.value, f, 1e-4) << "kinds " << ka << "," << kb << " sample " << k;
      EXPECT_NEAR(d.normal.norm(), 1.0, 1e-9);
      // The separation along the reported normal is the distance (what the servo predicts with).
      EXPECT_NEAR(separation_along(posed(primitive_of(*ga), Ta), posed(primitive_of(*gb), Tb), d.normal), d.value, 1e-7);
    }
  }
  std::printf("%d random pairs apart, %d answered exactly without FCL\n", apart, exact);
  EXPECT_GT(exact, apart * 9 / 10);
}

TEST(PrimitiveDistance, TextbookCasesAreExact) {
  fcl::Boxd table(1.0, 1.0, 0.04);
  const Primitive top = posed(primitive_of(table), Eigen::Isometry3d(Eigen::Translation3d(0, 0, -0.02)));  // top face z = 0
  // A box hand 3 cm above the table, tilted 30 degrees about x: its lowest edge is the nearest.
  fcl::Boxd hand(0.08, 0.1, 0.06);
  Eigen::Isometry3d Th = Eigen::Isometry3d::Identity();
  Th.linear() = Eigen::AngleAxisd(M_PI / 6, Eigen::Vector3d::UnitX()).toRotationMatrix();
  const double low = 0.05 * std::sin(M_PI / 6) + 0.03 * std::cos(M_PI / 6);  // lowest corner below the centre
  Th.translation() = Eigen::Vector3d(0.1, 0.2, 0.03 + low);
  auto d = primitive_distance(posed(primitive_of(hand), Th), top);
  EXPECT_TRUE(d.exact);
  EXPECT_NEAR(d.value, 0.03, 1e-12);
  EXPECT_NEAR(d.normal.z(), 1.0, 1e-12) << "from the table up to the hand";

  // Two crossed cylinders side by side: axes 0.2 apart, radii 0.05 and 0.03.
  fcl::Cylinderd c1(0.05, 0.4), c2(0.03, 0.4);
  Eigen::Isometry3d T2 = Eigen::Isometry3d::Identity();
  T2.linear() = Eigen::AngleAxisd(M_PI / 2, Eigen::Vector3d::UnitX()).toRotationMatrix();
  T2.translation() = Eigen::Vector3d(0.2, 0, 0);
  d = primitive_distance(posed(primitive_of(c1), Eigen::Isometry3d::Identity()), posed(primitive_of(c2), T2));
  EXPECT_TRUE(d.exact);
  EXPECT_NEAR(d.value, 0.12, 1e-12);

  // End to end on one axis: the caps face each other 0.07 apart (a capsule bound says 0.07 - 0.08 < 0).
  Eigen::Isometry3d T3 = Eigen::Isometry3d(Eigen::Translation3d(0, 0, 0.2 + 0.07 + 0.2));
  d = primitive_distance(posed(primitive_of(c1), Eigen::Isometry3d::Identity()), posed(primitive_of(c2), T3));
  EXPECT_TRUE(d.exact);
  EXPECT_NEAR(d.value, 0.07, 1e-12);

  // Rim against rim (no closed form): a tilted cylinder's end beside another's end cap. The
  // reference is brute force: 250 000 points over the tilted one's whole surface, each one's
  // distance to the other cylinder in closed form (clamp along the axis, then radially).
  Eigen::Isometry3d T4 = Eigen::Isometry3d::Identity();
  T4.linear() = Eigen::AngleAxisd(0.7, Eigen::Vector3d::UnitY()).toRotationMatrix();
  T4.translation() = Eigen::Vector3d(0.05, 0.0, 0.38);
  d = primitive_distance(posed(primitive_of(c2), T4), posed(primitive_of(c1), Eigen::Isometry3d::Identity()));
  auto to_c1 = [](const Eigen::Vector3d& x) {  // c1: r 0.05, z in [-0.2, 0.2]
    const double r = std::hypot(x.x(), x.y()), dz = std::max(std::abs(x.z()) - 0.2, 0.0), dr = std::max(r - 0.05, 0.0);
    return std::hypot(dz, dr);
  };
  double brute = 1e9;
  const int n = 500;
  for (int i = 0; i < n; ++i) {
    const double th = 2 * M_PI * i / n;
    for (int j = 0; j <= n / 2; ++j) {
      const double u = static_cast<double>(j) / (n / 2);
      brute = std::min(brute, to_c1(T4 * Eigen::Vector3d(0.03 * std::cos(th), 0.03 * std::sin(th), -0.2 + 0.4 * u)));  // side
      brute = std::min(brute, to_c1(T4 * Eigen::Vector3d(0.03 * u * std::cos(th), 0.03 * u * std::sin(th), -0.2)));    // cap
      brute = std::min(brute, to_c1(T4 * Eigen::Vector3d(0.03 * u * std::cos(th), 0.03 * u * std::sin(th), 0.2)));     // cap
    }
  }
  ASSERT_GT(brute, 0.005) << "the test's shapes must be apart";
  EXPECT_TRUE(d.exact);
  EXPECT_LE(d.value, brute + 1e-9) << "the certified distance is a lower bound";
  EXPECT_NEAR(d.value, brute, 1e-5) << "and the distance itself (brute force samples 0.4 mm apart)";
  std::printf("rim against rim: certified %.7f m, brute force %.7f m, FCL %.7f m\n", d.value, brute,
              fcl_distance(&c2, T4, &c1, Eigen::Isometry3d::Identity()));
}

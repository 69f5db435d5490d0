// The collision checker (FCL, from the URDF and the scene) against MuJoCo (from the MJCF):
// penetration depth at a known overlap, and agreement on which pairs touch over random poses.
#include <gtest/gtest.h>

#include <map>
#include <set>

#include "common/robot/collision_checker.hpp"
#include "sim/follower/scene_obstacles.hpp"
#include "tests/sim/brute_distance.hpp"
#include "tests/sim/follower_fixture.hpp"
#include "tests/support/pingpong.hpp"

using namespace tether;
using namespace tether::testing;

namespace {

struct Scene {
  explicit Scene(const std::string& robot)
      : follower(shipped_follower_config(robot)),
        model(RobotModel::load_urdf_file(follower.robot().urdf, {follower.robot().base_link, follower.robot().tip_link})) {}
  std::set<std::string> robot_bodies() const {
    std::set<std::string> b(model.segment_links().begin(), model.segment_links().end());
    b.insert(model.base_link());
    return b;
  }
  MujocoFollower follower;
  RobotModel model;
};

void set_arm(MujocoFollower& f, const Eigen::VectorXd& q) {
  const mjModel* m = f.model();
  for (size_t i = 0; i < f.joint_names().size(); ++i)
    f.data()->qpos[m->jnt_qposadr[mj_name2id(m, mjOBJ_JOINT, f.joint_names()[i].c_str())]] = q[i];
  mj_forward(m, f.data());
}

// A pose drawn uniformly inside the joint limits.
Eigen::VectorXd random_joints(const RobotModel& model, uint64_t& rng) {
  Eigen::VectorXd q(model.num_joints());
  for (int i = 0; i < q.size(); ++i) {
    const auto& l = model.joint_limits()[i];
    q[i] = l.lower + (l.upper - l.lower) * uniform01(rng);
  }
  return q;
}

}  // namespace

TEST(CollisionChecker, SceneObstaclesAreTheStaticCollidableGeoms) {
  Scene s("arm7");
  const auto obstacles = static_obstacles(s.follower.model(), s.follower.data(), "base_link", s.robot_bodies());
  ASSERT_EQ(obstacles.size(), 1u);  // the goal zone is visual only, the cube moves
  EXPECT_EQ(obstacles[0].name, "table");
  EXPECT_NEAR(obstacles[0].pose.translation().z(), -0.02, 1e-12);
  CollisionChecker checker(s.model, obstacles);
  bool mount_disabled = false, adjacent_disabled = false;
  for (const auto& d : checker.disabled()) {
    mount_disabled = mount_disabled || d.rfind("base_link:table (touching", 0) == 0;
    adjacent_disabled = adjacent_disabled || d == "link1:link2 (adjacent)";
  }
  EXPECT_TRUE(mount_disabled) << "the base stands on the table: that pair must not be checked";
  EXPECT_TRUE(adjacent_disabled);
  for (const auto& p : checker.pairs()) EXPECT_NE(checker.pair_name(p), "base_link:table");

  Eigen::VectorXd home = Eigen::Map<const Eigen::VectorXd>(s.follower.robot().home.data(), 7);
  const CollisionReport at_home = checker.check(home);
  EXPECT_GT(at_home.min_scene_m, 0.05);
  EXPECT_GT(at_home.min_self_m, 0.0);
  // Arm laid along +x: link2's 0.06 m cylinder is 0.30 m above the table top (z = 0), and the
  // vertical link1 starts 0.1575 m above it, which makes it the nearest to the table.
  Eigen::VectorXd flat = Eigen::VectorXd::Zero(7);
  flat[1] = M_PI / 2;
  std::map<std::string, double> d;
  for (const auto& p : checker.pairs()) d[checker.pair_name(p)] = checker.pair_distance(p, flat);
  EXPECT_NEAR(d.at("link2:table"), 0.30, 1e-6);
  EXPECT_NEAR(d.at("link1:table"), 0.1575, 1e-6);
  EXPECT_NEAR(checker.check(flat).min_scene_m, 0.1575, 1e-6);
}

TEST(CollisionChecker, PenetrationDepthAgreesWithMujocoContactAtAKnownOverlap) {
  Scene s("arm7");
  Eigen::VectorXd flat = Eigen::VectorXd::Zero(7);
  flat[1] = M_PI / 2;
  const int table = mj_name2id(s.follower.model(), mjOBJ_GEOM, "table");
  const int link2 = mj_name2id(s.follower.model(), mjOBJ_GEOM, "link2_geom");
  for (double overlap : {0.002, 0.005, 0.01}) {
    // Raise the table so its top cuts `overlap` into the lowest arm cylinders (at 0.30 m).
    const_cast<mjModel*>(s.follower.model())->geom_pos[3 * table + 2] = 0.30 + overlap - 0.02;
    set_arm(s.follower, flat);
    double mj_depth = 0;
    for (int i = 0; i < s.follower.data()->ncon; ++i) {
      const mjContact& c = s.follower.data()->contact[i];
      if ((c.geom1 == table && c.geom2 == link2) || (c.geom2 == table && c.geom1 == link2)) mj_depth = std::min(mj_depth, c.dist);
    }
    const auto obstacles = static_obstacles(s.follower.model(), s.follower.data(), "base_link", s.robot_bodies());
    CollisionChecker checker(s.model, obstacles, {50, 0.99, 1});
    double fcl_depth = 0;
    for (const auto& p : checker.pairs())
      if (checker.pair_name(p) == "link2:table") fcl_depth = checker.pair_distance(p, flat);
    EXPECT_NEAR(mj_depth, -overlap, 2e-4) << "MuJoCo at overlap " << overlap;
    EXPECT_NEAR(fcl_depth, -overlap, 2e-4) << "FCL at overlap " << overlap;
    EXPECT_NEAR(fcl_depth, mj_depth, 2e-4);
  }
}

TEST(CollisionChecker, FclAndMujocoAgreeOnWhichPairsTouchOverRandomPoses) {
  for (const std::string robot : {"arm7", "arm6"}) {
    Scene s(robot);
    const auto obstacles = static_obstacles(s.follower.model(), s.follower.data(), "base_link", s.robot_bodies());
    CollisionChecker checker(s.model, obstacles);
    const mjModel* m = s.follower.model();
    auto geom_of = [&](const std::string& link) { return mj_name2id(m, mjOBJ_GEOM, (link + "_geom").c_str()); };
    uint64_t rng = 99;
    int compared = 0, touching = 0;
    for (int k = 0; k < 300; ++k) {
      const Eigen::VectorXd q = random_joints(s.model, rng);
      set_arm(s.follower, q);
      std::map<std::pair<int, int>, double> mj;  // deepest MuJoCo contact per geom pair
      for (int i = 0; i < s.follower.data()->ncon; ++i) {
        const mjContact& c = s.follower.data()->contact[i];
        auto key = std::minmax(c.geom1, c.geom2);
        mj[{key.first, key.second}] = std::min(mj.count({key.first, key.second}) ? mj[{key.first, key.second}] : 0.0, c.dist);
      }
      for (const auto& p : checker.pairs()) {
        const std::string a = s.model.collision_shapes()[p.a].link;
        const int ga = geom_of(a);
        const int gb =
            p.scene ? mj_name2id(m, mjOBJ_GEOM, obstacles[p.b].name.c_str()) : geom_of(s.model.collision_shapes()[p.b].link);
        ASSERT_GE(ga, 0);
        ASSERT_GE(gb, 0);
        const double d = checker.pair_distance(p, q);
        if (std::abs(d) < 2e-3) continue;  // too close to contact to call either way
        const auto key = std::minmax(ga, gb);
        const bool mj_touch = mj.count({key.first, key.second}) && mj[{key.first, key.second}] < 0;
        EXPECT_EQ(d < 0, mj_touch) << robot << " " << checker.pair_name(p) << " FCL " << d << " at sample " << k;
        ++compared;
        touching += d < 0;
      }
    }
    std::printf("%s: %zu pairs checked, %zu left out; %d pair distances compared with MuJoCo, %d in contact\n", robot.c_str(),
                checker.pairs().size(), checker.disabled().size(), compared, touching);
    EXPECT_GT(compared, 1000) << robot;
    EXPECT_GT(touching, 10) << robot << ": random poses should include some self or table contacts";
  }
}

TEST(CollisionChecker, BoundedDistancesAreExactInsideTheBandAndLowerBoundsOutside) {
  for (const std::string robot : {"arm7", "arm6"}) {
    Scene s(robot);
    CollisionChecker checker(s.model, static_obstacles(s.follower.model(), s.follower.data(), "base_link", s.robot_bodies()));
    uint64_t rng = 7;
    const double band = 0.13;
    int exact = 0, bounded = 0, refereed = 0;
    double fcl_error = 0;
    for (int k = 0; k < 200; ++k) {
      const Eigen::VectorXd q = random_joints(s.model, rng);
      const auto all = checker.distances(q), cheap = checker.distances(q, band);
      ASSERT_EQ(all.size(), cheap.size());
      for (size_t p = 0; p < all.size(); ++p) {
        EXPECT_LE(cheap[p], all[p] + 1e-9) << robot << " " << checker.pair_name(checker.pairs()[p])
                                           << ": a bound above the distance";
        if (all[p] < band) {
          // Exact: FCL's own answer, or a certified closed form (within 0.1 um, and never above
          // FCL's, checked above). FCL's GJK stops above the distance (it reports two points on
          // the shapes: an upper bound), here by up to 30 um, and by 1.03 mm for arm6's hand face
          // parallel to link5's end cap; where the two disagree by more than 10 um, dense surface
          // points referee (tests/sim/test_primitive_distance.cpp checks the closed forms alone).
          const auto& pair = checker.pairs()[p];
          if (std::abs(cheap[p] - all[p]) > 1e-5) {
            const auto poses = checker.shape_poses(q);
            const auto& shapes = s.model.collision_shapes();
            const double ref =
                brute_distance(shapes[pair.a].geometry.get(), poses[pair.a],
                               pair.scene ? checker.obstacles()[pair.b].geometry.get() : shapes[pair.b].geometry.get(),
                               pair.scene ? checker.obstacles()[pair.b].pose : poses[pair.b]);
            EXPECT_NEAR(cheap[p], ref, 1e-5) << robot << " " << checker.pair_name(pair) << ": FCL " << all[p];
            EXPECT_LE(cheap[p], ref + 1e-9);
            ++refereed;
            fcl_error = std::max(fcl_error, all[p] - ref);
          }
          ++exact;
        } else if (cheap[p] != all[p]) {
          EXPECT_GE(cheap[p], band);
          ++bounded;
        }
      }
    }
    std::printf("%s: %d exact pair distances, %d refereed by brute force (FCL above it by up to %.1f um)\n", robot.c_str(), exact,
                refereed, 1e6 * fcl_error);
    EXPECT_GT(exact, 100) << robot;
    EXPECT_GT(bounded, 1000) << robot << ": the bound should spare most FCL calls";
  }
}

// The servo asks for every pair's distance twice a cycle; FCL's GJK costs 1.2-1.9 us a pair, so the
// cheap paths must answer most pairs: a far pair by a lower bound that is really far (the table is
// a large box, so a bounding capsule around it says nothing), a near pair of primitives whose
// nearest features are a cylinder's side or a box's face by a closed form. FCL is left for what
// has no closed form (edges against edges, cylinder rims), and the answers stay exact (above).
TEST(CollisionChecker, TheBoundedQueryAsksFclForFewPairsAtHomeAndOverRandomPoses) {
  for (const std::string robot : {"arm7", "arm6"}) {
    Scene s(robot);
    CollisionChecker checker(s.model, static_obstacles(s.follower.model(), s.follower.data(), "base_link", s.robot_bodies()));
    const auto& home = s.follower.robot().home;
    const Eigen::VectorXd q0 = Eigen::Map<const Eigen::VectorXd>(home.data(), static_cast<Eigen::Index>(home.size()));
    CollisionChecker::QueryStats at_home;
    const auto d = checker.distances(q0, 0.08, &at_home);
    EXPECT_EQ(at_home.pairs, checker.pairs().size());
    EXPECT_EQ(at_home.pairs, at_home.bounded + at_home.closed_form + at_home.fcl);
    int near = 0;
    for (double x : d) near += x < 0.08;
    std::printf("%s at home: %zu pairs, %d within 8 cm: %zu bounded, %zu closed form, %zu FCL\n", robot.c_str(), at_home.pairs,
                near, at_home.bounded, at_home.closed_form, at_home.fcl);
    EXPECT_GE(at_home.bounded, at_home.pairs - static_cast<size_t>(near)) << robot << ": every far pair is a bound";
    EXPECT_LE(at_home.fcl, 3u) << robot << ": near pairs at home are cylinders side by side and faces";

    // Random poses put links in contact (a penetration depth is FCL's to give) and side by side.
    uint64_t rng = 11;
    CollisionChecker::QueryStats random;
    size_t touching = 0, near_apart = 0;
    for (int k = 0; k < 300; ++k) {
      const Eigen::VectorXd q = random_joints(s.model, rng);
      checker.distances(q, 0.08, &random);
      for (double x : checker.distances(q)) {
        touching += x <= 0.001;
        near_apart += x > 0.001 && x < 0.08;
      }
    }
    std::printf(
        "%s over 300 random poses: %zu pair queries (%zu within 1 mm, %zu apart within 8 cm): %zu bounded, "
        "%zu closed form, %zu FCL\n",
        robot.c_str(), random.pairs, touching, near_apart, random.bounded, random.closed_form, random.fcl);
    EXPECT_LT(random.fcl, touching + near_apart / 10) << robot << ": apart, nine in ten near pairs need no FCL";
  }
}

#pragma once
// Distances from the robot's URDF collision shapes to each other (self) and to the scene's static
// obstacles, with FCL. Which pairs are checked is decided once, like MoveIt's allowed-collision
// matrix: joint-adjacent links never; pairs that touch in (almost) every sampled configuration
// (the base standing on the table) never; everything else always. Distances use FCL's
// GST_INDEP solver (exact to 1e-6 m here; the default libccd is off by up to 1e-5 m) and are
// signed: a negative value is a penetration depth.
#include <Eigen/Geometry>
#include <limits>
#include <memory>
#include <string>
#include <vector>

#include "common/robot/primitive_distance.hpp"
#include "common/robot/robot_model.hpp"

namespace tether {

struct Obstacle {
  std::string name;
  std::shared_ptr<fcl::CollisionGeometry<double>> geometry;
  Eigen::Isometry3d pose = Eigen::Isometry3d::Identity();  // in the robot base frame
  std::string description;
};

struct CollisionReport {
  double min_distance_m = std::numeric_limits<double>::infinity();  // over all checked pairs
  std::string nearest_a, nearest_b;                                 // link / obstacle names
  double min_self_m = std::numeric_limits<double>::infinity();
  double min_scene_m = std::numeric_limits<double>::infinity();
};

class CollisionChecker {
 public:
  struct Pair {
    int a;  // robot shape index
    int b;  // robot shape index (self) or obstacle index (scene)
    bool scene;
  };
  struct Options {
    int samples = 300;              // random configurations for the always-touching test
    double always_fraction = 0.99;  // touching in this share of samples -> never checked
    uint64_t seed = 1;
  };

  CollisionChecker(const RobotModel& model, std::vector<Obstacle> obstacles, Options options);
  CollisionChecker(const RobotModel& model, std::vector<Obstacle> obstacles)
      : CollisionChecker(model, std::move(obstacles), Options{}) {}

  // How a bounded distances() query answered its pairs (added up over calls).
  struct QueryStats {
    size_t pairs = 0;        // pairs asked
    size_t bounded = 0;      // answered by a lower bound >= exact_below_m (far apart)
    size_t closed_form = 0;  // answered exactly without FCL (cylinder sides, box faces)
    size_t fcl = 0;          // answered by FCL's GJK (what has no closed form)
  };

  CollisionReport check(const Eigen::VectorXd& q) const;
  // Signed distance of every checked pair at q, in pairs() order. Without exact_below_m, every
  // pair is FCL's exact answer (the reference). With it, a pair that a lower bound puts at least
  // that far apart gets the bound instead (no FCL call), and a nearer pair gets its exact distance,
  // in closed form where the nearest features allow one: exact where it matters, cheap where not.
  std::vector<double> distances(const Eigen::VectorXd& q, double exact_below_m = std::numeric_limits<double>::infinity(),
                                QueryStats* stats = nullptr) const;
  // Every pair's distance at q and a prediction of it at q_next, for a limit that acts on the
  // change (the servo: q_next is this cycle's step). Pairs near enough to be answered exactly at
  // q get their next distance from the same separating direction at q_next when q_next has no
  // closed form (a lower bound, and exact to first order), so FCL runs at most once a pair. A pair
  // beyond exact_below_m at q keeps its bound for q_next: exact_below_m must include the step's
  // motion (the servo's band adds it), so that pair is beyond every limit at both.
  // The same for the pairs whose flag in `which` is set (pairs() order); the others get NaN. The
  // planner's certified walk asks only the pairs whose certified interval has run out.
  std::vector<double> distances(const Eigen::VectorXd& q, double exact_below_m, const std::vector<char>& which,
                                QueryStats* stats = nullptr) const;
  struct NowAndNext {
    std::vector<double> now, next;
  };
  NowAndNext distances_now_and_next(const Eigen::VectorXd& q, const Eigen::VectorXd& q_next, double exact_below_m,
                                    QueryStats* stats = nullptr) const;
  // Signed distance of one pair at q.
  double pair_distance(const Pair& p, const Eigen::VectorXd& q) const;

  const std::vector<Pair>& pairs() const { return pairs_; }
  // "linkA:linkB (adjacent)" etc.: what was left out and why.
  const std::vector<std::string>& disabled() const { return disabled_; }
  const std::vector<Obstacle>& obstacles() const { return obstacles_; }
  std::string pair_name(const Pair& p) const;
  // Every robot collision shape's pose at q, in the base frame (model.collision_shapes() order).
  std::vector<Eigen::Isometry3d> shape_poses(const Eigen::VectorXd& q) const;

 private:
  double distance_at(const Pair& p, const std::vector<Eigen::Isometry3d>& poses, Eigen::Vector3d* normal = nullptr) const;
  // normal (when given and the shapes are apart): the unit direction from b's nearest point to a's.
  double signed_distance(int a, const Eigen::Isometry3d& Ta, const fcl::CollisionGeometry<double>* gb,
                         const Eigen::Isometry3d& Tb, Eigen::Vector3d* normal = nullptr) const;
  struct Answer {
    double value = 0;
    enum class How { kBounded, kClosedForm, kFcl, kNone } how = How::kNone;
    bool has_normal = false;
    Eigen::Vector3d normal = Eigen::Vector3d::Zero();
  };
  // One pair by the cheapest way that is good enough; kNone when that would be FCL and !allow_fcl.
  Answer answer(const Pair& p, const std::vector<Primitive>& shapes, const std::vector<Eigen::Isometry3d>& poses,
                double exact_below_m, bool allow_fcl) const;
  static void count(QueryStats& stats, Answer::How how);
  std::vector<Primitive> posed_shapes(const std::vector<Eigen::Isometry3d>& poses) const;
  const Primitive& other_primitive(const Pair& p, const std::vector<Primitive>& shapes) const {
    return p.scene ? obstacle_primitives_[p.b] : shapes[p.b];
  }
  const RobotModel& model_;
  std::vector<Obstacle> obstacles_;
  std::vector<Primitive> shape_primitives_;     // in each shape's frame
  std::vector<Primitive> obstacle_primitives_;  // in the base frame (obstacles do not move)
  std::vector<int> shape_segment_;              // -1 = base link
  std::vector<Pair> pairs_;
  std::vector<std::string> disabled_;
};

}  // namespace tether

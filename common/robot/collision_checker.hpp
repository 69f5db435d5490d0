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

  CollisionReport check(const Eigen::VectorXd& q) const;
  // Signed distance of every checked pair at q, in pairs() order. With exact_below_m, a pair
  // whose bounding capsules are at least that far apart gets the sphere distance instead (a lower
  // bound >= exact_below_m, no FCL call): exact where it matters, cheap where it does not.
  std::vector<double> distances(const Eigen::VectorXd& q, double exact_below_m = std::numeric_limits<double>::infinity()) const;
  // Signed distance of one pair at q.
  double pair_distance(const Pair& p, const Eigen::VectorXd& q) const;

  const std::vector<Pair>& pairs() const { return pairs_; }
  // "linkA:linkB (adjacent)" etc.: what was left out and why.
  const std::vector<std::string>& disabled() const { return disabled_; }
  const std::vector<Obstacle>& obstacles() const { return obstacles_; }
  std::string pair_name(const Pair& p) const;

 private:
  std::vector<Eigen::Isometry3d> shape_poses(const Eigen::VectorXd& q) const;
  double distance_at(const Pair& p, const std::vector<Eigen::Isometry3d>& poses) const;
  double signed_distance(int a, const Eigen::Isometry3d& Ta, const fcl::CollisionGeometry<double>* gb,
                         const Eigen::Isometry3d& Tb) const;
  const RobotModel& model_;
  std::vector<Obstacle> obstacles_;
  struct Sphere {  // a bounding capsule: segment p0-p1 in the shape's frame, radius
    Eigen::Vector3d p0, p1;
    double radius;
  };
  static Sphere bounding_capsule(fcl::CollisionGeometry<double>& g);
  std::vector<Sphere> shape_spheres_, obstacle_spheres_;
  std::vector<int> shape_segment_;  // -1 = base link
  std::vector<Pair> pairs_;
  std::vector<std::string> disabled_;
};

}  // namespace tether

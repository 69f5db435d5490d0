#include "common/collision_checker.hpp"

#include <fcl/narrowphase/collision.h>
#include <fcl/narrowphase/distance.h>

#include <stdexcept>

#include "common/random.hpp"

namespace tether {
namespace {
fcl::Transform3d to_fcl(const Eigen::Isometry3d& T) { return fcl::Transform3d(T.matrix()); }
}  // namespace

CollisionChecker::CollisionChecker(const RobotModel& model, std::vector<Obstacle> obstacles, Options options)
    : model_(model), obstacles_(std::move(obstacles)) {
  const auto& shapes = model_.collision_shapes();
  const auto& links = model_.segment_links();
  for (const auto& s : shapes) {
    int seg = -1;
    for (size_t i = 0; i < links.size(); ++i)
      if (links[i] == s.link) seg = static_cast<int>(i);
    if (seg < 0 && s.link != model_.base_link())
      throw std::runtime_error("collision shape on link '" + s.link + "' that is not on the chain");
    shape_segment_.push_back(seg);
  }

  // Candidate pairs.
  std::vector<Pair> candidates;
  for (size_t a = 0; a < shapes.size(); ++a) {
    for (size_t b = a + 1; b < shapes.size(); ++b) {
      if (shapes[a].link == shapes[b].link) continue;
      if (model_.adjacent(shapes[a].link, shapes[b].link)) {
        disabled_.push_back(shapes[a].link + ":" + shapes[b].link + " (adjacent)");
        continue;
      }
      candidates.push_back({static_cast<int>(a), static_cast<int>(b), false});
    }
    for (size_t o = 0; o < obstacles_.size(); ++o) candidates.push_back({static_cast<int>(a), static_cast<int>(o), true});
  }

  // Touching in (almost) every sampled configuration: structural contact, never checked.
  std::vector<int> touching(candidates.size(), 0);
  uint64_t rng = options.seed;
  for (int k = 0; k < options.samples; ++k) {
    Eigen::VectorXd q(model_.num_joints());
    for (int i = 0; i < model_.num_joints(); ++i) {
      const auto& l = model_.joint_limits()[i];
      const double lo = l.continuous ? -M_PI : l.lower, hi = l.continuous ? M_PI : l.upper;
      q[i] = lo + (hi - lo) * uniform01(rng);
    }
    const auto poses = shape_poses(q);
    for (size_t c = 0; c < candidates.size(); ++c) touching[c] += distance_at(candidates[c], poses) <= 0.0;
  }
  for (size_t c = 0; c < candidates.size(); ++c) {
    if (touching[c] >= options.always_fraction * options.samples)
      disabled_.push_back(pair_name(candidates[c]) + " (touching in " + std::to_string(touching[c]) + "/" +
                          std::to_string(options.samples) + " samples)");
    else
      pairs_.push_back(candidates[c]);
  }
}

std::string CollisionChecker::pair_name(const Pair& p) const {
  const auto& shapes = model_.collision_shapes();
  return shapes[p.a].link + ":" + (p.scene ? obstacles_[p.b].name : shapes[p.b].link);
}

std::vector<Eigen::Isometry3d> CollisionChecker::shape_poses(const Eigen::VectorXd& q) const {
  const auto links = model_.link_poses(q);
  const auto& shapes = model_.collision_shapes();
  std::vector<Eigen::Isometry3d> out;
  out.reserve(shapes.size());
  for (size_t i = 0; i < shapes.size(); ++i) {
    const Eigen::Isometry3d link = shape_segment_[i] < 0 ? Eigen::Isometry3d::Identity() : links[shape_segment_[i]];
    out.push_back(link * shapes[i].link_from_shape);
  }
  return out;
}

double CollisionChecker::signed_distance(int a, const Eigen::Isometry3d& Ta, const fcl::CollisionGeometry<double>* gb,
                                         const Eigen::Isometry3d& Tb) const {
  const auto* ga = model_.collision_shapes()[a].geometry.get();
  fcl::DistanceRequestd req;
  req.gjk_solver_type = fcl::GST_INDEP;
  fcl::DistanceResultd res;
  fcl::distance(ga, to_fcl(Ta), gb, to_fcl(Tb), req, res);
  if (res.min_distance > 0) return res.min_distance;
  // In contact: the penetration depth from a contact query, as a negative distance.
  fcl::CollisionRequestd creq(1, true);
  fcl::CollisionResultd cres;
  fcl::collide(ga, to_fcl(Ta), gb, to_fcl(Tb), creq, cres);
  if (!cres.isCollision()) return 0.0;
  return -cres.getContact(0).penetration_depth;
}

double CollisionChecker::distance_at(const Pair& p, const std::vector<Eigen::Isometry3d>& poses) const {
  if (p.scene) return signed_distance(p.a, poses[p.a], obstacles_[p.b].geometry.get(), obstacles_[p.b].pose);
  return signed_distance(p.a, poses[p.a], model_.collision_shapes()[p.b].geometry.get(), poses[p.b]);
}

double CollisionChecker::pair_distance(const Pair& p, const Eigen::VectorXd& q) const {
  return distance_at(p, shape_poses(q));
}

std::vector<double> CollisionChecker::distances(const Eigen::VectorXd& q) const {
  const auto poses = shape_poses(q);
  std::vector<double> d;
  d.reserve(pairs_.size());
  for (const auto& p : pairs_) d.push_back(distance_at(p, poses));
  return d;
}

CollisionReport CollisionChecker::check(const Eigen::VectorXd& q) const {
  const auto poses = shape_poses(q);
  const auto& shapes = model_.collision_shapes();
  CollisionReport r;
  for (const auto& p : pairs_) {
    const double d = distance_at(p, poses);
    if (p.scene)
      r.min_scene_m = std::min(r.min_scene_m, d);
    else
      r.min_self_m = std::min(r.min_self_m, d);
    if (d < r.min_distance_m) {
      r.min_distance_m = d;
      r.nearest_a = shapes[p.a].link;
      r.nearest_b = p.scene ? obstacles_[p.b].name : shapes[p.b].link;
    }
  }
  return r;
}

}  // namespace tether

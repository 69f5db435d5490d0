#include "common/robot/collision_checker.hpp"

#include <algorithm>
#include <cmath>

#include <fcl/narrowphase/collision.h>
#include <fcl/narrowphase/distance.h>

#include <stdexcept>

#include "common/random.hpp"

namespace tether {
namespace {
fcl::Transform3d to_fcl(const Eigen::Isometry3d& T) {
  return fcl::Transform3d(T.matrix());
}
}  // namespace

namespace {

// Smallest distance between segments [p0,p1] and [q0,q1] (Ericson, Real-Time Collision
// Detection, 5.1.9).
double segment_distance(const Eigen::Vector3d& p0, const Eigen::Vector3d& p1, const Eigen::Vector3d& q0,
                        const Eigen::Vector3d& q1) {
  const Eigen::Vector3d d1 = p1 - p0, d2 = q1 - q0, r = p0 - q0;
  const double a = d1.squaredNorm(), e = d2.squaredNorm(), f = d2.dot(r);
  double s = 0, t = 0;
  constexpr double eps = 1e-12;
  if (a <= eps && e <= eps) return r.norm();
  if (a <= eps) {
    t = std::clamp(f / e, 0.0, 1.0);
  } else {
    const double c = d1.dot(r);
    if (e <= eps) {
      s = std::clamp(-c / a, 0.0, 1.0);
    } else {
      const double b = d1.dot(d2), denom = a * e - b * b;
      s = denom > eps ? std::clamp((b * f - c * e) / denom, 0.0, 1.0) : 0.0;
      t = (b * s + f) / e;
      if (t < 0) {
        t = 0;
        s = std::clamp(-c / a, 0.0, 1.0);
      } else if (t > 1) {
        t = 1;
        s = std::clamp((b - c) / a, 0.0, 1.0);
      }
    }
  }
  return ((p0 + d1 * s) - (q0 + d2 * t)).norm();
}

}  // namespace

// A capsule (segment + radius, in the shape's frame) that contains the shape: the cylinder's
// axis with its radius, a box's longest axis with its cross-section half-diagonal, a sphere's
// centre; anything else its local AABB's bounding sphere.
CollisionChecker::Sphere CollisionChecker::bounding_capsule(fcl::CollisionGeometry<double>& g) {
  if (auto* c = dynamic_cast<const fcl::Cylinderd*>(&g))
    return {Eigen::Vector3d(0, 0, -c->lz / 2), Eigen::Vector3d(0, 0, c->lz / 2), c->radius};
  if (auto* c = dynamic_cast<const fcl::Capsuled*>(&g))
    return {Eigen::Vector3d(0, 0, -c->lz / 2), Eigen::Vector3d(0, 0, c->lz / 2), c->radius};
  if (auto* s = dynamic_cast<const fcl::Sphered*>(&g)) return {Eigen::Vector3d::Zero(), Eigen::Vector3d::Zero(), s->radius};
  if (auto* b = dynamic_cast<const fcl::Boxd*>(&g)) {
    const Eigen::Vector3d h = b->side / 2;
    int axis = 0;
    h.maxCoeff(&axis);
    Eigen::Vector3d end = Eigen::Vector3d::Zero();
    end[axis] = h[axis];
    double r2 = 0;
    for (int i = 0; i < 3; ++i)
      if (i != axis) r2 += h[i] * h[i];
    return {-end, end, std::sqrt(r2)};
  }
  g.computeLocalAABB();
  return {g.aabb_center, g.aabb_center, g.aabb_radius};
}

CollisionChecker::CollisionChecker(const RobotModel& model, std::vector<Obstacle> obstacles, Options options)
    : model_(model), obstacles_(std::move(obstacles)) {
  const auto& shapes = model_.collision_shapes();
  auto sphere = [](fcl::CollisionGeometry<double>& g) { return bounding_capsule(g); };
  for (const auto& sh : shapes) shape_spheres_.push_back(sphere(*sh.geometry));
  for (const auto& o : obstacles_) obstacle_spheres_.push_back(sphere(*o.geometry));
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

std::vector<double> CollisionChecker::distances(const Eigen::VectorXd& q, double exact_below_m) const {
  const auto poses = shape_poses(q);
  std::vector<double> d;
  d.reserve(pairs_.size());
  for (const auto& p : pairs_) {
    if (std::isfinite(exact_below_m)) {
      // Bounding capsules first: a pair whose capsules are this far apart cannot be nearer, and
      // FCL is not asked.
      const Sphere& sa = shape_spheres_[p.a];
      const Sphere& sb = p.scene ? obstacle_spheres_[p.b] : shape_spheres_[p.b];
      const Eigen::Isometry3d& Tb = p.scene ? obstacles_[p.b].pose : poses[p.b];
      const double bound =
          segment_distance(poses[p.a] * sa.p0, poses[p.a] * sa.p1, Tb * sb.p0, Tb * sb.p1) - sa.radius - sb.radius;
      if (bound >= exact_below_m) {
        d.push_back(bound);
        continue;
      }
    }
    d.push_back(distance_at(p, poses));
  }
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

#include "common/robot/collision_checker.hpp"

#include <algorithm>
#include <cmath>

#include <fcl/narrowphase/collision.h>
#include <fcl/narrowphase/distance.h>

#include <stdexcept>

#include "common/random.hpp"
#include "common/robot/primitive_distance.hpp"

namespace tether {
namespace {
fcl::Transform3d to_fcl(const Eigen::Isometry3d& T) {
  return fcl::Transform3d(T.matrix());
}
}  // namespace

void CollisionChecker::count(QueryStats& stats, Answer::How how) {
  switch (how) {
    case Answer::How::kBounded:
      ++stats.bounded;
      break;
    case Answer::How::kClosedForm:
      ++stats.closed_form;
      break;
    case Answer::How::kFcl:
      ++stats.fcl;
      break;
    case Answer::How::kNone:
      break;
  }
}

CollisionChecker::CollisionChecker(const RobotModel& model, std::vector<Obstacle> obstacles, Options options)
    : model_(model), obstacles_(std::move(obstacles)) {
  const auto& shapes = model_.collision_shapes();
  for (const auto& sh : shapes) shape_primitives_.push_back(primitive_of(*sh.geometry));
  for (const auto& o : obstacles_) obstacle_primitives_.push_back(posed(primitive_of(*o.geometry), o.pose));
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
                                         const Eigen::Isometry3d& Tb, Eigen::Vector3d* normal) const {
  const auto* ga = model_.collision_shapes()[a].geometry.get();
  fcl::DistanceRequestd req;
  req.gjk_solver_type = fcl::GST_INDEP;
  req.enable_nearest_points = normal != nullptr;
  fcl::DistanceResultd res;
  fcl::distance(ga, to_fcl(Ta), gb, to_fcl(Tb), req, res);
  if (res.min_distance > 0) {
    if (normal) {  // FCL 0.6+ reports the nearest points in the world (here: base) frame
      const Eigen::Vector3d gap = res.nearest_points[0] - res.nearest_points[1];
      *normal = gap.norm() > 1e-12 ? Eigen::Vector3d(gap.normalized()) : Eigen::Vector3d::Zero();
    }
    return res.min_distance;
  }
  if (normal) normal->setZero();
  // In contact: the penetration depth from a contact query, as a negative distance.
  fcl::CollisionRequestd creq(1, true);
  fcl::CollisionResultd cres;
  fcl::collide(ga, to_fcl(Ta), gb, to_fcl(Tb), creq, cres);
  if (!cres.isCollision()) return 0.0;
  return -cres.getContact(0).penetration_depth;
}

double CollisionChecker::distance_at(const Pair& p, const std::vector<Eigen::Isometry3d>& poses, Eigen::Vector3d* normal) const {
  if (p.scene) return signed_distance(p.a, poses[p.a], obstacles_[p.b].geometry.get(), obstacles_[p.b].pose, normal);
  return signed_distance(p.a, poses[p.a], model_.collision_shapes()[p.b].geometry.get(), poses[p.b], normal);
}

double CollisionChecker::pair_distance(const Pair& p, const Eigen::VectorXd& q) const {
  return distance_at(p, shape_poses(q));
}

std::vector<Primitive> CollisionChecker::posed_shapes(const std::vector<Eigen::Isometry3d>& poses) const {
  std::vector<Primitive> shapes;
  shapes.reserve(poses.size());
  for (size_t i = 0; i < poses.size(); ++i) shapes.push_back(posed(shape_primitives_[i], poses[i]));
  return shapes;
}

CollisionChecker::Answer CollisionChecker::answer(const Pair& p, const std::vector<Primitive>& shapes,
                                                  const std::vector<Eigen::Isometry3d>& poses, double exact_below_m,
                                                  bool allow_fcl) const {
  Answer out;
  const Primitive& a = shapes[p.a];
  const Primitive& b = other_primitive(p, shapes);
  const PrimitiveDistance pd = primitive_distance(a, b, exact_below_m);
  out.value = pd.value;             // a lower bound in every case, the answer unless one below replaces it
  if (pd.value >= exact_below_m) {  // far: the bound is enough, and cheaper to trust than to refine
    out.value = pd.value;
    out.how = Answer::How::kBounded;
  } else if (pd.exact) {
    out.value = pd.value;
    out.how = Answer::How::kClosedForm;
    out.has_normal = true;
    out.normal = pd.normal;
  } else if (allow_fcl) {
    out.how = Answer::How::kFcl;
    Eigen::Vector3d n;
    out.value = distance_at(p, poses, &n);
    // Apart, and both shapes primitives: the separation along FCL's direction is the distance
    // without GJK's stopping error (FCL stops above it, by up to a millimetre on parallel faces).
    if (out.value > 0 && n.squaredNorm() > 0 && a.kind != Primitive::Kind::kOther && b.kind != Primitive::Kind::kOther) {
      const double along = separation_along(a, b, n);
      if (along > 0 && along <= out.value + 1e-9) {
        out.value = std::max(along, pd.value);
        out.has_normal = true;
        out.normal = n;
      }
    }
  }
  return out;
}

std::vector<double> CollisionChecker::distances(const Eigen::VectorXd& q, double exact_below_m, QueryStats* stats) const {
  const auto poses = shape_poses(q);
  std::vector<double> d;
  d.reserve(pairs_.size());
  QueryStats local;
  if (!stats) stats = &local;
  stats->pairs += pairs_.size();
  if (!std::isfinite(exact_below_m)) {  // the reference: FCL for every pair
    stats->fcl += pairs_.size();
    for (const auto& p : pairs_) d.push_back(distance_at(p, poses));
    return d;
  }
  const auto shapes = posed_shapes(poses);
  for (const auto& p : pairs_) {
    const Answer x = answer(p, shapes, poses, exact_below_m, true);
    count(*stats, x.how);
    d.push_back(x.value);
  }
  return d;
}

std::vector<double> CollisionChecker::distances(const Eigen::VectorXd& q, double exact_below_m, const std::vector<char>& which,
                                                QueryStats* stats) const {
  const auto poses = shape_poses(q);
  const auto shapes = posed_shapes(poses);
  std::vector<double> d(pairs_.size(), std::numeric_limits<double>::quiet_NaN());
  QueryStats local;
  if (!stats) stats = &local;
  for (size_t i = 0; i < pairs_.size(); ++i) {
    if (i >= which.size() || !which[i]) continue;
    ++stats->pairs;
    const Answer x = answer(pairs_[i], shapes, poses, exact_below_m, true);
    count(*stats, x.how);
    d[i] = x.value;
  }
  return d;
}

CollisionChecker::NowAndNext CollisionChecker::distances_now_and_next(const Eigen::VectorXd& q, const Eigen::VectorXd& q_next,
                                                                      double exact_below_m, QueryStats* stats) const {
  const auto poses = shape_poses(q), poses_next = shape_poses(q_next);
  const auto shapes = posed_shapes(poses), shapes_next = posed_shapes(poses_next);
  QueryStats local;
  if (!stats) stats = &local;
  stats->pairs += 2 * pairs_.size();
  NowAndNext out;
  out.now.reserve(pairs_.size());
  out.next.reserve(pairs_.size());
  for (const auto& p : pairs_) {
    const Answer now = answer(p, shapes, poses, exact_below_m, true);
    count(*stats, now.how);
    if (now.how == Answer::How::kBounded) {
      // Far at q, and exact_below_m includes the step's motion (the servo's band does): far at
      // q_next too, where no limit acts. The bound stands for both.
      count(*stats, now.how);
      out.now.push_back(now.value);
      out.next.push_back(now.value);
      continue;
    }
    Answer next = answer(p, shapes_next, poses_next, exact_below_m, !now.has_normal);
    if (next.how == Answer::How::kNone) {
      // No certificate at q_next (rare: the refinement did not close): the same separating
      // direction a step later, or the best bound found, whichever is larger. Both are lower
      // bounds; the first is exact to first order, but a step along the surface reads as an
      // approach of O(step^2), which is why the refinement is tried first: the servo takes a
      // change of more than 1e-7 m as approaching.
      next.value = std::max(next.value, separation_along(shapes_next[p.a], other_primitive(p, shapes_next), now.normal));
      next.how = Answer::How::kClosedForm;
    }
    count(*stats, next.how);
    out.now.push_back(now.value);
    out.next.push_back(next.value);
  }
  return out;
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

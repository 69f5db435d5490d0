#include "common/robot/primitive_distance.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

#include <fcl/geometry/shape/box.h>
#include <fcl/geometry/shape/capsule.h>
#include <fcl/geometry/shape/cylinder.h>
#include <fcl/geometry/shape/sphere.h>

namespace tether {
namespace {

constexpr double kParallel = 1e-12;  // below this, a direction is taken as perpendicular to an axis
// A projection this close to a face's edge (or a parameter this close to a segment's end) is not
// trusted to be inside: FCL decides. Far below any distance that matters (1 nm).
constexpr double kInside = 1e-9;
// The refinement's certificate: the supporting points are within this of the separation (m).
constexpr double kCertified = 1e-7;
constexpr int kRefinements = 24;

bool round_ends(Primitive::Kind k) {
  return k == Primitive::Kind::kSphere || k == Primitive::Kind::kCapsule;
}

// The point of p with the smallest projection on the unit direction w (a point of its support
// set: the middle of it when the set is an edge or a face), and that projection.
Eigen::Vector3d support_point(const Primitive& p, const Eigen::Vector3d& w, double& height) {
  Eigen::Vector3d x;
  switch (p.kind) {
    case Primitive::Kind::kBox: {
      x = p.center;
      for (int k = 0; k < 3; ++k) {
        const double c = w.dot(p.axes.col(k));
        if (std::abs(c) > kParallel) x -= p.half[k] * (c > 0 ? 1.0 : -1.0) * p.axes.col(k);
      }
      break;
    }
    case Primitive::Kind::kCylinder: {
      const Eigen::Vector3d a = p.axes.col(2);
      const double c = w.dot(a);
      x = p.center;
      if (std::abs(c) > kParallel) x -= p.half.z() * (c > 0 ? 1.0 : -1.0) * a;
      const Eigen::Vector3d radial = w - c * a;
      const double n = radial.norm();
      if (n > kParallel) x -= p.radius * radial / n;
      break;
    }
    default: {  // round: sphere, capsule, or the bounding capsule of anything else
      const double h0 = w.dot(p.p0), h1 = w.dot(p.p1);
      x = std::abs(h0 - h1) <= kParallel ? Eigen::Vector3d(0.5 * (p.p0 + p.p1)) : (h0 < h1 ? p.p0 : p.p1);
      x -= p.radius * w;
      break;
    }
  }
  height = w.dot(x);
  return x;
}

// The faces of `face` (a box's six, a cylinder's two end caps) against `other`: the largest
// separation over them (a lower bound on the distance) and whether it is exact, i.e. that face's
// plane separates the shapes and other's nearest point projects inside the face.
// The point of p nearest to x (x itself when inside).
Eigen::Vector3d closest_point(const Primitive& p, const Eigen::Vector3d& x) {
  switch (p.kind) {
    case Primitive::Kind::kBox: {
      Eigen::Vector3d local = p.axes.transpose() * (x - p.center);
      for (int k = 0; k < 3; ++k) local[k] = std::clamp(local[k], -p.half[k], p.half[k]);
      return p.center + p.axes * local;
    }
    case Primitive::Kind::kCylinder: {
      Eigen::Vector3d local = p.axes.transpose() * (x - p.center);
      local.z() = std::clamp(local.z(), -p.half.z(), p.half.z());
      const double r = std::hypot(local.x(), local.y());
      if (r > p.radius) {
        local.x() *= p.radius / r;
        local.y() *= p.radius / r;
      }
      return p.center + p.axes * local;
    }
    default: {  // round (kOther has no shape to project on; its bounding capsule is used)
      const Eigen::Vector3d d = p.p1 - p.p0;
      const double len2 = d.squaredNorm();
      const double u = len2 > kParallel ? std::clamp((x - p.p0).dot(d) / len2, 0.0, 1.0) : 0.0;
      const Eigen::Vector3d c = p.p0 + u * d;
      const double r = (x - c).norm();
      return r > p.radius ? Eigen::Vector3d(c + (x - c) * (p.radius / r)) : x;
    }
  }
}

// to_other_sign orients the winning face's normal as the caller's direction (from b to a): +1
// when `other` is a, -1 when it is b.
void face_separation(const Primitive& face, const Primitive& other, double& best, bool& exact, Eigen::Vector3d& normal,
                     double to_other_sign) {
  auto consider = [&](const Eigen::Vector3d& w, double plane, auto&& inside) {
    double h;
    const Eigen::Vector3d x = support_point(other, w, h);
    const double sep = h - plane;
    if (sep > best) {
      best = sep;
      normal = to_other_sign * w;
      exact = sep > 0 && other.kind != Primitive::Kind::kOther && inside(x);
    }
  };
  if (face.kind == Primitive::Kind::kBox) {
    for (int i = 0; i < 3; ++i)
      for (double s : {1.0, -1.0}) {
        const Eigen::Vector3d w = s * face.axes.col(i);
        consider(w, w.dot(face.center) + face.half[i], [&](const Eigen::Vector3d& x) {
          const Eigen::Vector3d local = face.axes.transpose() * (x - face.center);
          for (int j = 0; j < 3; ++j)
            if (j != i && std::abs(local[j]) > face.half[j] - kInside) return false;
          return true;
        });
      }
  } else if (face.kind == Primitive::Kind::kCylinder) {
    const Eigen::Vector3d a = face.axes.col(2);
    for (double s : {1.0, -1.0}) {
      const Eigen::Vector3d w = s * a;
      consider(w, w.dot(face.center) + face.half.z(), [&](const Eigen::Vector3d& x) {
        const Eigen::Vector3d r = x - face.center;
        return (r - r.dot(a) * a).norm() < face.radius - kInside;
      });
    }
  }
}

bool is_segment_shape(Primitive::Kind k) {
  return k == Primitive::Kind::kSphere || k == Primitive::Kind::kCapsule || k == Primitive::Kind::kCylinder;
}

}  // namespace

double segment_distance(const Eigen::Vector3d& p0, const Eigen::Vector3d& p1, const Eigen::Vector3d& q0,
                        const Eigen::Vector3d& q1, double& s, double& t) {
  const Eigen::Vector3d d1 = p1 - p0, d2 = q1 - q0, r = p0 - q0;
  const double a = d1.squaredNorm(), e = d2.squaredNorm(), f = d2.dot(r);
  s = 0;
  t = 0;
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

Primitive primitive_of(fcl::CollisionGeometry<double>& g) {
  Primitive p;
  auto segment = [&](Primitive::Kind kind, double radius, double half_length) {
    p.kind = kind;
    p.p0 = Eigen::Vector3d(0, 0, -half_length);
    p.p1 = Eigen::Vector3d(0, 0, half_length);
    p.radius = radius;
    p.half = Eigen::Vector3d(radius, radius, half_length);
  };
  if (auto* c = dynamic_cast<const fcl::Cylinderd*>(&g)) {
    segment(Primitive::Kind::kCylinder, c->radius, c->lz / 2);
  } else if (auto* c = dynamic_cast<const fcl::Capsuled*>(&g)) {
    segment(Primitive::Kind::kCapsule, c->radius, c->lz / 2);
  } else if (auto* s = dynamic_cast<const fcl::Sphered*>(&g)) {
    segment(Primitive::Kind::kSphere, s->radius, 0);
  } else if (auto* b = dynamic_cast<const fcl::Boxd*>(&g)) {
    // Its bounding capsule: the longest axis, with the cross-section's half diagonal.
    p.kind = Primitive::Kind::kBox;
    p.half = b->side / 2;
    int axis = 0;
    p.half.maxCoeff(&axis);
    p.p1 = Eigen::Vector3d::Zero();
    p.p1[axis] = p.half[axis];
    p.p0 = -p.p1;
    double r2 = 0;
    for (int i = 0; i < 3; ++i)
      if (i != axis) r2 += p.half[i] * p.half[i];
    p.radius = std::sqrt(r2);
  } else {
    g.computeLocalAABB();
    p.p0 = p.p1 = p.center = g.aabb_center;
    p.radius = g.aabb_radius;
  }
  return p;
}

Primitive posed(const Primitive& local, const Eigen::Isometry3d& T) {
  Primitive p = local;
  p.p0 = T * local.p0;
  p.p1 = T * local.p1;
  p.center = T * local.center;
  p.axes = T.linear() * local.axes;
  return p;
}

double separation_along(const Primitive& a, const Primitive& b, const Eigen::Vector3d& n, Eigen::Vector3d* sa,
                        Eigen::Vector3d* sb) {
  double low_a, neg_high_b;
  const Eigen::Vector3d xa = support_point(a, n, low_a);
  const Eigen::Vector3d xb = support_point(b, -n, neg_high_b);
  if (sa) *sa = xa;
  if (sb) *sb = xb;
  return low_a + neg_high_b;
}

PrimitiveDistance primitive_distance(const Primitive& a, const Primitive& b, double enough) {
  double s, t;
  const double axes = segment_distance(a.p0, a.p1, b.p0, b.p1, s, t);
  const Eigen::Vector3d ca = a.p0 + s * (a.p1 - a.p0), cb = b.p0 + t * (b.p1 - b.p0);
  double best = axes - a.radius - b.radius;  // the bounding capsules: a lower bound for any shapes
  Eigen::Vector3d direction = axes > kParallel ? Eigen::Vector3d((ca - cb) / axes) : Eigen::Vector3d::UnitZ();
  if (best >= enough) return {best, false, direction};  // far: most pairs of an arm end here
  // Segment shapes whose nearest points are on a cylinder's side (not at its rim) or a round end:
  // the line between the axes' closest points is perpendicular to every axis it meets inside, so
  // the capsules' distance is the shapes'.
  if (is_segment_shape(a.kind) && is_segment_shape(b.kind) && best > 0 && axes > kParallel) {
    auto inside = [](const Primitive& p, double u) { return round_ends(p.kind) || (u > kInside && u < 1 - kInside); };
    if (inside(a, s) && inside(b, t)) return {best, true, direction};
  }
  double faces = -std::numeric_limits<double>::infinity();
  bool faces_exact = false;
  Eigen::Vector3d face_normal = Eigen::Vector3d::UnitZ();
  face_separation(a, b, faces, faces_exact, face_normal, -1.0);
  face_separation(b, a, faces, faces_exact, face_normal, 1.0);
  if (faces >= best) {
    best = faces;
    direction = face_normal;
    if (faces_exact) return {best, true, direction};
  }
  if (best >= enough) return {best, false, direction};
  if (a.kind == Primitive::Kind::kOther || b.kind == Primitive::Kind::kOther) return {best, false, direction};
  // What has no closed form (a cylinder's rim, a box's edge): alternating projections between the
  // two shapes (each step moves a point to the other shape's nearest point, so the points'
  // distance, an upper bound, only falls) until the separation along the points' direction (a
  // lower bound) meets it.
  Eigen::Vector3d xa = closest_point(a, cb);
  for (int k = 0; k < kRefinements; ++k) {
    const Eigen::Vector3d xb = closest_point(b, xa);
    xa = closest_point(a, xb);
    const Eigen::Vector3d gap = xa - xb;
    const double high = gap.norm();
    if (!(high > kParallel)) break;  // touching or overlapping: FCL's penetration depth decides
    const Eigen::Vector3d n = gap / high;
    const double low = separation_along(a, b, n);
    if (low > best) {
      best = low;
      direction = n;
    }
    if (low > 0 && high - low <= kCertified) return {low, true, n};
    if (best >= enough) return {best, false, direction};
  }
  return {best, false, direction};
}

}  // namespace tether

#pragma once
// Closed-form distances between the convex primitives robot and scene collision shapes are made of
// (spheres, capsules, cylinders, boxes), for the cases whose nearest features have one, and a
// lower bound for every case. The collision checker asks this first and FCL's GJK only when
// neither settles a pair: the servo needs every pair twice a cycle, and GJK costs 1.2-1.9 us a pair
// (tether-bench-servo-cycle, collision_distances/*/all_exact: 42 us for 36 pairs, 53 us for 28).
//
// Two certificates of exactness, both from separating planes and supporting points:
//  - a face (a box face or a cylinder's end cap) whose plane separates the other shape, and whose
//    nearest point of the other shape (its support point) projects inside the face: the distance
//    is that point's height above the face (a hand above the table, a link end above the table);
//  - two segment shapes whose axes' closest points are inside both cylinders' lengths (or on a
//    capsule or sphere): the distance is the axes' distance minus both radii (links side by side).
// A third, for what has no closed form (a cylinder's rim, edges): from the best of those
// directions, the gap between the separation along a direction (a lower bound) and the distance
// of the two supporting points (an upper bound) is closed by moving the direction onto the
// points' line, a few times; below 1e-7 m it is exact. Otherwise the largest lower bound is
// returned, not exact, and the caller asks FCL.
#include <limits>

#include <Eigen/Geometry>

#include <fcl/geometry/collision_geometry.h>

namespace tether {

struct Primitive {
  enum class Kind { kSphere, kCapsule, kCylinder, kBox, kOther };
  Kind kind = Kind::kOther;
  // Every kind: a capsule that contains the shape (segment p0-p1, radius). For spheres, capsules
  // and cylinders it is the shape's own axis and radius; kOther has only this (no closed form).
  Eigen::Vector3d p0 = Eigen::Vector3d::Zero(), p1 = Eigen::Vector3d::Zero();
  double radius = 0;
  // Boxes and cylinders: centre, axes (columns; a cylinder's axis is column 2) and half extents
  // (a cylinder's: radius, radius, half length).
  Eigen::Vector3d center = Eigen::Vector3d::Zero();
  Eigen::Matrix3d axes = Eigen::Matrix3d::Identity();
  Eigen::Vector3d half = Eigen::Vector3d::Zero();
};

// The primitive of an FCL geometry in its own frame (kOther: its local AABB's bounding sphere).
Primitive primitive_of(fcl::CollisionGeometry<double>& g);
// The same primitive seen from another frame: T maps the primitive's frame into it.
Primitive posed(const Primitive& local, const Eigen::Isometry3d& T);

struct PrimitiveDistance {
  double value;            // a lower bound on the distance; the distance itself when exact
  bool exact;              // a certificate holds (then value > 0: the shapes are apart)
  Eigen::Vector3d normal;  // when exact: the unit direction from b's nearest point to a's
};
// enough: a lower bound at least this large is returned as soon as it is found (not exact: the
// caller only needs to know the pair is that far; most pairs of an arm end at the capsule bound).
PrimitiveDistance primitive_distance(const Primitive& a, const Primitive& b,
                                     double enough = std::numeric_limits<double>::infinity());

// How far apart a and b are along the unit direction n (pointing from b to a): a's lowest extent
// along n minus b's highest. A lower bound on their distance for any n, the distance itself
// along the nearest points' direction; its change with the shapes' motion is the distance's
// (to first order, by the envelope theorem), so the servo predicts the next cycle's distance
// with it instead of a second exact query. sa and sb receive the supporting points (their
// distance is an upper bound).
double separation_along(const Primitive& a, const Primitive& b, const Eigen::Vector3d& n, Eigen::Vector3d* sa = nullptr,
                        Eigen::Vector3d* sb = nullptr);

// Smallest distance between segments [p0,p1] and [q0,q1] (Ericson, Real-Time Collision
// Detection, 5.1.9); s and t are the closest points' parameters along each.
double segment_distance(const Eigen::Vector3d& p0, const Eigen::Vector3d& p1, const Eigen::Vector3d& q0,
                        const Eigen::Vector3d& q1, double& s, double& t);

}  // namespace tether

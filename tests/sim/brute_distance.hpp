#pragma once
// A referee for collision distances, independent of FCL and of the closed forms: dense points
// over one shape's whole surface, each point's distance to the other shape by clamping in that
// shape's frame (boxes and cylinders, what the shipped arms are made of). An upper bound within
// about a sampling step's square over the radius of the exact distance; slow (milliseconds).
#include <Eigen/Geometry>

#include <algorithm>
#include <cmath>
#include <stdexcept>

#include <fcl/geometry/shape/box.h>
#include <fcl/geometry/shape/cylinder.h>

namespace tether::testing {

inline double point_to_shape(const fcl::CollisionGeometry<double>* g, const Eigen::Isometry3d& T, const Eigen::Vector3d& x) {
  const Eigen::Vector3d l = T.inverse() * x;
  if (auto* b = dynamic_cast<const fcl::Boxd*>(g)) return (l.cwiseAbs() - b->side / 2).cwiseMax(0.0).norm();
  if (auto* c = dynamic_cast<const fcl::Cylinderd*>(g))
    return std::hypot(std::max(std::abs(l.z()) - c->lz / 2, 0.0), std::max(std::hypot(l.x(), l.y()) - c->radius, 0.0));
  throw std::invalid_argument("brute_distance: boxes and cylinders only");
}

// Points over a's surface against b (call both ways for the pair's distance).
inline double surface_to_shape(const fcl::CollisionGeometry<double>* a, const Eigen::Isometry3d& Ta,
                               const fcl::CollisionGeometry<double>* b, const Eigen::Isometry3d& Tb, int n = 300) {
  double best = std::numeric_limits<double>::infinity();
  if (auto* bx = dynamic_cast<const fcl::Boxd*>(a)) {
    const Eigen::Vector3d h = bx->side / 2;
    for (int f = 0; f < 6; ++f) {
      const int ax = f / 2, u = (ax + 1) % 3, v = (ax + 2) % 3;
      for (int i = 0; i <= n; ++i)
        for (int j = 0; j <= n; ++j) {
          Eigen::Vector3d l;
          l[ax] = (f % 2 ? 1 : -1) * h[ax];
          l[u] = -h[u] + 2 * h[u] * i / n;
          l[v] = -h[v] + 2 * h[v] * j / n;
          best = std::min(best, point_to_shape(b, Tb, Ta * l));
        }
    }
    return best;
  }
  auto* c = dynamic_cast<const fcl::Cylinderd*>(a);
  if (!c) throw std::invalid_argument("brute_distance: boxes and cylinders only");
  for (int i = 0; i < n; ++i)
    for (int j = 0; j <= n; ++j) {
      const double th = 2 * M_PI * i / n, u = static_cast<double>(j) / n, r = c->radius, hz = c->lz / 2;
      best = std::min(best, point_to_shape(b, Tb, Ta * Eigen::Vector3d(r * std::cos(th), r * std::sin(th), -hz + 2 * hz * u)));
      best = std::min(best, point_to_shape(b, Tb, Ta * Eigen::Vector3d(r * u * std::cos(th), r * u * std::sin(th), -hz)));
      best = std::min(best, point_to_shape(b, Tb, Ta * Eigen::Vector3d(r * u * std::cos(th), r * u * std::sin(th), hz)));
    }
  return best;
}

inline double brute_distance(const fcl::CollisionGeometry<double>* a, const Eigen::Isometry3d& Ta,
                             const fcl::CollisionGeometry<double>* b, const Eigen::Isometry3d& Tb) {
  return std::min(surface_to_shape(a, Ta, b, Tb), surface_to_shape(b, Tb, a, Ta));
}

}  // namespace tether::testing

#include "sim/follower/scene_obstacles.hpp"

#include <fcl/geometry/shape/box.h>
#include <fcl/geometry/shape/capsule.h>
#include <fcl/geometry/shape/cylinder.h>
#include <fcl/geometry/shape/sphere.h>

#include <sstream>
#include <stdexcept>

namespace tether {

std::vector<Obstacle> static_obstacles(const mjModel* m, const mjData* d, const std::string& base_body,
                                       const std::set<std::string>& robot_bodies) {
  const int base = mj_name2id(m, mjOBJ_BODY, base_body.c_str());
  Eigen::Isometry3d world_from_base = Eigen::Isometry3d::Identity();
  if (base >= 0) {
    const mjtNum* q = d->xquat + 4 * base;
    world_from_base.linear() = Eigen::Quaterniond(q[0], q[1], q[2], q[3]).toRotationMatrix();
    world_from_base.translation() = Eigen::Vector3d(d->xpos[3 * base], d->xpos[3 * base + 1], d->xpos[3 * base + 2]);
  }
  std::vector<Obstacle> out;
  for (int g = 0; g < m->ngeom; ++g) {
    const int body = m->geom_bodyid[g];
    if (m->body_weldid[body] != 0) continue;                               // moves: not static
    if (m->geom_contype[g] == 0 && m->geom_conaffinity[g] == 0) continue;  // visual only (goal zone)
    const char* bname = mj_id2name(m, mjOBJ_BODY, body);
    if (bname && robot_bodies.count(bname)) continue;
    const mjtNum* s = m->geom_size + 3 * g;
    Obstacle o;
    const char* gname = mj_id2name(m, mjOBJ_GEOM, g);
    o.name = gname ? gname : "geom" + std::to_string(g);
    std::ostringstream desc;
    switch (m->geom_type[g]) {
      case mjGEOM_BOX:
        o.geometry = std::make_shared<fcl::Boxd>(2 * s[0], 2 * s[1], 2 * s[2]);
        desc << "box " << 2 * s[0] << "x" << 2 * s[1] << "x" << 2 * s[2];
        break;
      case mjGEOM_SPHERE:
        o.geometry = std::make_shared<fcl::Sphered>(s[0]);
        desc << "sphere r=" << s[0];
        break;
      case mjGEOM_CYLINDER:
        o.geometry = std::make_shared<fcl::Cylinderd>(s[0], 2 * s[1]);
        desc << "cylinder r=" << s[0] << " l=" << 2 * s[1];
        break;
      case mjGEOM_CAPSULE:
        o.geometry = std::make_shared<fcl::Capsuled>(s[0], 2 * s[1]);
        desc << "capsule r=" << s[0] << " l=" << 2 * s[1];
        break;
      default:
        throw std::runtime_error("static geom '" + o.name +
                                 "' has a type the collision checker does not cover (use boxes, "
                                 "spheres, cylinders or capsules)");
    }
    o.description = desc.str();
    Eigen::Isometry3d world_from_geom = Eigen::Isometry3d::Identity();
    Eigen::Matrix3d R;
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 3; ++c) R(r, c) = d->geom_xmat[9 * g + 3 * r + c];
    world_from_geom.linear() = R;
    world_from_geom.translation() = Eigen::Vector3d(d->geom_xpos[3 * g], d->geom_xpos[3 * g + 1], d->geom_xpos[3 * g + 2]);
    o.pose = world_from_base.inverse() * world_from_geom;
    out.push_back(std::move(o));
  }
  return out;
}

std::vector<Obstacle> read_scene_obstacles(const std::string& scene_path, const std::string& base_body,
                                           const std::set<std::string>& robot_bodies) {
  char err[1000] = "";
  mjModel* m = mj_loadXML(scene_path.c_str(), nullptr, err, sizeof err);
  if (!m) throw std::runtime_error(scene_path + ": " + err);
  mjData* d = mj_makeData(m);
  mj_forward(m, d);
  std::vector<Obstacle> obstacles;
  try {
    obstacles = static_obstacles(m, d, base_body, robot_bodies);
  } catch (...) {
    mj_deleteData(d);
    mj_deleteModel(m);
    throw;
  }
  mj_deleteData(d);
  mj_deleteModel(m);
  return obstacles;
}

}  // namespace tether

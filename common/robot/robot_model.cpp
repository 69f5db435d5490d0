#include "common/robot/robot_model.hpp"

#include <cmath>

#include <fcl/geometry/shape/box.h>
#include <fcl/geometry/shape/cylinder.h>
#include <fcl/geometry/shape/sphere.h>
#include <kdl/frames.hpp>
#include <urdf_parser/urdf_parser.h>

#include "common/robot/urdf_kdl.hpp"

#include <algorithm>
#include <fstream>
#include <sstream>
#include <stdexcept>

namespace tether {
namespace {

void add_shapes(const urdf::Link& link, std::vector<CollisionShape>& out, const std::string& source) {
  for (const auto& c : link.collision_array) {
    if (!c || !c->geometry) continue;
    CollisionShape s;
    s.link = link.name;
    s.link_from_shape = to_eigen(c->origin);
    std::ostringstream d;
    switch (c->geometry->type) {
      case urdf::Geometry::BOX: {
        auto* b = static_cast<urdf::Box*>(c->geometry.get());
        s.geometry = std::make_shared<fcl::Boxd>(b->dim.x, b->dim.y, b->dim.z);
        d << "box " << b->dim.x << "x" << b->dim.y << "x" << b->dim.z;
        break;
      }
      case urdf::Geometry::CYLINDER: {
        auto* cy = static_cast<urdf::Cylinder*>(c->geometry.get());
        s.geometry = std::make_shared<fcl::Cylinderd>(cy->radius, cy->length);
        d << "cylinder r=" << cy->radius << " l=" << cy->length;
        break;
      }
      case urdf::Geometry::SPHERE: {
        auto* sp = static_cast<urdf::Sphere*>(c->geometry.get());
        s.geometry = std::make_shared<fcl::Sphered>(sp->radius);
        d << "sphere r=" << sp->radius;
        break;
      }
      default: {
        // A mesh dropped here would be a link the collision limits let through anything.
        const auto* mesh = dynamic_cast<const urdf::Mesh*>(c->geometry.get());
        throw std::runtime_error(source + ": link '" + link.name + "': collision geometry is a mesh (" +
                                 (mesh ? mesh->filename : "?") +
                                 "); the collision limits take boxes, cylinders and spheres: give the link primitive "
                                 "<collision> geometry (a visual mesh may stay)");
      }
    }
    s.description = d.str();
    out.push_back(std::move(s));
  }
}

// The shapes of a link that hangs off the chain, in its chain parent's frame: through a fixed
// joint as they are; through a prismatic joint as their envelope over its travel (a box along
// one of its own axes grows exactly; any other shape is repeated every 1 cm of the travel).
void add_off_chain_shapes(const urdf::Joint& j, const urdf::Link& child, const std::string& parent,
                          std::vector<CollisionShape>& out, const std::string& source) {
  std::vector<CollisionShape> own;
  add_shapes(child, own, source);
  const Eigen::Isometry3d parent_from_joint = to_eigen(j.parent_to_joint_origin_transform);
  for (auto& sh : own) {
    sh.link = parent;
    sh.description += " (" + child.name + ")";
    if (j.type == urdf::Joint::FIXED) {
      sh.link_from_shape = parent_from_joint * sh.link_from_shape;
      out.push_back(sh);
      continue;
    }
    const double lo = j.limits ? j.limits->lower : 0, hi = j.limits ? j.limits->upper : 0;
    const Eigen::Vector3d axis(j.axis.x, j.axis.y, j.axis.z);
    // The box case: the travel along one of the box's axes lengthens it and moves its centre.
    if (auto* box = dynamic_cast<fcl::Boxd*>(sh.geometry.get())) {
      const Eigen::Vector3d a_shape = sh.link_from_shape.linear().transpose() * axis;
      for (int k = 0; k < 3; ++k) {
        if (std::abs(std::abs(a_shape[k]) - 1.0) > 1e-9) continue;
        Eigen::Vector3d side = box->side;
        side[k] += (hi - lo);
        CollisionShape grown = sh;
        grown.geometry = std::make_shared<fcl::Boxd>(side);
        grown.link_from_shape = parent_from_joint * Eigen::Translation3d(axis * 0.5 * (lo + hi)) * sh.link_from_shape;
        grown.description += " over its travel";
        out.push_back(grown);
        box = nullptr;
        break;
      }
      if (!box) continue;
    }
    const int copies = std::max(2, static_cast<int>(std::ceil((hi - lo) / 0.01)) + 1);
    for (int c = 0; c < copies; ++c) {
      CollisionShape at = sh;
      const double x = lo + (hi - lo) * c / (copies - 1);
      at.link_from_shape = parent_from_joint * Eigen::Translation3d(axis * x) * sh.link_from_shape;
      out.push_back(at);
    }
  }
}

}  // namespace

Eigen::Isometry3d to_eigen(const KDL::Frame& f) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) T.linear()(r, c) = f.M(r, c);
    T.translation()[r] = f.p[r];
  }
  return T;
}

RobotModel RobotModel::load_urdf_file(const std::string& path, const RobotModelOptions& options) {
  std::ifstream in(path);
  if (!in) throw std::runtime_error(path + ": cannot read URDF");
  std::stringstream text;
  text << in.rdbuf();
  return load_urdf_string(text.str(), options, path);
}

RobotModel RobotModel::load_urdf_string(const std::string& xml, const RobotModelOptions& options, const std::string& source) {
  urdf::ModelInterfaceSharedPtr urdf = urdf::parseURDF(xml);
  if (!urdf) throw std::runtime_error(source + ": URDF does not parse");
  RobotModel m;
  m.name_ = urdf->getName();
  m.options_ = options;
  if (!urdf->getLink(options.base_link)) throw std::runtime_error(source + ": no base link '" + options.base_link + "'");
  urdf::LinkConstSharedPtr tip = urdf->getLink(options.tip_link);
  if (!tip) throw std::runtime_error(source + ": no tip link '" + options.tip_link + "'");

  // Walk from the tip up to the base.
  std::vector<urdf::LinkConstSharedPtr> path;
  for (urdf::LinkConstSharedPtr l = tip; l; l = l->getParent()) {
    path.push_back(l);
    if (l->name == options.base_link) break;
  }
  if (path.back()->name != options.base_link)
    throw std::runtime_error(source + ": '" + options.tip_link + "' is not below '" + options.base_link + "'");
  std::reverse(path.begin(), path.end());

  add_shapes(*path.front(), m.shapes_, source);
  for (size_t i = 1; i < path.size(); ++i) {
    const urdf::Link& link = *path[i];
    const urdf::Joint& j = *link.parent_joint;
    const KDL::Joint kj = to_kdl_joint(j, source);
    m.chain_.addSegment(KDL::Segment(link.name, kj, to_kdl(j.parent_to_joint_origin_transform)));
    m.segment_links_.push_back(link.name);
    m.adjacent_.emplace_back(path[i - 1]->name, link.name);
    if (kj.getType() != KDL::Joint::Fixed) {
      const bool continuous = j.type == urdf::Joint::CONTINUOUS;
      if (!continuous && !j.limits) throw std::runtime_error(source + ": joint '" + j.name + "' has no <limit>");
      JointLimits lim{j.name,
                      continuous ? -1e9 : j.limits->lower,
                      continuous ? 1e9 : j.limits->upper,
                      j.limits ? j.limits->velocity : 0.0,
                      j.limits ? j.limits->effort : 0.0,
                      continuous};
      if (!(lim.velocity > 0) || !std::isfinite(lim.velocity))
        throw std::runtime_error(source + ": joint '" + j.name + "' needs a positive, finite velocity limit");
      if (!continuous && !(lim.lower <= lim.upper && std::isfinite(lim.lower) && std::isfinite(lim.upper)))
        throw std::runtime_error(source + ": joint '" + j.name + "' has lower limit " + std::to_string(lim.lower) +
                                 " above its upper limit " + std::to_string(lim.upper) + " (or one is not finite)");
      m.limits_.push_back(lim);
    }
    add_shapes(link, m.shapes_, source);
  }
  if (options.off_chain_envelopes)
    for (const auto& on_chain : path)
      for (const auto& j : on_chain->child_joints) {
        const auto child = urdf->getLink(j->child_link_name);
        const bool on_path = std::any_of(path.begin(), path.end(), [&](const auto& l) { return l->name == j->child_link_name; });
        if (!child || on_path) continue;
        if (j->type == urdf::Joint::FIXED || j->type == urdf::Joint::PRISMATIC)
          add_off_chain_shapes(*j, *child, on_chain->name, m.shapes_, source);
      }
  // Links that hang off the chain (e.g. fingers) are collision bodies of their chain parent's
  // neighbourhood; they move with joints outside the chain and are handled by their owners.
  if (!options.tip_offset.matrix().isIdentity()) {
    const Eigen::Isometry3d& T = options.tip_offset;
    KDL::Frame f;
    for (int r = 0; r < 3; ++r) {
      for (int c = 0; c < 3; ++c) f.M(r, c) = T.linear()(r, c);
      f.p[r] = T.translation()[r];
    }
    m.chain_.addSegment(KDL::Segment(options.tip_link + "_offset", KDL::Joint(KDL::Joint::Fixed), f));
    m.segment_links_.push_back(options.tip_link + "_offset");
  }
  m.fk_ = std::make_unique<KDL::ChainFkSolverPos_recursive>(m.chain_);
  return m;
}

RobotModel::RobotModel(const RobotModel& o)
    : name_(o.name_),
      options_(o.options_),
      chain_(o.chain_),
      limits_(o.limits_),
      segment_links_(o.segment_links_),
      shapes_(o.shapes_),
      adjacent_(o.adjacent_),
      fk_(std::make_unique<KDL::ChainFkSolverPos_recursive>(chain_)) {}

RobotModel::RobotModel(RobotModel&& o) noexcept
    : name_(std::move(o.name_)),
      options_(std::move(o.options_)),
      chain_(std::move(o.chain_)),
      limits_(std::move(o.limits_)),
      segment_links_(std::move(o.segment_links_)),
      shapes_(std::move(o.shapes_)),
      adjacent_(std::move(o.adjacent_)),
      fk_(std::make_unique<KDL::ChainFkSolverPos_recursive>(chain_)) {}

RobotModel& RobotModel::operator=(const RobotModel& o) {
  if (this != &o) *this = RobotModel(o);
  return *this;
}

RobotModel& RobotModel::operator=(RobotModel&& o) noexcept {
  name_ = std::move(o.name_);
  options_ = std::move(o.options_);
  chain_ = std::move(o.chain_);
  limits_ = std::move(o.limits_);
  segment_links_ = std::move(o.segment_links_);
  shapes_ = std::move(o.shapes_);
  adjacent_ = std::move(o.adjacent_);
  fk_ = std::make_unique<KDL::ChainFkSolverPos_recursive>(chain_);
  return *this;
}

RobotModel::~RobotModel() = default;

std::vector<std::string> RobotModel::joint_names() const {
  std::vector<std::string> n;
  for (const auto& l : limits_) n.push_back(l.name);
  return n;
}

Eigen::Isometry3d RobotModel::forward_kinematics(const Eigen::VectorXd& q) const {
  if (q.size() != num_joints())
    throw std::invalid_argument("forward_kinematics: expected " + std::to_string(num_joints()) + " joints, got " +
                                std::to_string(q.size()));
  KDL::JntArray jq(num_joints());
  jq.data = q;
  KDL::Frame f;
  if (fk_->JntToCart(jq, f) < 0) throw std::runtime_error("KDL forward kinematics failed");
  return to_eigen(f);
}

std::vector<Eigen::Isometry3d> RobotModel::link_poses(const Eigen::VectorXd& q) const {
  // One pass down the chain, the same products in the same order as KDL's JntToCart does for each
  // segment (bit-identical), instead of one JntToCart per segment (quadratic in the segments).
  std::vector<Eigen::Isometry3d> out;
  out.reserve(chain_.getNrOfSegments());
  KDL::Frame f = KDL::Frame::Identity();
  unsigned j = 0;
  for (unsigned s = 0; s < chain_.getNrOfSegments(); ++s) {
    const KDL::Segment& seg = chain_.getSegment(s);
    if (seg.getJoint().getType() != KDL::Joint::Fixed)
      f = f * seg.pose(q[j++]);
    else
      f = f * seg.pose(0.0);
    out.push_back(to_eigen(f));
  }
  return out;
}

bool RobotModel::adjacent(const std::string& a, const std::string& b) const {
  for (const auto& [p, c] : adjacent_)
    if ((p == a && c == b) || (p == b && c == a)) return true;
  return false;
}

}  // namespace tether

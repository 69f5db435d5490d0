#include "common/hand/hand_model.hpp"

#include <fcl/geometry/shape/box.h>
#include <fcl/geometry/shape/capsule.h>
#include <fcl/narrowphase/collision.h>
#include <fcl/narrowphase/detail/primitive_shape_algorithm/capsule_capsule.h>
#include <fcl/narrowphase/distance.h>
#include <toml++/toml.h>

#include "common/config.hpp"
#include <urdf_parser/urdf_parser.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <map>
#include <set>
#include <sstream>
#include <stdexcept>

#include "common/robot/urdf_kdl.hpp"

namespace tether {
namespace {

fcl::Transform3d to_fcl(const Eigen::Isometry3d& T) {
  fcl::Transform3d t = fcl::Transform3d::Identity();
  t.linear() = T.linear();
  t.translation() = T.translation();
  return t;
}

// A link's collision: a box, or a capsule written as URDF can (a cylinder and a sphere of its
// radius at each end of its axis).
std::vector<HandModel::Body> link_bodies(const urdf::Link& link, const std::string& source) {
  const urdf::Cylinder* cyl = nullptr;
  urdf::Pose cyl_origin;
  std::vector<std::pair<const urdf::Sphere*, urdf::Pose>> spheres;
  std::vector<HandModel::Body> out;
  for (const auto& c : link.collision_array) {
    if (!c || !c->geometry) continue;
    switch (c->geometry->type) {
      case urdf::Geometry::BOX: {
        auto* b = static_cast<urdf::Box*>(c->geometry.get());
        HandModel::Body body;
        body.link = link.name;
        body.geometry = std::make_shared<fcl::Boxd>(b->dim.x, b->dim.y, b->dim.z);
        body.link_from_shape = to_eigen(c->origin);
        body.bounding_radius = 0.5 * std::sqrt(b->dim.x * b->dim.x + b->dim.y * b->dim.y + b->dim.z * b->dim.z);
        std::ostringstream d;
        d << "box " << b->dim.x << "x" << b->dim.y << "x" << b->dim.z;
        body.description = d.str();
        out.push_back(std::move(body));
        break;
      }
      case urdf::Geometry::CYLINDER:
        if (cyl) throw std::runtime_error(source + ": link '" + link.name + "' has two cylinders (one capsule per link)");
        cyl = static_cast<urdf::Cylinder*>(c->geometry.get());
        cyl_origin = c->origin;
        break;
      case urdf::Geometry::SPHERE:
        spheres.emplace_back(static_cast<urdf::Sphere*>(c->geometry.get()), c->origin);
        break;
      default:
        throw std::runtime_error(source + ": link '" + link.name + "' has a collision shape that is not a box or a capsule");
    }
  }
  if (!cyl && spheres.empty()) return out;
  if (!cyl || spheres.size() != 2)
    throw std::runtime_error(source + ": link '" + link.name + "': a capsule is one cylinder and two end spheres");
  const Eigen::Isometry3d T = to_eigen(cyl_origin);
  const Eigen::Vector3d axis = T.linear().col(2);
  for (const auto& [sp, pose] : spheres) {
    const Eigen::Vector3d p = to_eigen(pose).translation();
    const double along = std::abs((p - T.translation()).dot(axis));
    const double off = ((p - T.translation()) - (p - T.translation()).dot(axis) * axis).norm();
    if (std::abs(sp->radius - cyl->radius) > 1e-9 || std::abs(along - cyl->length / 2) > 1e-6 || off > 1e-6)
      throw std::runtime_error(source + ": link '" + link.name + "': the spheres are not the cylinder's end caps");
  }
  HandModel::Body body;
  body.link = link.name;
  body.geometry = std::make_shared<fcl::Capsuled>(cyl->radius, cyl->length);
  body.link_from_shape = T;
  body.bounding_radius = cyl->length / 2 + cyl->radius;
  std::ostringstream d;
  d << "capsule r=" << cyl->radius << " l=" << cyl->length;
  body.description = d.str();
  out.push_back(std::move(body));
  return out;
}

}  // namespace

HandModel HandModel::load(const std::string& toml_path) {
  const toml::table t = Config::read_table(toml_path);
  HandModel m;
  m.name_ = t["hand"]["name"].value_or(std::string());
  m.palm_link_ = t["hand"]["palm_link"].value_or(std::string());
  const std::string urdf_rel = t["hand"]["urdf"].value_or(std::string());
  if (m.name_.empty() || m.palm_link_.empty() || urdf_rel.empty())
    throw std::runtime_error(toml_path + ": [hand] needs name, urdf and palm_link");
  const std::string urdf_path = (std::filesystem::path(toml_path).parent_path() / urdf_rel).string();
  std::ifstream in(urdf_path);
  if (!in) throw std::runtime_error(urdf_path + ": cannot read URDF");
  std::stringstream text;
  text << in.rdbuf();
  urdf::ModelInterfaceSharedPtr urdf = urdf::parseURDF(text.str());
  if (!urdf) throw std::runtime_error(urdf_path + ": URDF does not parse");
  urdf::LinkConstSharedPtr palm = urdf->getLink(m.palm_link_);
  if (!palm) throw std::runtime_error(urdf_path + ": no palm link '" + m.palm_link_ + "'");

  for (auto&& [key, value] : *t["hand"].as_table()) {
    const std::string k(key.str());
    if (k.rfind("knuckle_", 0) != 0) continue;
    const toml::array* a = value.as_array();
    if (!a || a->size() != 3) throw std::runtime_error(toml_path + ": " + k + " must be [x, y, z]");
    m.knuckles_.emplace_back(k.substr(8),
                             Eigen::Vector3d(a->get(0)->value_or(0.0), a->get(1)->value_or(0.0), a->get(2)->value_or(0.0)));
  }

  // The palm's own collision bodies first.
  for (auto& b : link_bodies(*palm, urdf_path)) m.bodies_.push_back(std::move(b));
  std::map<std::string, int> joint_index;
  std::vector<std::pair<int, urdf::JointMimicSharedPtr>> mimics;
  const toml::array* fingers = t["finger"].as_array();
  if (!fingers || fingers->empty()) throw std::runtime_error(toml_path + ": no [[finger]]");
  for (const auto& fnode : *fingers) {
    const toml::table* ft = fnode.as_table();
    Finger f;
    f.name = ft ? (*ft)["name"].value_or(std::string()) : std::string();
    f.tip_link = ft ? (*ft)["tip_link"].value_or(std::string()) : std::string();
    urdf::LinkConstSharedPtr tip = urdf->getLink(f.tip_link);
    if (f.name.empty() || !tip)
      throw std::runtime_error(toml_path + ": finger '" + f.name + "' has no tip link '" + f.tip_link + "' in the URDF");
    std::vector<urdf::LinkConstSharedPtr> path;
    for (urdf::LinkConstSharedPtr l = tip; l && l->name != m.palm_link_; l = l->getParent()) path.push_back(l);
    if (path.empty() || !path.back()->getParent() || path.back()->getParent()->name != m.palm_link_)
      throw std::runtime_error(urdf_path + ": '" + f.tip_link + "' is not below '" + m.palm_link_ + "'");
    std::reverse(path.begin(), path.end());
    const int finger_i = static_cast<int>(m.fingers_.size());
    for (const auto& l : path) {
      const urdf::Joint& j = *l->parent_joint;
      const KDL::Joint kj = to_kdl_joint(j, urdf_path);
      f.chain.addSegment(KDL::Segment(l->name, kj, to_kdl(j.parent_to_joint_origin_transform)));
      if (kj.getType() != KDL::Joint::Fixed) {
        if (kj.getType() != KDL::Joint::RotAxis)
          throw std::runtime_error(urdf_path + ": joint '" + j.name + "': hand joints must be revolute");
        if (!j.limits) throw std::runtime_error(urdf_path + ": joint '" + j.name + "' has no <limit>");
        const int idx = static_cast<int>(m.limits_.size());
        joint_index[j.name] = idx;
        m.limits_.push_back({j.name, j.limits->lower, j.limits->upper, j.limits->velocity, j.limits->effort, false});
        f.joints.push_back(idx);
        if (j.mimic) mimics.emplace_back(idx, j.mimic);
      }
      int body = -1;
      for (auto& b : link_bodies(*l, urdf_path)) {
        b.finger = finger_i;
        b.segment = static_cast<int>(f.chain.getNrOfSegments()) - 1;
        body = static_cast<int>(m.bodies_.size());
        m.bodies_.push_back(std::move(b));
      }
      f.segment_body.push_back(body);
    }
    if (const toml::array* names = (*ft)["joints"].as_array()) {
      std::vector<std::string> listed, found;
      for (const auto& n : *names) listed.push_back(n.value_or(std::string()));
      for (int idx : f.joints) found.push_back(m.limits_[idx].name);
      if (listed != found)
        throw std::runtime_error(toml_path + ": finger '" + f.name + "' lists joints that are not its URDF chain");
    }
    m.fingers_.push_back(std::move(f));
  }

  // Variables: every joint that mimics no other.
  const int n = m.num_joints();
  m.joint_variable_.assign(n, -1);
  m.joint_multiplier_.assign(n, 1.0);
  m.joint_offset_.assign(n, 0.0);
  std::set<int> followers;
  for (const auto& [idx, mim] : mimics) followers.insert(idx);
  for (int j = 0; j < n; ++j)
    if (!followers.count(j)) {
      m.joint_variable_[j] = static_cast<int>(m.variable_joint_.size());
      m.variable_joint_.push_back(j);
    }
  for (const auto& [idx, mim] : mimics) {
    auto it = joint_index.find(mim->joint_name);
    if (it == joint_index.end() || followers.count(it->second))
      throw std::runtime_error(urdf_path + ": joint '" + m.limits_[idx].name + "' mimics '" + mim->joint_name +
                               "', which is not an independent hand joint");
    m.joint_variable_[idx] = m.joint_variable_[it->second];
    m.joint_multiplier_[idx] = mim->multiplier;
    m.joint_offset_[idx] = mim->offset;
  }
  const int nv = m.num_variables();
  m.var_lower_.resize(nv);
  m.var_upper_.resize(nv);
  for (int v = 0; v < nv; ++v) {
    m.var_lower_[v] = m.limits_[m.variable_joint_[v]].lower;
    m.var_upper_[v] = m.limits_[m.variable_joint_[v]].upper;
  }
  for (int j = 0; j < n; ++j) {
    const int v = m.joint_variable_[j];
    const double k = m.joint_multiplier_[j], off = m.joint_offset_[j];
    if (m.variable_joint_[v] == j || k == 0) continue;
    double lo = (m.limits_[j].lower - off) / k, hi = (m.limits_[j].upper - off) / k;
    if (k < 0) std::swap(lo, hi);
    m.var_lower_[v] = std::max(m.var_lower_[v], lo);
    m.var_upper_[v] = std::min(m.var_upper_[v], hi);
  }
  for (int v = 0; v < nv; ++v)
    if (m.var_lower_[v] > m.var_upper_[v])
      throw std::runtime_error(urdf_path + ": joint '" + m.limits_[m.variable_joint_[v]].name +
                               "' and its mimics have no common range");

  // Self-collision pairs: bodies of different fingers, and the palm against every finger body,
  // except the pairs the TOML allows to touch.
  std::set<std::pair<std::string, std::string>> allowed;
  if (const toml::array* ac = t["hand"]["allowed_contact"].as_array())
    for (const auto& e : *ac) {
      const toml::array* p = e.as_array();
      if (!p || p->size() != 2) throw std::runtime_error(toml_path + ": allowed_contact entries are [link, link]");
      const std::string a = p->get(0)->value_or(std::string()), b = p->get(1)->value_or(std::string());
      allowed.insert({a, b});
      allowed.insert({b, a});
    }
  for (int a = 0; a < static_cast<int>(m.bodies_.size()); ++a)
    for (int b = a + 1; b < static_cast<int>(m.bodies_.size()); ++b) {
      const Body& A = m.bodies_[a];
      const Body& B = m.bodies_[b];
      if (A.finger == B.finger) continue;  // serial neighbours (or both the palm)
      if (allowed.count({A.link, B.link})) continue;
      m.pairs_.push_back({a, b});
    }
  return m;
}

int HandModel::finger_index(const std::string& name) const {
  for (size_t i = 0; i < fingers_.size(); ++i)
    if (fingers_[i].name == name) return static_cast<int>(i);
  return -1;
}

std::vector<std::string> HandModel::joint_names() const {
  std::vector<std::string> n;
  for (const auto& l : limits_) n.push_back(l.name);
  return n;
}

std::vector<int> HandModel::finger_variables(int finger) const {
  std::vector<int> out;
  for (int j : fingers_[finger].joints)
    if (variable_joint_[joint_variable_[j]] == j) out.push_back(joint_variable_[j]);
  return out;
}

Eigen::Vector3d HandModel::knuckle(const std::string& finger) const {
  for (const auto& [n, p] : knuckles_)
    if (n == finger) return p;
  throw std::runtime_error(name_ + ": no knuckle_" + finger + " in the hand's TOML");
}

Eigen::VectorXd HandModel::joints_from_variables(const Eigen::VectorXd& v) const {
  Eigen::VectorXd q(num_joints());
  for (int j = 0; j < num_joints(); ++j) q[j] = joint_multiplier_[j] * v[joint_variable_[j]] + joint_offset_[j];
  return q;
}

Eigen::VectorXd HandModel::variables_from_joints(const Eigen::VectorXd& q) const {
  Eigen::VectorXd v(num_variables());
  for (int i = 0; i < num_variables(); ++i) v[i] = q[variable_joint_[i]];
  return v;
}

void HandModel::kinematics(const Eigen::VectorXd& v, Kinematics& out, bool jacobians) const {
  const size_t nf = fingers_.size();
  out.tips.resize(nf);
  out.segment_frames.resize(nf);
  out.joint_axes.resize(nf);
  out.joint_origins.resize(nf);
  if (jacobians) out.tip_jacobians.resize(nf);
  for (size_t f = 0; f < nf; ++f) {
    const Finger& fi = fingers_[f];
    const unsigned ns = fi.chain.getNrOfSegments();
    out.segment_frames[f].resize(ns);
    out.joint_axes[f].resize(ns);
    out.joint_origins[f].resize(ns);
    KDL::Frame F = KDL::Frame::Identity();
    size_t movable = 0;
    for (unsigned s = 0; s < ns; ++s) {
      const KDL::Segment& seg = fi.chain.getSegment(s);
      double q = 0;
      if (seg.getJoint().getType() != KDL::Joint::Fixed) {
        const int j = fi.joints[movable++];
        q = joint_multiplier_[j] * v[joint_variable_[j]] + joint_offset_[j];
        const KDL::Vector a = F.M * seg.getJoint().JointAxis();
        const KDL::Vector o = F * seg.getJoint().JointOrigin();
        out.joint_axes[f][s] = Eigen::Vector3d(a.x(), a.y(), a.z());
        out.joint_origins[f][s] = Eigen::Vector3d(o.x(), o.y(), o.z());
      }
      F = F * seg.pose(q);
      out.segment_frames[f][s] = to_eigen(F);
    }
    out.tips[f] = Eigen::Vector3d(F.p.x(), F.p.y(), F.p.z());
    if (jacobians) point_jacobian(out, static_cast<int>(f), static_cast<int>(ns) - 1, out.tips[f], out.tip_jacobians[f]);
  }
}

void HandModel::point_jacobian(const Kinematics& k, int finger, int segment, const Eigen::Vector3d& p,
                               Eigen::Matrix<double, 3, Eigen::Dynamic>& out) const {
  out.setZero(3, num_variables());
  if (finger < 0) return;  // the palm does not move
  const Finger& fi = fingers_[finger];
  size_t movable = 0;
  for (int s = 0; s <= segment; ++s) {
    if (fi.chain.getSegment(s).getJoint().getType() == KDL::Joint::Fixed) continue;
    const int j = fi.joints[movable++];
    out.col(joint_variable_[j]) += joint_multiplier_[j] * k.joint_axes[finger][s].cross(p - k.joint_origins[finger][s]);
  }
}

Eigen::Isometry3d HandModel::body_pose(const Kinematics& k, int body) const {
  const Body& b = bodies_[body];
  if (b.finger < 0) return b.link_from_shape;
  return k.segment_frames[b.finger][b.segment] * b.link_from_shape;
}

HandModel::Distance HandModel::pair_distance(const Kinematics& k, const Pair& p, double exact_below_m) const {
  const Body& A = bodies_[p.a];
  const Body& B = bodies_[p.b];
  const Eigen::Isometry3d Ta = body_pose(k, p.a), Tb = body_pose(k, p.b);
  Distance d;
  const double bound = (Ta.translation() - Tb.translation()).norm() - A.bounding_radius - B.bounding_radius;
  if (bound >= exact_below_m) {
    d.distance_m = bound;
    return d;
  }
  d.exact = true;
  const auto* ca = dynamic_cast<const fcl::Capsuled*>(A.geometry.get());
  const auto* cb = dynamic_cast<const fcl::Capsuled*>(B.geometry.get());
  if (ca && cb) {
    // FCL's exact capsule-capsule distance, signed. Its generic path (fcl::distance) reports
    // about 0 for crossing capsules and then asserts in its penetration fallback, and GST_INDEP's
    // penetration depth has the wrong sign (both measured on Debian's FCL 0.7.0).
    double dist = 0;
    Eigen::Vector3d pa, pb;
    fcl::detail::capsuleCapsuleDistance(*ca, to_fcl(Ta), *cb, to_fcl(Tb), &dist, &pa, &pb);
    d.distance_m = dist;
    d.point_a = pa;
    d.point_b = pb;
    const Eigen::Vector3d u = pa - pb;  // the witness points swap sides in penetration
    d.direction = u.norm() > 1e-12 ? Eigen::Vector3d((dist < 0 ? -1.0 : 1.0) * u.normalized()) : Eigen::Vector3d::Zero();
    return d;
  }
  // The palm box against a capsule: a contact query first (libccd's penetration depth is the
  // usable one), then GJK distance when apart.
  fcl::CollisionRequestd creq(1, true);
  creq.gjk_solver_type = fcl::GST_LIBCCD;
  fcl::CollisionResultd cres;
  fcl::collide(A.geometry.get(), to_fcl(Ta), B.geometry.get(), to_fcl(Tb), creq, cres);
  if (cres.isCollision()) {
    const auto& c = cres.getContact(0);
    d.distance_m = -std::abs(c.penetration_depth);
    d.point_a = c.pos;
    d.point_b = c.pos;
    d.direction = -c.normal.normalized();  // FCL's normal points from a to b
    return d;
  }
  fcl::DistanceRequestd req(true);
  req.gjk_solver_type = fcl::GST_INDEP;
  fcl::DistanceResultd res;
  fcl::distance(A.geometry.get(), to_fcl(Ta), B.geometry.get(), to_fcl(Tb), req, res);
  d.distance_m = std::max(res.min_distance, 0.0);
  d.point_a = res.nearest_points[0];
  d.point_b = res.nearest_points[1];
  const Eigen::Vector3d u = d.point_a - d.point_b;
  d.direction = u.norm() > 1e-12 ? Eigen::Vector3d(u.normalized()) : Eigen::Vector3d::Zero();
  return d;
}

double HandModel::min_self_distance(const Kinematics& k, int* pair_index) const {
  double best = std::numeric_limits<double>::infinity();
  int best_i = -1;
  for (size_t i = 0; i < pairs_.size(); ++i) {
    const Distance d = pair_distance(k, pairs_[i], best);
    if (d.exact && d.distance_m < best) {
      best = d.distance_m;
      best_i = static_cast<int>(i);
    }
  }
  if (pair_index) *pair_index = best_i;
  return best;
}

}  // namespace tether

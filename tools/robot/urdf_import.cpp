#include "tools/robot/urdf_import.hpp"

#include <mujoco/mujoco.h>
#include <urdf_parser/urdf_parser.h>

#include <Eigen/Geometry>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <functional>
#include <iomanip>
#include <map>
#include <memory>
#include <set>
#include <sstream>
#include <stdexcept>

#include "common/data_dir.hpp"
#include "common/robot/collision_checker.hpp"
#include "common/robot/robot_description.hpp"
#include "common/robot/robot_model.hpp"
#include "services/planner/motion_planner.hpp"
#include "services/servo/servo_node.hpp"
#include "sim/follower/scene_obstacles.hpp"
#include "tools/robot/task_home.hpp"

namespace tether {
namespace fs = std::filesystem;

namespace {

std::string num(double v) {
  if (std::abs(v) < 1e-12) v = 0;
  std::ostringstream o;
  o << std::setprecision(10) << v;
  return o.str();
}

std::string vec3(double x, double y, double z) {
  return num(x) + " " + num(y) + " " + num(z);
}

// MJCF "pos" and "quat" attributes of a URDF pose (quat w x y z; both omitted when identity).
std::string pose_attrs(const urdf::Pose& p) {
  std::string out;
  const auto& t = p.position;
  if (t.x != 0 || t.y != 0 || t.z != 0) out += " pos=\"" + vec3(t.x, t.y, t.z) + "\"";
  const auto& r = p.rotation;
  if (std::abs(r.w - 1.0) > 1e-12) out += " quat=\"" + num(r.w) + " " + vec3(r.x, r.y, r.z) + "\"";
  return out;
}

std::string read_file(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw std::runtime_error(path + ": cannot read");
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

void write_file(const std::string& path, const std::string& text) {
  std::ofstream out(path);
  out << text;
  if (!out) throw std::runtime_error(path + ": cannot write");
}

bool movable(const urdf::Joint& j) {
  return j.type == urdf::Joint::REVOLUTE || j.type == urdf::Joint::CONTINUOUS || j.type == urdf::Joint::PRISMATIC;
}

struct Emitter {
  const urdf::ModelInterface& model;
  const UrdfImportOptions& opt;
  UrdfImportResult& result;
  std::set<std::string> chain_links;  // base .. tip
  std::set<std::string> finger_links;
  std::ostringstream body;

  void geoms(const urdf::Link& link, const std::string& indent) {
    int i = 0;
    for (const auto& c : link.collision_array) {
      if (!c || !c->geometry) continue;
      const std::string name = link.name + "_geom" + (i ? "_" + std::to_string(i) : "");
      ++i;
      std::string type, size;
      switch (c->geometry->type) {
        case urdf::Geometry::BOX: {
          const auto& d = static_cast<const urdf::Box&>(*c->geometry).dim;
          type = "box", size = vec3(d.x / 2, d.y / 2, d.z / 2);
          break;
        }
        case urdf::Geometry::CYLINDER: {
          const auto& cy = static_cast<const urdf::Cylinder&>(*c->geometry);
          type = "cylinder", size = num(cy.radius) + " " + num(cy.length / 2);
          break;
        }
        case urdf::Geometry::SPHERE:
          type = "sphere", size = num(static_cast<const urdf::Sphere&>(*c->geometry).radius);
          break;
        default:  // RobotModel refused meshes before the emitter ran
          throw std::runtime_error("link '" + link.name + "': unsupported collision geometry");
      }
      body << indent << "<geom name=\"" << name << "\" type=\"" << type << "\" size=\"" << size << "\"" << pose_attrs(c->origin);
      if (finger_links.count(link.name)) body << " friction=\"1.5 0.01 0.001\"";
      body << "/>\n";
      if (finger_links.count(link.name)) result.finger_geoms.push_back(name);
    }
  }

  void inertial(const urdf::Link& link, const std::string& indent) {
    if (!link.inertial) return;  // inertiafromgeom="auto" fills it from the geoms
    const auto& in = *link.inertial;
    if (!(in.mass > 0)) return;
    // MJCF's fullinertia is in the body frame and takes no orientation: turn the URDF's tensor.
    Eigen::Matrix3d I;
    I << in.ixx, in.ixy, in.ixz, in.ixy, in.iyy, in.iyz, in.ixz, in.iyz, in.izz;
    const auto& q = in.origin.rotation;
    const Eigen::Matrix3d R = Eigen::Quaterniond(q.w, q.x, q.y, q.z).toRotationMatrix();
    I = R * I * R.transpose();
    const auto& p = in.origin.position;
    body << indent << "<inertial pos=\"" << vec3(p.x, p.y, p.z) << "\" mass=\"" << num(in.mass) << "\" fullinertia=\""
         << num(I(0, 0)) << " " << num(I(1, 1)) << " " << num(I(2, 2)) << " " << num(I(0, 1)) << " " << num(I(0, 2)) << " "
         << num(I(1, 2)) << "\"/>\n";
  }

  void link_body(const urdf::Link& link, const urdf::Joint* parent_joint, const std::string& indent) {
    body << indent << "<body name=\"" << link.name << "\""
         << (parent_joint ? pose_attrs(parent_joint->parent_to_joint_origin_transform) : std::string()) << ">\n";
    const std::string in = indent + "  ";
    if (parent_joint && movable(*parent_joint)) {
      const auto& j = *parent_joint;
      const auto& a = j.axis;
      body << in << "<joint name=\"" << j.name << "\" type=\"" << (j.type == urdf::Joint::PRISMATIC ? "slide" : "hinge")
           << "\" axis=\"" << vec3(a.x, a.y, a.z) << "\"";
      if (j.type != urdf::Joint::CONTINUOUS && j.limits)
        body << " range=\"" << num(j.limits->lower) << " " << num(j.limits->upper) << "\"";
      if (finger_links.count(link.name)) body << " damping=\"5\" armature=\"0.01\"";
      body << "/>\n";
    }
    inertial(link, in);
    geoms(link, in);
    if (link.name == opt.tip_link) {
      body << in << "<site name=\"" << link.name << "\" size=\"0.005\"/>\n";
      // The shipped arms' wrist camera, placed in the TCP frame: behind the fingers, looking along +z.
      if (opt.wrist_camera)
        body << in << "<camera name=\"wrist\" pos=\"0.05 0 -0.065\" xyaxes=\"0 -1 0 -0.94 0 0.34\" fovy=\"75\"/>\n";
    }
    for (const auto& child_joint : link.child_joints) {
      if (child_joint->type == urdf::Joint::FLOATING || child_joint->type == urdf::Joint::PLANAR)
        throw std::runtime_error("joint '" + child_joint->name + "': a " +
                                 (child_joint->type == urdf::Joint::FLOATING ? "floating" : "planar") +
                                 " joint inside the robot is not supported");
      const auto child = model.getLink(child_joint->child_link_name);
      if (child) link_body(*child, child_joint.get(), in);
    }
    body << indent << "</body>\n";
  }
};

// The links from base to tip, tip last; throws when the tip is not below the base.
std::vector<urdf::JointConstSharedPtr> chain_joints(const urdf::ModelInterface& m, const std::string& base,
                                                    const std::string& tip) {
  if (!m.getLink(base)) throw std::runtime_error("no base link '" + base + "' in the URDF");
  auto link = m.getLink(tip);
  if (!link) throw std::runtime_error("no tip link '" + tip + "' in the URDF");
  std::vector<urdf::JointConstSharedPtr> joints;
  while (link->name != base) {
    if (!link->parent_joint) throw std::runtime_error("tip '" + tip + "' is not below base '" + base + "'");
    joints.insert(joints.begin(), link->parent_joint);
    link = m.getLink(link->parent_joint->parent_link_name);
  }
  return joints;
}

}  // namespace

std::string mjcf_from_urdf(const std::string& urdf_xml, const UrdfImportOptions& opt, UrdfImportResult* out) {
  UrdfImportResult local;
  UrdfImportResult& result = out ? *out : local;
  const urdf::ModelInterfaceSharedPtr model = urdf::parseURDF(urdf_xml);
  if (!model) throw std::runtime_error("the URDF does not parse (urdfdom printed why above)");
  result.name = opt.name.empty() ? model->getName() : opt.name;
  // What the stack refuses (no chain, missing or impossible limits, meshes) is refused here first,
  // with RobotModel's own reasons, fingers included.
  RobotModelOptions checked{opt.base_link, opt.tip_link};
  checked.off_chain_envelopes = true;
  RobotModel::load_urdf_string(urdf_xml, checked, result.name + ".urdf");
  const auto chain = chain_joints(*model, opt.base_link, opt.tip_link);

  Emitter e{*model, opt, result, {}, {}, {}};
  e.chain_links.insert(opt.base_link);
  result.arm_joints.clear();
  for (const auto& j : chain) {
    e.chain_links.insert(j->child_link_name);
    if (movable(*j)) result.arm_joints.push_back(j->name);
  }
  if (result.arm_joints.empty())
    throw std::runtime_error("no movable joint between '" + opt.base_link + "' and '" + opt.tip_link + "'");

  // The gripper: named, or the one prismatic joint off the chain that mimics nothing.
  std::vector<urdf::JointSharedPtr> off_chain;
  for (const auto& [name, j] : model->joints_)
    if (movable(*j) && !e.chain_links.count(j->child_link_name)) off_chain.push_back(j);
  std::string gripper = opt.gripper_joint;
  if (gripper.empty()) {
    std::vector<std::string> candidates;
    for (const auto& j : off_chain)
      if (j->type == urdf::Joint::PRISMATIC && !j->mimic) candidates.push_back(j->name);
    if (candidates.size() != 1)
      throw std::runtime_error(
          std::to_string(candidates.size()) +
          " prismatic joints off the arm's chain mimic no other joint: name the gripper's with --gripper-joint");
    gripper = candidates.front();
  }
  const auto gj = model->getJoint(gripper);
  if (!gj || !movable(*gj)) throw std::runtime_error("no movable gripper joint '" + gripper + "' in the URDF");
  if (!gj->limits || !(gj->limits->upper > gj->limits->lower))
    throw std::runtime_error("gripper joint '" + gripper + "' needs ordered limits (its travel)");
  result.gripper_joint = gripper;
  result.gripper_travel = gj->limits->upper;
  e.finger_links.insert(gj->child_link_name);
  std::vector<urdf::JointSharedPtr> mimics;
  for (const auto& j : off_chain) {
    if (j->mimic && j->mimic->joint_name == gripper) {
      mimics.push_back(j);
      e.finger_links.insert(j->child_link_name);
    } else if (j->name != gripper) {
      result.notes.push_back("joint '" + j->name + "' is neither on the arm's chain nor the gripper: passive in MuJoCo");
    }
  }
  if (model->getRoot()->name != opt.base_link)
    result.notes.push_back("links above '" + opt.base_link + "' (from '" + model->getRoot()->name +
                           "') are left out: the base is welded to the world at the origin");

  e.link_body(*model->getLink(opt.base_link), nullptr, "    ");

  std::ostringstream x;
  x << "<!-- Written by tether-robot import from " << result.name << ".urdf: re-run the import, do not edit. -->\n"
    << "<!-- The arm alone; scene.xml includes it. Joint names match the URDF. -->\n"
    << "<mujoco model=\"" << result.name << "\">\n"
    << "  <compiler angle=\"radian\" autolimits=\"true\" inertiafromgeom=\"auto\"/>\n"
    << "  <default>\n"
    << "    <joint damping=\"" << num(opt.damping) << "\" armature=\"" << num(opt.armature) << "\"/>\n"
    << "    <geom contype=\"1\" conaffinity=\"1\" group=\"1\" rgba=\"0.2 0.5 0.8 1\"/>\n"
    << "    <position kp=\"" << num(opt.kp) << "\"/>\n"
    << "  </default>\n"
    << "  <worldbody>\n"
    << e.body.str() << "  </worldbody>\n";
  if (!mimics.empty()) {
    x << "  <equality>\n";
    for (const auto& j : mimics)
      x << "    <joint name=\"" << j->name << "_mimic\" joint1=\"" << j->name << "\" joint2=\"" << gripper << "\" polycoef=\""
        << num(j->mimic->offset) << " " << num(j->mimic->multiplier) << " 0 0 0\"/>\n";
    x << "  </equality>\n";
  }
  x << "  <actuator>\n";
  for (const auto& name : result.arm_joints) {
    const auto j = model->getJoint(name);
    x << "    <position name=\"" << name << "_act\" joint=\"" << name << "\"";
    if (j->type != urdf::Joint::CONTINUOUS && j->limits)
      x << " ctrlrange=\"" << num(j->limits->lower) << " " << num(j->limits->upper) << "\"";
    if (j->limits && j->limits->effort > 0)
      x << " forcerange=\"" << num(-j->limits->effort) << " " << num(j->limits->effort) << "\"";
    x << "/>\n";
  }
  x << "    <position name=\"gripper_act\" joint=\"" << gripper << "\" ctrlrange=\"" << num(gj->limits->lower) << " "
    << num(gj->limits->upper) << "\" kp=\"" << num(opt.gripper_kp) << "\"";
  if (gj->limits->effort > 0) x << " forcerange=\"" << num(-gj->limits->effort) << " " << num(gj->limits->effort) << "\"";
  x << "/>\n  </actuator>\n</mujoco>\n";
  return x.str();
}

namespace {

// The shipped pick/place world around another arm: the shipped scene with its include and name
// changed (one source for the table, cube, goal zone, cameras and physics options).
std::string scene_from_shipped(const std::string& shipped, const std::string& name, const std::string& mjcf_file,
                               const std::string& suffix) {
  std::string text = read_file(shipped);
  const std::string inc = "<include file=\"../models/arm7/arm7.xml\"/>";
  const auto at = text.find(inc);
  if (at == std::string::npos) throw std::runtime_error(shipped + ": no include of arm7.xml to replace");
  text.replace(at, inc.size(), "<include file=\"" + mjcf_file + "\"/>");
  const std::string model = "<mujoco model=\"pick_place_arm7" + suffix + "\">";
  const auto m = text.find(model);
  if (m != std::string::npos) text.replace(m, model.size(), "<mujoco model=\"pick_place_" + name + suffix + "\">");
  const auto first_line = text.find('\n');
  text.replace(0, first_line,
               "<!-- Written by tether-robot import: the shipped pick/place world (" + fs::path(shipped).filename().string() +
                   ") around " + name + ". -->");
  return text;
}

// Adds a `home` keyframe (arm at home, gripper open, objects where the scene puts them).
std::string with_home_keyframe(const std::string& scene_text, const std::string& scene_path, const UrdfImportResult& r,
                               double gripper_open) {
  char err[1000] = "";
  mjModel* m = mj_loadXML(scene_path.c_str(), nullptr, err, sizeof err);
  if (!m) throw std::runtime_error(scene_path + ": MuJoCo does not load the imported scene: " + err);
  std::vector<double> qpos(m->qpos0, m->qpos0 + m->nq);
  auto set = [&](const std::string& joint, double v) {
    const int j = mj_name2id(m, mjOBJ_JOINT, joint.c_str());
    if (j >= 0) qpos[static_cast<size_t>(m->jnt_qposadr[j])] = v;
  };
  for (size_t i = 0; i < r.arm_joints.size(); ++i) set(r.arm_joints[i], r.home[i]);
  set(r.gripper_joint, gripper_open);
  const int gj = mj_name2id(m, mjOBJ_JOINT, r.gripper_joint.c_str());
  for (int e = 0; e < m->neq; ++e)
    if (m->eq_type[e] == mjEQ_JOINT && m->eq_obj2id[e] == gj)
      qpos[static_cast<size_t>(m->jnt_qposadr[m->eq_obj1id[e]])] = gripper_open;
  std::vector<double> ctrl(static_cast<size_t>(m->nu), 0.0);
  for (int a = 0; a < m->nu; ++a)
    if (m->actuator_trntype[a] == mjTRN_JOINT)
      ctrl[static_cast<size_t>(a)] = qpos[static_cast<size_t>(m->jnt_qposadr[m->actuator_trnid[2 * a]])];
  mj_deleteModel(m);
  std::ostringstream key;
  key << "  <keyframe>\n    <key name=\"home\" qpos=\"";
  for (size_t i = 0; i < qpos.size(); ++i) key << (i ? " " : "") << num(qpos[i]);
  key << "\" ctrl=\"";
  for (size_t i = 0; i < ctrl.size(); ++i) key << (i ? " " : "") << num(ctrl[i]);
  key << "\"/>\n  </keyframe>\n";
  std::string text = scene_text;
  const auto end = text.rfind("</mujoco>");
  text.insert(end, key.str());
  return text;
}

std::string toml_string_list(const std::vector<std::string>& v) {
  std::string s = "[";
  for (size_t i = 0; i < v.size(); ++i) s += (i ? ", \"" : "\"") + v[i] + "\"";
  return s + "]";
}

}  // namespace

UrdfImportResult import_urdf(const std::string& urdf_path, const std::string& folder, const UrdfImportOptions& opt) {
  UrdfImportResult r;
  const std::string urdf_xml = read_file(urdf_path);
  const std::string mjcf = mjcf_from_urdf(urdf_xml, opt, &r);
  fs::create_directories(folder);
  r.folder = fs::absolute(folder).lexically_normal().string();
  const fs::path dir(r.folder);
  const std::string urdf_copy = (dir / (r.name + ".urdf")).string();
  if (!fs::exists(urdf_copy) || !fs::equivalent(urdf_copy, urdf_path)) write_file(urdf_copy, urdf_xml);
  r.mjcf = (dir / (r.name + ".xml")).string();
  write_file(r.mjcf, mjcf);
  r.scene = (dir / "scene.xml").string();
  r.planner_scene = (dir / "scene_pillar.xml").string();
  const std::string scene = scene_from_shipped(data_path("sim/scenes/pick_place_arm7.xml"), r.name, r.name + ".xml", "");
  const std::string pillar =
      scene_from_shipped(data_path("sim/scenes/pick_place_arm7_pillar.xml"), r.name, r.name + ".xml", "_pillar");
  write_file(r.scene, scene);
  write_file(r.planner_scene, pillar);

  const double open = r.gripper_travel;
  const RobotModel arm = RobotModel::load_urdf_file(urdf_copy, {opt.base_link, opt.tip_link});
  if (!opt.home.empty()) {
    if (static_cast<int>(opt.home.size()) != arm.num_joints())
      throw std::runtime_error("--home has " + std::to_string(opt.home.size()) + " values for " +
                               std::to_string(arm.num_joints()) + " joints");
    r.home = opt.home;
    r.home_source = "given";
  } else {
    // The planner's IK, with the planner's model (fingers included) and the scene's obstacles:
    // a home that is collision-free with clearance, nearest to the middle of the joint ranges.
    RobotModelOptions mo{opt.base_link, opt.tip_link};
    mo.off_chain_envelopes = true;
    const RobotModel planning = RobotModel::load_urdf_file(urdf_copy, mo);
    const CollisionChecker collision(planning, scene_obstacles_for(planning, r.scene, read_scene_obstacles, "import"));
    const MotionPlanner planner(planning, collision, MotionPlannerConfig{});
    Eigen::VectorXd seed(planning.num_joints());
    for (int i = 0; i < planning.num_joints(); ++i) {
      const auto& l = planning.joint_limits()[static_cast<size_t>(i)];
      seed[i] = l.continuous ? 0.0 : 0.5 * (l.lower + l.upper);
    }
    std::string why;
    const auto q = planner.solve_ik(seed, task_home_tcp(), &why);
    if (!q) throw std::runtime_error("no collision-free home for the task's home TCP " + describe_task_home() + ": " + why);
    r.home.assign(q->data(), q->data() + q->size());
    r.home_source = "IK to the task's home TCP";
  }
  write_file(r.scene, with_home_keyframe(scene, r.scene, r, open));
  write_file(r.planner_scene, with_home_keyframe(pillar, r.planner_scene, r, open));

  r.robot_toml = (dir / "robot.toml").string();
  std::ostringstream t;
  t << "# Written by tether-robot import from " << r.name << ".urdf (re-run it rather than edit the MJCF by hand).\n"
    << "# What the stack needs to know about " << r.name << " beyond its URDF/MJCF (docs/guides/robots.md).\n"
    << "[robot]\n"
    << "name = \"" << r.name << "\"\n"
    << "urdf = \"" << r.name << ".urdf\"\n"
    << "mjcf = \"" << r.name << ".xml\"\n"
    << "base_link = \"" << opt.base_link << "\"\n"
    << "tip_link = \"" << opt.tip_link << "\"\n"
    << "gripper_joint = \"" << r.gripper_joint << "\"\n"
    << "gripper_actuator = \"gripper_act\"\n"
    << "gripper_travel_m = " << num(open) << "   # the gripper joint's upper limit; opening 1 = fully open\n"
    << "home = [";
  for (size_t i = 0; i < r.home.size(); ++i) t << (i ? ", " : "") << num(r.home[i]);
  t << "]   # [rad] " << r.home_source << "\n"
    << "scene = \"scene.xml\"\n"
    << "planner_scene = \"scene_pillar.xml\"\n"
    << "finger_geoms = " << toml_string_list(r.finger_geoms) << "\n";
  write_file(r.robot_toml, t.str());
  return r;
}

}  // namespace tether

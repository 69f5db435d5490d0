#include "tools/robot/robot_check.hpp"

#include <mujoco/mujoco.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <memory>
#include <optional>
#include <set>
#include <sstream>

#include <kdl/chainjnttojacsolver.hpp>

#include "common/robot/collision_checker.hpp"
#include "common/robot/robot_description.hpp"
#include "common/robot/robot_model.hpp"
#include "services/planner/motion_planner.hpp"
#include "services/servo/servo.hpp"
#include "services/servo/servo_node.hpp"
#include "services/servo/servo_stages.hpp"
#include "sim/follower/follower.hpp"
#include "sim/follower/scene_obstacles.hpp"
#include "tools/robot/task_home.hpp"

namespace tether {
namespace fs = std::filesystem;

namespace {

struct MjDeleter {
  void operator()(mjModel* m) const { mj_deleteModel(m); }
  void operator()(mjData* d) const { mj_deleteData(d); }
};

std::string fixed(double v, int digits = 3) {
  std::ostringstream o;
  o.setf(std::ios::fixed);
  o.precision(digits);
  o << v;
  return o.str();
}

std::string sci(double v) {
  std::ostringstream o;
  o.precision(2);
  o << std::scientific << v;
  return o.str();
}

std::string join(const std::vector<std::string>& v, const std::string& sep = ", ", size_t max = 6) {
  std::string s;
  for (size_t i = 0; i < v.size() && i < max; ++i) s += (i ? sep : "") + v[i];
  if (v.size() > max) s += sep + "... (" + std::to_string(v.size()) + " in all)";
  return s;
}

double uniform(uint64_t& state, double lo, double hi) {
  state = state * 6364136223846793005ull + 1442695040888963407ull;
  return lo + (hi - lo) * static_cast<double>(state >> 11) * (1.0 / 9007199254740992.0);
}

// The TCP in the base frame from MuJoCo's site, with the arm's joints at q.
Eigen::Isometry3d mujoco_tcp(const mjModel* m, mjData* d, const std::vector<int>& qadr, int base, int site,
                             const Eigen::VectorXd& q) {
  for (size_t i = 0; i < qadr.size(); ++i) d->qpos[qadr[i]] = q[static_cast<Eigen::Index>(i)];
  mj_kinematics(m, d);
  auto pose = [](const double* p, const double* R) {
    Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
    for (int r = 0; r < 3; ++r) {
      T.translation()[r] = p[r];
      for (int c = 0; c < 3; ++c) T.linear()(r, c) = R[3 * r + c];
    }
    return T;
  };
  return pose(d->xpos + 3 * base, d->xmat + 9 * base).inverse() * pose(d->site_xpos + 3 * site, d->site_xmat + 9 * site);
}

double rotation_error(const Eigen::Isometry3d& a, const Eigen::Isometry3d& b) {
  return Eigen::AngleAxisd(a.linear().transpose() * b.linear()).angle();
}

}  // namespace

bool RobotCheckReport::pass() const {
  if (checks.empty()) return false;
  for (const auto& c : checks)
    if (!c.pass) return false;
  return true;
}

nlohmann::json RobotCheckReport::to_json() const {
  nlohmann::json j{{"robot", robot}, {"config", config}, {"pass", pass()}, {"checks", nlohmann::json::array()}};
  for (const auto& c : checks) j["checks"].push_back({{"name", c.name}, {"pass", c.pass}, {"detail", c.detail}});
  return j;
}

RobotCheckReport check_robot(const std::string& robot, const RobotCheckOptions& o) {
  RobotCheckReport r;
  r.robot = robot;
  auto add = [&](const std::string& name, bool pass, const std::string& detail) {
    r.checks.push_back({name, pass, detail});
    return pass;
  };

  // 1. The files.
  RobotDescription desc;
  try {
    const RobotFiles files = robot_files(robot);
    r.config = files.config;
    desc = RobotDescription::load(files.config);
    for (const auto& [what, path] :
         {std::pair<std::string, std::string>{"urdf", desc.urdf}, {"mjcf", desc.mjcf}, {"scene", desc.scene}})
      if (path.empty() || !fs::is_regular_file(path))
        return add("files", false,
                   files.config + ": robot." + what + " " + (path.empty() ? "is not set" : path + " does not exist")),
               r;
  } catch (const std::exception& e) {
    return add("files", false, e.what()), r;
  }
  add("files", true,
      fs::path(r.config).filename().string() + " names " + fs::path(desc.urdf).filename().string() + ", " +
          fs::path(desc.mjcf).filename().string() + " and " + fs::path(desc.scene).filename().string());

  // 2. The chain (and everything RobotModel refuses: no path, missing or impossible limits, meshes).
  std::optional<RobotModel> model;
  try {
    model.emplace(RobotModel::load_urdf_file(desc.urdf, {desc.base_link, desc.tip_link}));
  } catch (const std::exception& e) {
    return add("chain", false, e.what()), r;
  }
  const int n = model->num_joints();
  add("chain", true,
      desc.base_link + " -> " + desc.tip_link + ": " + std::to_string(n) + " joints (" + join(model->joint_names()) + ")");

  // 3. Limits: present, ordered, usable (RobotModel refused the impossible ones), home inside.
  {
    std::vector<std::string> bad;
    for (const auto& l : model->joint_limits()) {
      if (!l.continuous && !(l.lower < l.upper))
        bad.push_back(l.name + ": lower " + fixed(l.lower) + " >= upper " + fixed(l.upper));
      if (!(l.velocity > 0)) bad.push_back(l.name + ": no velocity limit");
      if (!(l.effort > 0)) bad.push_back(l.name + ": no effort limit");
    }
    if (static_cast<int>(desc.home.size()) != n)
      bad.push_back("robot.home has " + std::to_string(desc.home.size()) + " values for " + std::to_string(n) + " joints");
    else
      for (int i = 0; i < n; ++i) {
        const auto& l = model->joint_limits()[static_cast<size_t>(i)];
        if (!l.continuous && (desc.home[static_cast<size_t>(i)] < l.lower || desc.home[static_cast<size_t>(i)] > l.upper))
          bad.push_back("home " + l.name + " = " + fixed(desc.home[static_cast<size_t>(i)]) + " outside [" + fixed(l.lower) +
                        ", " + fixed(l.upper) + "]");
      }
    if (!add("limits", bad.empty(),
             bad.empty() ? "position, velocity and effort limits on every joint; home inside them" : join(bad, "; ")))
      return r;
  }

  // 4. Collision geometry: every moving rigid group (a moving link and the links fixed to it) has some.
  {
    std::set<std::string> with_shapes;
    for (const auto& s : model->collision_shapes()) with_shapes.insert(s.link);
    std::vector<std::string> bare;
    const KDL::Chain& chain = model->chain();
    for (unsigned i = 0; i < chain.getNrOfSegments(); ++i) {
      if (chain.getSegment(i).getJoint().getType() == KDL::Joint::None) continue;
      bool any = false;
      unsigned k = i;
      do {
        any = any || with_shapes.count(chain.getSegment(k).getName());
        ++k;
      } while (k < chain.getNrOfSegments() && chain.getSegment(k).getJoint().getType() == KDL::Joint::None);
      if (!any) bare.push_back(chain.getSegment(i).getName() + " (moved by " + chain.getSegment(i).getJoint().getName() + ")");
    }
    if (!add("collision_geometry", bare.empty(),
             bare.empty() ? std::to_string(model->collision_shapes().size()) + " primitive shapes; every moving link has some"
                          : "no <collision> geometry on " + join(bare) + ": the collision limits would let it through anything"))
      return r;
  }

  // 5. MuJoCo: the scene loads, names what the follower needs, and its joints are the URDF's.
  std::unique_ptr<mjModel, MjDeleter> m;
  {
    char err[1000] = "";
    m.reset(mj_loadXML(desc.scene.c_str(), nullptr, err, sizeof err));
    if (!m) return add("mjcf", false, desc.scene + ": " + err), r;
    std::vector<std::string> bad;
    for (const auto& l : model->joint_limits()) {
      const int j = mj_name2id(m.get(), mjOBJ_JOINT, l.name.c_str());
      if (j < 0) {
        bad.push_back("no MJCF joint '" + l.name + "'");
        continue;
      }
      if (!l.continuous && (std::abs(m->jnt_range[2 * j] - l.lower) > 1e-9 ||
                            std::abs(m->jnt_range[2 * j + 1] - l.upper) > 1e-9 || !m->jnt_limited[j]))
        bad.push_back(l.name + ": MJCF range [" + fixed(m->jnt_range[2 * j], 4) + ", " + fixed(m->jnt_range[2 * j + 1], 4) +
                      "] is not the URDF's [" + fixed(l.lower, 4) + ", " + fixed(l.upper, 4) + "]");
    }
    try {
      FollowerConfig fc;
      fc.robot_config = r.config;
      fc.scene = desc.scene;
      MujocoFollower follower(fc);  // every name the follower looks up (actuators, site, gripper, cube, goal)
    } catch (const std::exception& e) {
      bad.push_back(std::string("the follower refuses it: ") + e.what());
    }
    if (!add("mjcf", bad.empty(),
             bad.empty() ? std::to_string(m->njnt) + " joints, " + std::to_string(m->nu) +
                               " actuators; ranges equal the URDF's; the follower loads it"
                         : join(bad, "; ")))
      return r;
  }

  // 6. KDL (URDF) and MuJoCo (MJCF) forward kinematics agree.
  std::unique_ptr<mjData, MjDeleter> d(mj_makeData(m.get()));
  std::vector<int> qadr;
  for (const auto& name : model->joint_names()) qadr.push_back(m->jnt_qposadr[mj_name2id(m.get(), mjOBJ_JOINT, name.c_str())]);
  const int base = mj_name2id(m.get(), mjOBJ_BODY, desc.base_link.c_str());
  const int site = mj_name2id(m.get(), mjOBJ_SITE, desc.tip_link.c_str());
  {
    uint64_t rng = o.seed * 0x9e3779b97f4a7c15ull + 3;
    double worst_p = 0, worst_r = 0;
    Eigen::VectorXd worst_q;
    for (int s = 0; s < o.fk_samples; ++s) {
      Eigen::VectorXd q(n);
      for (int i = 0; i < n; ++i) {
        const auto& l = model->joint_limits()[static_cast<size_t>(i)];
        q[i] = s == 0         ? desc.home[static_cast<size_t>(i)]
               : l.continuous ? uniform(rng, -M_PI, M_PI)
                              : uniform(rng, l.lower, l.upper);
      }
      const Eigen::Isometry3d kdl = model->forward_kinematics(q), mj = mujoco_tcp(m.get(), d.get(), qadr, base, site, q);
      const double ep = (kdl.translation() - mj.translation()).norm(), er = rotation_error(kdl, mj);
      if (ep > worst_p || er > worst_r) worst_q = q;
      worst_p = std::max(worst_p, ep), worst_r = std::max(worst_r, er);
    }
    const bool ok = worst_p <= o.fk_tolerance_m && worst_r <= o.fk_tolerance_m;
    std::string detail = "over " + std::to_string(o.fk_samples) + " configurations: TCP differs by at most " + sci(worst_p) +
                         " m, " + sci(worst_r) + " rad";
    if (!ok) {
      std::ostringstream q;
      q << worst_q.transpose().format(Eigen::IOFormat(3, 0, ", ", ", ", "", "", "[", "]"));
      detail +=
          " (tolerance " + sci(o.fk_tolerance_m) + "; worst at q = " + q.str() + "): the URDF and the MJCF are not the same arm";
    }
    if (!add("fk", ok, detail)) return r;
  }

  // 7. The allowed-collision matrix the servo builds, and the scene it sees.
  const std::vector<Obstacle> obstacles = scene_obstacles_for(*model, desc.scene, read_scene_obstacles, "check");
  const CollisionChecker collision(*model, obstacles);
  {
    int self = 0, scene = 0;
    for (const auto& p : collision.pairs()) (p.scene ? scene : self)++;
    add("allowed_collisions", scene > 0,
        std::to_string(self) + " self pairs and " + std::to_string(scene) + " scene pairs checked (" +
            std::to_string(obstacles.size()) +
            " obstacles); left out: " + (collision.disabled().empty() ? "none" : join(collision.disabled(), "; ", 12)) +
            (scene > 0 ? "" : ": no scene obstacle is checked (the servo would not stop at the table)"));
  }

  // 8. Home: the task's home TCP, collision-free beyond the servo's stop distances.
  const ServoConfig servo;
  const Eigen::VectorXd home = Eigen::Map<const Eigen::VectorXd>(desc.home.data(), n);
  {
    // Pointing down is what the task needs; the yaw about the vertical is the arm's (the two-finger
    // gripper is symmetric: arm6's home has arm7's turned by pi).
    const Eigen::Isometry3d tcp = model->forward_kinematics(home), want = task_home_tcp();
    const double ep = (tcp.translation() - want.translation()).norm();
    const double er = std::acos(std::clamp(tcp.linear().col(2).dot(want.linear().col(2)), -1.0, 1.0));
    const CollisionReport c = collision.check(home);
    std::vector<std::string> bad;
    if (ep > o.home_tolerance_m || er > 10 * o.home_tolerance_m)
      bad.push_back("home TCP at (" + fixed(tcp.translation().x()) + ", " + fixed(tcp.translation().y()) + ", " +
                    fixed(tcp.translation().z()) + ") is " + fixed(ep * 1000, 1) + " mm and " + fixed(er, 3) +
                    " rad (TCP z from straight down) from the task's home " + describe_task_home() +
                    " (tether-robot import --home solves one)");
    if (c.min_scene_m < servo.scene_stop_m || c.min_self_m < servo.self_stop_m)
      bad.push_back("home is within the servo's stop distance: " + c.nearest_a + " / " + c.nearest_b + " at " +
                    fixed(c.min_distance_m, 4) + " m");
    add("home", bad.empty(),
        bad.empty() ? "TCP " + fixed(ep * 1000, 2) + " mm from the task's home; nearest pair " + c.nearest_a + " / " +
                          c.nearest_b + " at " + fixed(c.min_distance_m, 3) + " m"
                    : join(bad, "; "));
  }

  // 9. The task region: every grasp and carry pose over the cube's start region and the goal zone
  // reachable pointing down, collision-free beyond the servo's stop distances, and not singular.
  {
    MotionPlannerConfig pc;
    pc.scene_clearance_m = servo.scene_stop_m;
    pc.self_clearance_m = servo.self_stop_m;
    const MotionPlanner ik(*model, collision, pc);
    const FollowerConfig follower;
    std::vector<Eigen::Vector3d> points;
    for (double x = follower.cube_x_min_m; x <= follower.cube_x_max_m + 1e-9; x += o.reach_grid_m)
      for (double y = follower.cube_y_min_m; y <= follower.cube_y_max_m + 1e-9; y += o.reach_grid_m)
        for (double z : {0.03, 0.15}) points.emplace_back(x, y, z);
    for (double z : {0.05, 0.15}) points.emplace_back(0.5, -0.3, z);  // the goal zone (sim/scenes)
    KDL::ChainJntToJacSolver jac(model->chain());
    const Eigen::Isometry3d home_tcp = model->forward_kinematics(home);
    int reached = 0, slowed = 0;
    double worst_cond = 0;
    std::vector<std::string> missed;
    std::string worst_at;
    for (const auto& p : points) {
      Eigen::Isometry3d goal = home_tcp;  // the home's orientation: the operator moves from there
      goal.translation() = p;
      std::string why;
      const auto q = ik.solve_ik(home, goal, &why);
      const std::string at = "(" + fixed(p.x(), 2) + ", " + fixed(p.y(), 2) + ", " + fixed(p.z(), 2) + ")";
      if (!q) {
        missed.push_back(at + ": " + why);
        continue;
      }
      ++reached;
      KDL::JntArray jq(static_cast<unsigned>(n));
      jq.data = *q;
      KDL::Jacobian J(static_cast<unsigned>(n));
      jac.JntToJac(jq, J);
      const double cond = servo::condition_number(servo::JacobianGram(J.data, false).singular_values());
      if (cond > servo.singularity_slow) ++slowed;
      if (cond > servo.singularity_halt)
        missed.push_back(at + ": condition number " + fixed(cond, 1) + " >= the servo's halt " +
                         fixed(servo.singularity_halt, 0));
      if (cond > worst_cond) worst_cond = cond, worst_at = at;
    }
    add("reachability", missed.empty(),
        std::to_string(reached) + "/" + std::to_string(points.size()) +
            " task poses reachable pointing down; worst condition number " + fixed(worst_cond, 1) + " at " + worst_at +
            " (servo slows above " + fixed(servo.singularity_slow, 0) + ": " + std::to_string(slowed) + " poses)" +
            (missed.empty() ? "" : "; " + join(missed, "; ", 4)));
  }
  return r;
}

}  // namespace tether

#include "services/planner/motion_planner.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <mutex>
#include <sstream>

#include <kdl/chainfksolverpos_recursive.hpp>
#include <kdl/chainiksolverpos_nr_jl.hpp>
#include <kdl/chainiksolvervel_pinv.hpp>
#include <ompl/base/MotionValidator.h>
#include <ompl/base/ProblemDefinition.h>
#include <ompl/base/SpaceInformation.h>
#include <ompl/base/StateValidityChecker.h>
#include <ompl/base/spaces/RealVectorStateSpace.h>
#include <ompl/geometric/PathGeometric.h>
#include <ompl/geometric/PathSimplifier.h>
#include <ompl/geometric/planners/rrt/BiTRRT.h>
#include <ompl/geometric/planners/rrt/RRT.h>
#include <ompl/geometric/planners/rrt/RRTConnect.h>
#include <ompl/util/Console.h>
#include <ompl/util/RandomNumbers.h>

#include "common/random.hpp"
#include "common/robot/primitive_distance.hpp"

namespace ob = ompl::base;
namespace og = ompl::geometric;

namespace tether {

MotionPlannerConfig MotionPlannerConfig::from(Config& cfg) {
  MotionPlannerConfig c;
  c.scene_clearance_m = cfg.get_double({"planner.scene_clearance_m", "m",
                                        "the planned path keeps this from the scene's obstacles (above the servo's "
                                        "`scene_stop_m`, 0.02, so the servo's collision limit never stops a planned motion)"},
                                       c.scene_clearance_m, 0, 1);
  c.self_clearance_m = cfg.get_double(
      {"planner.self_clearance_m", "m", "and this between the arm's own links (the servo's `self_stop_m` is 0.01)"},
      c.self_clearance_m, 0, 1);
  c.certify_tolerance_m = cfg.get_double({"planner.certify_tolerance_m", "m",
                                          "between checked postures the clearance is certified to clearance minus this "
                                          "(smaller: more checks near obstacles)"},
                                         c.certify_tolerance_m, 1e-4, 0.1);
  c.time_budget_s =
      cfg.get_double({"planner.time_budget_s", "s", "wall time for the search; none found in it: `no_path`, nothing moves"},
                     c.time_budget_s, 0.001, 60);
  c.algorithm = cfg.get_string({"planner.algorithm", "", "OMPL planner: `rrtconnect`, `rrt` or `bitrrt`"}, c.algorithm);
  if (c.algorithm != "rrtconnect" && c.algorithm != "rrt" && c.algorithm != "bitrrt")
    throw ConfigError(cfg.source() + ": planner.algorithm must be rrtconnect, rrt or bitrrt, not '" + c.algorithm + "'");
  c.range_rad =
      cfg.get_double({"planner.range_rad", "rad", "the tree's step; 0 = OMPL's default (a fifth of the joint space's extent)"},
                     c.range_rad, 0, 10);
  c.simplify_rounds = static_cast<int>(cfg.get_double(
      {"planner.simplify_rounds", "", "OMPL shortcutting rounds at most (reduceVertices, shortcutPath, collapseCloseVertices)"},
      c.simplify_rounds, 0, 100));
  c.velocity_scale =
      cfg.get_double({"planner.velocity_scale", "", "fraction of the URDF velocity limits the planned trajectory moves at"},
                     c.velocity_scale, 0.01, 1);
  c.acceleration_rad_s2 = cfg.get_double({"planner.acceleration_rad_s2", "rad/s²",
                                          "per-joint acceleration of the planned trajectory (the servo's "
                                          "`max_joint_accel_rad_s2` is 10)"},
                                         c.acceleration_rad_s2, 0.01, 100);
  c.ik_attempts = static_cast<int>(
      cfg.get_double({"planner.ik_attempts", "", "pose goals: KDL LMA restarts (the first from the measured posture)"},
                     c.ik_attempts, 1, 10000));
  c.seed = static_cast<uint32_t>(cfg.get_double(
      {"planner.seed", "", "OMPL's random generator (seeded once per process) and the IK restarts"}, c.seed, 0, 4294967295.0));
  return c;
}

const char* plan_failure_name(PlanOutcome::Failure f) {
  switch (f) {
    case PlanOutcome::Failure::kNone:
      return "none";
    case PlanOutcome::Failure::kStartInCollision:
      return "start_in_collision";
    case PlanOutcome::Failure::kGoalInCollision:
      return "goal_in_collision";
    case PlanOutcome::Failure::kGoalOutsideLimits:
      return "goal_outside_limits";
    case PlanOutcome::Failure::kNoIk:
      return "no_ik";
    case PlanOutcome::Failure::kNoPath:
      return "no_path";
    case PlanOutcome::Failure::kBadRequest:
      return "bad_request";
  }
  return "?";
}

namespace {
std::string mm(double m) {
  std::ostringstream o;
  o.setf(std::ios::fixed);
  o.precision(1);
  o << m * 1000 << " mm";
  return o.str();
}

// The planner's view of the checker, with the clearances of one plan.
struct Certifier {
  const RobotModel* model;
  const CollisionChecker* collision;
  const std::vector<Eigen::VectorXd>* weights;
  std::vector<double> clearance;  // per pair
  double tolerance;
  double band;
  mutable int checks = 0;

  bool in_limits(const Eigen::VectorXd& q) const {
    const auto& lim = model->joint_limits();
    for (int i = 0; i < q.size(); ++i)
      if (!lim[static_cast<size_t>(i)].continuous &&
          (q[i] < lim[static_cast<size_t>(i)].lower - 1e-9 || q[i] > lim[static_cast<size_t>(i)].upper + 1e-9))
        return false;
    return true;
  }
  // band: pairs a bound puts farther get the bound (no exact distance); the walk wants a wide band
  // (a pair's slack sets its step), a yes/no validity check only the clearance.
  std::vector<double> distances(const Eigen::VectorXd& q, double within = -1) const {
    ++checks;
    return collision->distances(q, within < 0 ? band : within);
  }
  double max_clearance() const { return *std::max_element(clearance.begin(), clearance.end()); }
  // The certified walk: every pair above clearance at each check, and above clearance - tolerance
  // in between. Each pair is certified on its own interval (its slack over its rate): at a check
  // only the pairs whose interval has run out are asked again, so a far pair is computed a few
  // times per segment and the near ones set the pace. lower receives the certified lower bound.
  bool segment(const Eigen::VectorXd& a, const Eigen::VectorXd& b, double* lower) const {
    const Eigen::VectorXd delta = b - a;
    const Eigen::VectorXd dabs = delta.cwiseAbs();
    const size_t np = weights->size();
    std::vector<double> rate(np), until(np, 0.0), since(np, 0.0), at(np, 0.0);
    for (size_t p = 0; p < np; ++p) rate[p] = dabs.dot((*weights)[p]);
    std::vector<char> ask(np, 1);
    double u = 0, lo = std::numeric_limits<double>::infinity();
    while (true) {
      const Eigen::VectorXd q = a + u * delta;
      ++checks;
      const std::vector<double> d = collision->distances(q, band, ask);
      double next = 1.0;
      for (size_t p = 0; p < np; ++p) {
        if (ask[p]) {
          if (d[p] < clearance[p]) return false;
          at[p] = d[p];
          since[p] = u;
          until[p] = rate[p] > 0 ? u + std::max(d[p] - clearance[p], tolerance) / rate[p] : 2.0;
        }
        next = std::min(next, until[p]);
      }
      if (u >= 1.0) break;
      // At the end every pair is asked (the goal posture keeps the full clearance).
      // Pairs that would run out within another step like this one are asked now too: one
      // forward kinematics serves them all.
      const double step = (next >= 1.0 ? 1.0 : next) - u;
      u = next >= 1.0 ? 1.0 : next;
      for (size_t p = 0; p < np; ++p) ask[p] = u >= 1.0 || until[p] <= u + step + 1e-12;
      for (size_t p = 0; p < np; ++p)
        if (ask[p]) lo = std::min(lo, at[p] - rate[p] * (std::min(until[p], 1.0) - since[p]));
    }
    for (size_t p = 0; p < np; ++p) lo = std::min(lo, at[p]);
    if (lower) *lower = lo;
    return true;
  }
};

class ValidityChecker : public ob::StateValidityChecker {
 public:
  ValidityChecker(const ob::SpaceInformationPtr& si, const Certifier& c, int n) : ob::StateValidityChecker(si), c_(c), n_(n) {}
  bool isValid(const ob::State* s) const override {
    const Eigen::VectorXd q = to_q(s);
    if (!c_.in_limits(q)) return false;
    const auto d = c_.distances(q, c_.max_clearance());
    for (size_t p = 0; p < d.size(); ++p)
      if (d[p] < c_.clearance[p]) return false;
    return true;
  }
  Eigen::VectorXd to_q(const ob::State* s) const {
    const auto* r = s->as<ob::RealVectorStateSpace::StateType>();
    Eigen::VectorXd q(n_);
    for (int i = 0; i < n_; ++i) q[i] = r->values[i];
    return q;
  }

 private:
  const Certifier& c_;
  int n_;
};

class CertifiedMotionValidator : public ob::MotionValidator {
 public:
  CertifiedMotionValidator(const ob::SpaceInformationPtr& si, const Certifier& c, int n)
      : ob::MotionValidator(si), c_(c), n_(n) {}
  bool checkMotion(const ob::State* s1, const ob::State* s2) const override {
    const bool ok = c_.segment(to_q(s1), to_q(s2), nullptr);
    if (ok)
      ++valid_;
    else
      ++invalid_;
    return ok;
  }
  // The last valid state on the way: bisection of the certified walk (RRT-Connect's extend and
  // the simplifier ask for it).
  bool checkMotion(const ob::State* s1, const ob::State* s2, std::pair<ob::State*, double>& last_valid) const override {
    if (checkMotion(s1, s2)) return true;
    const Eigen::VectorXd a = to_q(s1), b = to_q(s2);
    double good = 0, bad = 1;
    for (int i = 0; i < 12; ++i) {
      const double mid = 0.5 * (good + bad);
      if (c_.segment(a, a + mid * (b - a), nullptr))
        good = mid;
      else
        bad = mid;
    }
    last_valid.second = good;
    if (last_valid.first) si_->getStateSpace()->interpolate(s1, s2, good, last_valid.first);
    return false;
  }

 private:
  Eigen::VectorXd to_q(const ob::State* s) const {
    const auto* r = s->as<ob::RealVectorStateSpace::StateType>();
    Eigen::VectorXd q(n_);
    for (int i = 0; i < n_; ++i) q[i] = r->values[i];
    return q;
  }
  const Certifier& c_;
  int n_;
};

// How far one radian of each joint can move any point of a shape (an upper bound that holds in
// every configuration): the distance from the point to the joint's axis is at most the chain of
// fixed joint-to-joint offsets to the shape's own link plus the point's offset from that link's
// joint. Prismatic joints move every point below them by their travel (weight 1).
std::vector<Eigen::VectorXd> shape_motion_bounds(const RobotModel& model, const CollisionChecker& collision) {
  const int n = model.num_joints();
  const KDL::Chain& chain = model.chain();
  const Eigen::VectorXd q0 = Eigen::VectorXd::Zero(n);
  const std::vector<Eigen::Isometry3d> tips = model.link_poses(q0);
  // Per segment: the index of the last moving joint at or before it (-1: none), and each moving
  // joint's origin (on its axis) in the base frame at q0.
  std::vector<int> last_joint(chain.getNrOfSegments(), -1);
  std::vector<Eigen::Vector3d> origin(static_cast<size_t>(n));
  std::vector<bool> prismatic(static_cast<size_t>(n), false);
  int j = -1;
  for (unsigned s = 0; s < chain.getNrOfSegments(); ++s) {
    const KDL::Joint& joint = chain.getSegment(s).getJoint();
    if (joint.getType() != KDL::Joint::Fixed) {
      ++j;
      const Eigen::Isometry3d start = s == 0 ? Eigen::Isometry3d::Identity() : tips[s - 1];
      const KDL::Vector o = joint.JointOrigin();
      origin[static_cast<size_t>(j)] = start * Eigen::Vector3d(o.x(), o.y(), o.z());
      prismatic[static_cast<size_t>(j)] = joint.getType() == KDL::Joint::TransAxis || joint.getType() == KDL::Joint::TransX ||
                                          joint.getType() == KDL::Joint::TransY || joint.getType() == KDL::Joint::TransZ;
    }
    last_joint[s] = j;
  }
  const auto& shapes = model.collision_shapes();
  const auto poses = collision.shape_poses(q0);
  const auto& links = model.segment_links();
  std::vector<Eigen::VectorXd> bounds;
  for (size_t k = 0; k < shapes.size(); ++k) {
    Eigen::VectorXd w = Eigen::VectorXd::Zero(n);
    int m = -1;
    for (size_t s = 0; s < links.size(); ++s)
      if (links[s] == shapes[k].link) m = last_joint[s];
    if (m >= 0) {
      const Primitive p = posed(primitive_of(*shapes[k].geometry), poses[k]);
      const Eigen::Vector3d& om = origin[static_cast<size_t>(m)];
      double reach = std::max((p.p0 - om).norm(), (p.p1 - om).norm()) + p.radius;
      for (int i = m; i >= 0; --i) {
        w[i] = prismatic[static_cast<size_t>(i)] ? 1.0 : reach;
        if (i > 0) reach += (origin[static_cast<size_t>(i)] - origin[static_cast<size_t>(i) - 1]).norm();
      }
    }
    bounds.push_back(w);
  }
  return bounds;
}

std::once_flag ompl_seeded;
}  // namespace

MotionPlanner::MotionPlanner(const RobotModel& model, const CollisionChecker& collision, MotionPlannerConfig config)
    : model_(model), collision_(collision), cfg_(std::move(config)) {
  std::call_once(ompl_seeded, [&] {
    ompl::msg::setLogLevel(ompl::msg::LOG_WARN);
    ompl::RNG::setSeed(cfg_.seed == 0 ? 1 : cfg_.seed);
  });
  const auto shape_bounds = shape_motion_bounds(model_, collision_);
  for (const auto& p : collision_.pairs()) {
    Eigen::VectorXd w = shape_bounds[static_cast<size_t>(p.a)];
    if (!p.scene) w += shape_bounds[static_cast<size_t>(p.b)];
    pair_weights_.push_back(w);
    clearances_.push_back(p.scene ? cfg_.scene_clearance_m : cfg_.self_clearance_m);
  }
  // Pairs a bound puts this far apart need no exact distance: their slack already allows a long step.
  query_band_m_ = std::max(cfg_.scene_clearance_m, cfg_.self_clearance_m) + 0.1;
}

MotionPlanner::~MotionPlanner() = default;

bool MotionPlanner::valid(const Eigen::VectorXd& q, std::string* why) const {
  const auto& lim = model_.joint_limits();
  for (int i = 0; i < q.size(); ++i) {
    const auto& l = lim[static_cast<size_t>(i)];
    if (!l.continuous && (q[i] < l.lower - 1e-9 || q[i] > l.upper + 1e-9)) {
      if (why)
        *why = l.name + " = " + std::to_string(q[i]) + " rad is outside [" + std::to_string(l.lower) + ", " +
               std::to_string(l.upper) + "]";
      return false;
    }
  }
  const auto d = collision_.distances(q, query_band_m_);
  for (size_t p = 0; p < d.size(); ++p)
    if (d[p] < clearances_[p]) {
      if (why)
        *why = collision_.pair_name(collision_.pairs()[p]) + " " + mm(d[p]) + " apart, closer than the clearance " +
               mm(clearances_[p]);
      return false;
    }
  return true;
}

bool MotionPlanner::segment_valid(const Eigen::VectorXd& a, const Eigen::VectorXd& b, double* min_clearance, int* checks) const {
  Certifier c{&model_, &collision_, &pair_weights_, clearances_, cfg_.certify_tolerance_m, query_band_m_};
  const bool ok = c.segment(a, b, min_clearance);
  if (checks) *checks += c.checks;
  return ok;
}

PlanOutcome MotionPlanner::plan(const Eigen::VectorXd& start_in, const Eigen::VectorXd& goal) const {
  const auto t0 = std::chrono::steady_clock::now();
  auto seconds = [&] { return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count(); };
  PlanOutcome out;
  const int n = model_.num_joints();
  auto fail = [&](PlanOutcome::Failure f, std::string why) {
    out.failure = f;
    out.reason = std::move(why);
    out.planning_time_s = seconds();
    return out;
  };
  if (start_in.size() != n || goal.size() != n)
    return fail(PlanOutcome::Failure::kBadRequest, "start or goal has the wrong number of joints");
  if (!start_in.allFinite() || !goal.allFinite()) return fail(PlanOutcome::Failure::kBadRequest, "start or goal is not finite");
  out.straight_length_rad = (goal - start_in).norm();
  const auto& lim = model_.joint_limits();
  for (int i = 0; i < n; ++i) {
    const auto& l = lim[static_cast<size_t>(i)];
    if (!l.continuous && (goal[i] < l.lower || goal[i] > l.upper))
      return fail(PlanOutcome::Failure::kGoalOutsideLimits, "goal " + l.name + " = " + std::to_string(goal[i]) +
                                                                " rad is outside [" + std::to_string(l.lower) + ", " +
                                                                std::to_string(l.upper) + "]");
  }
  // A measured start may sit a hair outside a limit (a joint resting on it): plan from inside.
  Eigen::VectorXd start = start_in;
  for (int i = 0; i < n; ++i) {
    const auto& l = lim[static_cast<size_t>(i)];
    if (l.continuous) continue;
    if (start[i] < l.lower - 0.02 || start[i] > l.upper + 0.02)
      return fail(PlanOutcome::Failure::kStartInCollision,
                  "start " + l.name + " = " + std::to_string(start[i]) + " rad is outside its limits");
    start[i] = std::clamp(start[i], l.lower, l.upper);
  }

  // This plan's clearances: a start closer than the clearance (the fingers just above the table
  // after a place) may leave at its own distance; the pair keeps that for the whole path.
  Certifier cert{&model_, &collision_, &pair_weights_, clearances_, cfg_.certify_tolerance_m, query_band_m_};
  const auto d_start = collision_.distances(start, query_band_m_);
  out.start_clearance_m =
      d_start.empty() ? std::numeric_limits<double>::infinity() : *std::min_element(d_start.begin(), d_start.end());
  for (size_t p = 0; p < d_start.size(); ++p) {
    if (d_start[p] >= cert.clearance[p]) continue;
    if (d_start[p] < 2 * cfg_.certify_tolerance_m)
      return fail(PlanOutcome::Failure::kStartInCollision,
                  "start: " + collision_.pair_name(collision_.pairs()[p]) + " " + mm(d_start[p]) + " apart (in contact)");
    cert.clearance[p] = d_start[p] - cfg_.certify_tolerance_m;
  }
  {
    const auto d_goal = cert.distances(goal);
    for (size_t p = 0; p < d_goal.size(); ++p)
      if (d_goal[p] < cert.clearance[p])
        return fail(PlanOutcome::Failure::kGoalInCollision, "goal: " + collision_.pair_name(collision_.pairs()[p]) + " " +
                                                                mm(d_goal[p]) + " apart, closer than the clearance " +
                                                                mm(cert.clearance[p]));
  }

  std::vector<Eigen::VectorXd> path;
  double lower = 0;
  if (cert.segment(start, goal, &lower)) {
    path = {start, goal};  // the straight line is free: nothing to search
  } else {
    auto space = std::make_shared<ob::RealVectorStateSpace>(static_cast<unsigned>(n));
    ob::RealVectorBounds bounds(static_cast<unsigned>(n));
    for (int i = 0; i < n; ++i) {
      const auto& l = lim[static_cast<size_t>(i)];
      bounds.setLow(static_cast<unsigned>(i), l.continuous ? -M_PI : l.lower);
      bounds.setHigh(static_cast<unsigned>(i), l.continuous ? M_PI : l.upper);
    }
    space->setBounds(bounds);
    auto si = std::make_shared<ob::SpaceInformation>(space);
    si->setStateValidityChecker(std::make_shared<ValidityChecker>(si, cert, n));
    si->setMotionValidator(std::make_shared<CertifiedMotionValidator>(si, cert, n));
    si->setup();
    ob::ScopedState<ob::RealVectorStateSpace> s(space), g(space);
    for (int i = 0; i < n; ++i) {
      s[static_cast<unsigned>(i)] = start[i];
      g[static_cast<unsigned>(i)] = goal[i];
    }
    auto pdef = std::make_shared<ob::ProblemDefinition>(si);
    pdef->setStartAndGoalStates(s, g);
    ob::PlannerPtr planner;
    if (cfg_.algorithm == "rrt") {
      auto p = std::make_shared<og::RRT>(si);
      if (cfg_.range_rad > 0) p->setRange(cfg_.range_rad);
      planner = p;
    } else if (cfg_.algorithm == "bitrrt") {
      auto p = std::make_shared<og::BiTRRT>(si);
      if (cfg_.range_rad > 0) p->setRange(cfg_.range_rad);
      planner = p;
    } else {
      auto p = std::make_shared<og::RRTConnect>(si);
      if (cfg_.range_rad > 0) p->setRange(cfg_.range_rad);
      planner = p;
    }
    planner->setProblemDefinition(pdef);
    planner->setup();
    const ob::PlannerStatus status = planner->solve(ob::timedPlannerTerminationCondition(cfg_.time_budget_s));
    if (status != ob::PlannerStatus::EXACT_SOLUTION) {
      out.checks = cert.checks;
      std::ostringstream why;
      why << "no collision-free path found in " << cfg_.time_budget_s << " s (" << cfg_.algorithm << ", " << cert.checks
          << " collision queries)";
      return fail(PlanOutcome::Failure::kNoPath, why.str());
    }
    auto& geometric = *pdef->getSolutionPath()->as<og::PathGeometric>();
    og::PathSimplifier simplifier(si);
    // A fixed number of rounds (not a time limit): the same seed simplifies the same way.
    for (int round = 0; round < cfg_.simplify_rounds; ++round) {
      bool changed = simplifier.reduceVertices(geometric);
      changed = simplifier.shortcutPath(geometric) || changed;
      changed = simplifier.collapseCloseVertices(geometric) || changed;
      if (!changed) break;
    }
    const ValidityChecker reader(si, cert, n);
    for (size_t i = 0; i < geometric.getStateCount(); ++i) path.push_back(reader.to_q(geometric.getState(i)));
    path.front() = start;
    path.back() = goal;
    // Every segment of what is executed passes the certified walk again (and gives the bound).
    lower = std::numeric_limits<double>::infinity();
    for (size_t i = 0; i + 1 < path.size(); ++i) {
      // Either direction certifies the segment (OMPL may have checked it from its other end: the
      // two walks put their checks at other places, and each guarantees clearance - tolerance).
      double seg = 0;
      if (!cert.segment(path[i], path[i + 1], &seg) && !cert.segment(path[i + 1], path[i], &seg)) {
        out.checks = cert.checks;
        return fail(PlanOutcome::Failure::kNoPath,
                    "the simplified path failed its own certification (segment " + std::to_string(i) + "): refused");
      }
      lower = std::min(lower, seg);
    }
  }
  if ((start - start_in).norm() > 0) path.insert(path.begin(), start_in);
  out.waypoints = path;
  for (size_t i = 0; i + 1 < path.size(); ++i) out.path_length_rad += (path[i + 1] - path[i]).norm();
  out.min_clearance_m = lower;
  Eigen::VectorXd vmax(n), amax = Eigen::VectorXd::Constant(n, cfg_.acceleration_rad_s2);
  for (int i = 0; i < n; ++i) vmax[i] = lim[static_cast<size_t>(i)].velocity * cfg_.velocity_scale;
  out.trajectory.emplace(path, vmax, amax);
  out.checks = cert.checks;
  out.planning_time_s = seconds();
  return out;
}

std::optional<Eigen::VectorXd> MotionPlanner::solve_ik(const Eigen::VectorXd& seed, const Eigen::Isometry3d& goal,
                                                       std::string* why) const {
  const int n = model_.num_joints();
  // Newton-Raphson inside the joint limits on KDL's pseudo-inverse (KDL's LMA solver trips an
  // Eigen assertion with Debian's Eigen 3.4: it asks an SVD for U it did not compute).
  const auto& lim = model_.joint_limits();
  KDL::JntArray q_min(static_cast<unsigned>(n)), q_max(static_cast<unsigned>(n));
  for (int i = 0; i < n; ++i) {
    q_min(static_cast<unsigned>(i)) = lim[static_cast<size_t>(i)].continuous ? -1e9 : lim[static_cast<size_t>(i)].lower;
    q_max(static_cast<unsigned>(i)) = lim[static_cast<size_t>(i)].continuous ? 1e9 : lim[static_cast<size_t>(i)].upper;
  }
  KDL::ChainFkSolverPos_recursive fk(model_.chain());
  KDL::ChainIkSolverVel_pinv vel(model_.chain());
  KDL::ChainIkSolverPos_NR_JL ik(model_.chain(), q_min, q_max, fk, vel, 300, 1e-7);
  KDL::Frame f;
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) f.M(r, c) = goal.linear()(r, c);
    f.p[r] = goal.translation()[r];
  }
  uint64_t rng = cfg_.seed * 0x9e3779b97f4a7c15ull + 17;
  std::optional<Eigen::VectorXd> best;
  int reachable = 0, valid_found = 0;
  std::string last_why = "KDL's LMA did not converge";
  for (int attempt = 0; attempt < cfg_.ik_attempts; ++attempt) {
    KDL::JntArray init(static_cast<unsigned>(n)), out(static_cast<unsigned>(n));
    for (int i = 0; i < n; ++i) {
      const auto& l = lim[static_cast<size_t>(i)];
      const double lo = l.continuous ? -M_PI : l.lower, hi = l.continuous ? M_PI : l.upper;
      init(static_cast<unsigned>(i)) = attempt == 0 ? seed[i] : lo + (hi - lo) * uniform01(rng);
    }
    ik.CartToJnt(init, f, out);
    Eigen::VectorXd q = out.data;
    const Eigen::Isometry3d reached = model_.forward_kinematics(q);
    const double pos_err = (reached.translation() - goal.translation()).norm();
    const double rot_err = Eigen::AngleAxisd(reached.linear().transpose() * goal.linear()).angle();
    if (!(pos_err < cfg_.ik_tolerance_m && rot_err < 1e-3)) continue;
    ++reachable;
    std::string invalid;
    if (!valid(q, &invalid)) {
      last_why = "every solution found is invalid; the last: " + invalid;
      continue;
    }
    if (!best || (q - seed).norm() < (*best - seed).norm()) best = q;
    // The solution from the seed itself is the operator's branch; otherwise the nearest of a few.
    if (attempt == 0 || ++valid_found >= 6) break;
  }
  if (!best && why)
    *why = reachable == 0 ? "the pose is not reachable (KDL Newton-Raphson, " + std::to_string(cfg_.ik_attempts) + " restarts)"
                          : last_why;
  return best;
}

PlanOutcome MotionPlanner::plan_to_pose(const Eigen::VectorXd& start, const Eigen::Isometry3d& tcp_goal) const {
  std::string why;
  const auto q = solve_ik(start, tcp_goal, &why);
  if (!q) {
    PlanOutcome out;
    out.failure = PlanOutcome::Failure::kNoIk;
    out.reason = "pose goal: " + why;
    return out;
  }
  return plan(start, *q);
}

}  // namespace tether

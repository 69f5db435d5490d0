#include "services/retarget/retargeter.hpp"

#include <nlopt.hpp>

#include <algorithm>
#include <cmath>
#include <limits>
#include <map>

namespace tether {
namespace {

constexpr double kCm2 = 1e4;  // position terms in cm^2
// SLSQP starts each solve with the identity as its Hessian guess; the cost's curvature in cm^2
// is about 100 per rad^2, so the cost is scaled down by that: a warm-started frame then takes
// about 16 evaluations instead of 55 (measured over the pose-suite transitions).
constexpr double kConditioning = 0.01;

}  // namespace

RetargetConfig RetargetConfig::from(Config& cfg) {
  RetargetConfig c;
  c.w_tip = cfg.get_double({"retarget.w_tip", "per cm²", "fingertip position"}, c.w_tip, 0);
  c.w_pinch = cfg.get_double({"retarget.w_pinch", "per cm²", "thumb-to-finger vectors of an open hand"}, c.w_pinch, 0);
  c.pinch_close_m = cfg.get_double(
      {"retarget.pinch_close_m", "m", "the pinch weight ramps to `w_pinch·(1+gain)` = 10 as the robot-scale pinch closes"},
      c.pinch_close_m, 1e-4, 1);
  c.pinch_close_gain = cfg.get_double(
      {"retarget.pinch_close_gain", "", "the pinch weight ramps to `w_pinch·(1+gain)` = 10 as the robot-scale pinch closes"},
      c.pinch_close_gain, 0);
  c.w_aperture = cfg.get_double({"retarget.w_aperture", "per cm²", "grasp aperture"}, c.w_aperture, 0);
  c.w_smooth = cfg.get_double({"retarget.w_smooth", "per rad²", "change from the last solution"}, c.w_smooth, 0);
  c.collision_margin_m = cfg.get_double({"retarget.collision_margin_m", "m", "every checked pair stays this far apart"},
                                        c.collision_margin_m, 0, 0.05);
  c.collision_activation_m = cfg.get_double({"retarget.collision_activation_m", "m", "pairs farther apart get no exact distance"},
                                            c.collision_activation_m, 0, 1);
  c.max_evaluations = static_cast<int>(
      cfg.get_int({"retarget.max_evaluations", "", "SLSQP's budget per frame and its stop"}, c.max_evaluations, 1, 10000));
  c.xtol_rad = cfg.get_double({"retarget.xtol_rad", "rad", "SLSQP's budget per frame and its stop"}, c.xtol_rad, 1e-9, 0.1);
  c.max_step_rad = cfg.get_double(
      {"retarget.max_step_rad", "rad", "per joint and frame (7 rad/s at 90 Hz): a solve cannot jump to another basin"},
      c.max_step_rad, 1e-3, 10);
  if (c.collision_activation_m < c.collision_margin_m)
    throw ConfigError(cfg.source() + ": retarget.collision_activation_m must be at least collision_margin_m");
  return c;
}

// What NLopt's callbacks see: the targets, which variables are free, and a kinematics cache
// (NLopt asks for the objective and the constraints at the same point).
struct Retargeter::Problem {
  const HandModel* hand;
  const RetargetConfig* cfg;
  const Retargeter* owner;
  const HandTargets* targets = nullptr;
  std::vector<int> free;
  Eigen::VectorXd base;  // held variables' values; free ones are overwritten
  Eigen::VectorXd v;
  HandModel::Kinematics k;
  std::vector<double> cached_x;
  int evaluations = 0;
  Eigen::Matrix<double, 3, Eigen::Dynamic> ja, jb;
  std::vector<int> group;  // per checked pair: its constraint (the pair of parts it joins)
  int groups = 0;
  std::vector<HandModel::Distance> nearest;
  std::vector<int> nearest_pair;

  void at(const double* x) {
    const size_t n = free.size();
    if (cached_x.size() == n && std::equal(x, x + n, cached_x.begin())) return;
    v = base;
    for (size_t i = 0; i < n; ++i) v[free[i]] = x[i];
    hand->kinematics(v, k, true);
    cached_x.assign(x, x + n);
  }
};

Retargeter::Retargeter(const HandModel& hand, RetargetConfig config)
    : hand_(hand), cfg_(config), problem_(std::make_unique<Problem>()) {
  last_ = Eigen::VectorXd::Zero(hand.num_variables()).cwiseMax(hand.variable_lower()).cwiseMin(hand.variable_upper());
  problem_->hand = &hand_;
  problem_->cfg = &cfg_;
  problem_->owner = this;
  palm_centre_ = robot_palm_centre(hand);  // looked up by name once, not per evaluation
  // Parts: the palm (-1) and each finger; one constraint per pair of parts that has checked pairs.
  std::map<std::pair<int, int>, int> index;
  for (const auto& p : hand.self_pairs()) {
    const int a = hand.bodies()[p.a].finger, b = hand.bodies()[p.b].finger;
    const auto key = std::minmax(a, b);
    auto it = index.find(key);
    if (it == index.end()) it = index.emplace(key, static_cast<int>(index.size())).first;
    problem_->group.push_back(it->second);
  }
  problem_->groups = static_cast<int>(index.size());
}

Retargeter::~Retargeter() = default;

double Retargeter::objective(const Eigen::VectorXd& v, const HandModel::Kinematics& k, const HandTargets& t,
                             Eigen::VectorXd* gradient) const {
  const size_t nf = hand_.fingers().size();
  double cost = 0;
  Eigen::VectorXd g = Eigen::VectorXd::Zero(v.size());
  const int th = t.thumb;
  for (size_t f = 0; f < nf; ++f) {
    if (!t.visible[f]) continue;
    const Eigen::Vector3d e = k.tips[f] - t.tips[f];
    cost += cfg_.w_tip * e.squaredNorm();
    g += 2 * cfg_.w_tip * k.tip_jacobians[f].transpose() * e;
    if (static_cast<int>(f) == th || !t.visible[th]) continue;
    const double x = std::clamp(1.0 - t.pinch_m[f] / cfg_.pinch_close_m, 0.0, 1.0);
    const double closeness = x * x * (3 - 2 * x);  // smoothstep: no kink in the weight as a pinch starts
    const double w = cfg_.w_pinch * (1.0 + cfg_.pinch_close_gain * closeness);
    const Eigen::Vector3d target_vec = t.tips[f] - t.tips[th];
    const Eigen::Vector3d ep = (k.tips[f] - k.tips[th]) - target_vec;
    cost += w * ep.squaredNorm();
    g += 2 * w * (k.tip_jacobians[f] - k.tip_jacobians[th]).transpose() * ep;
  }
  // The aperture is over every finger: with one occluded (its human tip is the tracker's guess)
  // it is not a target.
  const bool all_visible = std::all_of(t.visible.begin(), t.visible.end(), [](bool b) { return b; });
  if (cfg_.w_aperture > 0 && all_visible) {
    const Eigen::Vector3d& c = palm_centre_;
    double ap = 0;
    Eigen::VectorXd dap = Eigen::VectorXd::Zero(v.size());
    for (size_t f = 0; f < nf; ++f) {
      const Eigen::Vector3d d = k.tips[f] - c;
      const double n = std::max(d.norm(), 1e-9);
      ap += n;
      dap += k.tip_jacobians[f].transpose() * (d / n);
    }
    ap /= static_cast<double>(nf);
    dap /= static_cast<double>(nf);
    const double e = ap - t.aperture_m;
    cost += cfg_.w_aperture * e * e;
    g += 2 * cfg_.w_aperture * e * dap;
  }
  cost *= kCm2;
  g *= kCm2;
  const Eigen::VectorXd dv = v - last_;
  cost += cfg_.w_smooth * dv.squaredNorm();
  g += 2 * cfg_.w_smooth * dv;
  if (gradient) *gradient = g * kConditioning;
  return cost * kConditioning;
}

namespace {

double nlopt_objective(unsigned n, const double* x, double* grad, void* data) {
  auto* p = static_cast<Retargeter::Problem*>(data);
  p->at(x);
  ++p->evaluations;
  Eigen::VectorXd g;
  const double c = p->owner->objective(p->v, p->k, *p->targets, grad ? &g : nullptr);
  if (grad)
    for (unsigned i = 0; i < n; ++i) grad[i] = g[p->free[i]];
  return c;
}

// One constraint per pair of parts (the palm and each finger): margin - the nearest of their
// checked link pairs <= 0. Grouping keeps SLSQP's subproblem small (10 rows, not 61); the
// gradient is the nearest pair's, which is the active one.
void nlopt_collision(unsigned m, double* result, unsigned n, const double* x, double* grad, void* data) {
  auto* p = static_cast<Retargeter::Problem*>(data);
  p->at(x);
  const auto& pairs = p->hand->self_pairs();
  std::fill(result, result + m, -std::numeric_limits<double>::infinity());
  std::vector<HandModel::Distance>& nearest = p->nearest;
  nearest.assign(m, HandModel::Distance{});
  std::vector<int>& nearest_pair = p->nearest_pair;
  nearest_pair.assign(m, -1);
  for (size_t i = 0; i < pairs.size(); ++i) {
    const int g = p->group[i];
    // Pairs farther than the group's nearest so far need no exact distance.
    const double bound = std::min(p->cfg->collision_activation_m, nearest[g].distance_m);
    const auto d = p->hand->pair_distance(p->k, pairs[i], bound);
    if (d.distance_m < nearest[g].distance_m) {
      nearest[g] = d;
      nearest_pair[g] = static_cast<int>(i);
    }
  }
  for (unsigned g = 0; g < m; ++g) {
    result[g] = p->cfg->collision_margin_m - std::min(nearest[g].distance_m, 1.0);
    if (!grad) continue;
    std::fill(grad + static_cast<size_t>(g) * n, grad + static_cast<size_t>(g + 1) * n, 0.0);
    const auto& d = nearest[g];
    if (nearest_pair[g] < 0 || !d.exact) continue;
    const auto& pr = pairs[nearest_pair[g]];
    const auto& A = p->hand->bodies()[pr.a];
    const auto& B = p->hand->bodies()[pr.b];
    p->hand->point_jacobian(p->k, A.finger, A.segment, d.point_a, p->ja);
    p->hand->point_jacobian(p->k, B.finger, B.segment, d.point_b, p->jb);
    // d(distance)/dv = u . (J_a - J_b); the constraint is its negative.
    const Eigen::RowVectorXd row = -(d.direction.transpose() * (p->ja - p->jb));
    for (unsigned j = 0; j < n; ++j) grad[g * n + j] = row[p->free[j]];
  }
}

}  // namespace

RetargetResult Retargeter::solve(const HandTargets& targets, const std::vector<bool>& held_fingers) {
  std::vector<int> free;
  std::vector<bool> held_var(hand_.num_variables(), false);
  for (size_t f = 0; f < hand_.fingers().size(); ++f)
    if (f < held_fingers.size() && held_fingers[f])
      for (int v : hand_.finger_variables(static_cast<int>(f))) held_var[v] = true;
  for (int v = 0; v < hand_.num_variables(); ++v)
    if (!held_var[v]) free.push_back(v);

  RetargetResult r;
  r.variables = last_;
  if (!free.empty()) {
    if (!opt_ || free != cached_free_) {
      // One optimizer per set of free variables (it only changes when a finger is occluded).
      opt_ = std::make_unique<nlopt::opt>(nlopt::LD_SLSQP, static_cast<unsigned>(free.size()));
      opt_->set_min_objective(nlopt_objective, problem_.get());
      opt_->add_inequality_mconstraint(nlopt_collision, problem_.get(), std::vector<double>(problem_->groups, 1e-6));
      opt_->set_xtol_abs(cfg_.xtol_rad);
      opt_->set_maxeval(cfg_.max_evaluations);
      cached_free_ = free;
    }
    // Bounds: the joint limits, and at most max_step_rad from the last target: a solve cannot
    // jump to another basin (the far side of a finger) in one frame.
    std::vector<double> lo, hi;
    for (int v : free) {
      lo.push_back(std::max(hand_.variable_lower()[v], last_[v] - cfg_.max_step_rad));
      hi.push_back(std::min(hand_.variable_upper()[v], last_[v] + cfg_.max_step_rad));
    }
    opt_->set_lower_bounds(lo);
    opt_->set_upper_bounds(hi);
    problem_->targets = &targets;
    problem_->free = free;
    problem_->base = last_;
    problem_->cached_x.clear();
    problem_->evaluations = 0;
    std::vector<double> x;
    for (int v : free) x.push_back(last_[v]);
    double f = 0;
    nlopt::result res = nlopt::FAILURE;
    try {
      res = opt_->optimize(x, f);
    } catch (const nlopt::roundoff_limited&) {
      res = nlopt::ROUNDOFF_LIMITED;  // x holds the best point found; it is checked below
    } catch (const std::exception&) {
      res = nlopt::FAILURE;
    }
    r.status = static_cast<int>(res);
    r.evaluations = problem_->evaluations;
    for (size_t i = 0; i < free.size(); ++i) r.variables[free[i]] = x[i];
    r.variables = r.variables.cwiseMax(hand_.variable_lower()).cwiseMin(hand_.variable_upper());
  }
  const auto k = hand_.kinematics(r.variables);
  r.min_self_distance_m = hand_.min_self_distance(k);
  if (!r.variables.allFinite() || r.min_self_distance_m < 0) {
    ++rejected_;
    r.kept_last = true;
    r.variables = last_;
    r.min_self_distance_m = hand_.min_self_distance(hand_.kinematics(last_));
  }
  last_ = r.variables;
  r.joints = hand_.joints_from_variables(r.variables);
  return r;
}

Eigen::VectorXd joint_copy(const HandModel& hand, const HumanHandAngles& human, bool clamp) {
  static const char* thumb_joints[4] = {"rot", "cmc", "mcp", "ip"};
  static const char* finger_joints[4] = {"abd", "mcp", "pip", "dip"};
  Eigen::VectorXd v = Eigen::VectorXd::Zero(hand.num_variables());
  for (int var = 0; var < hand.num_variables(); ++var) {
    const std::string& name = hand.joint_limits()[hand.variable_joint(var)].name;
    for (int f = 0; f < kHumanFingers; ++f)
      for (int j = 0; j < 4; ++j) {
        const std::string want = std::string(kHumanFingerNames[f]) + "_" + (f == 0 ? thumb_joints[j] : finger_joints[j]);
        if (want == name) v[var] = human.finger[f][j];
      }
  }
  if (clamp) v = v.cwiseMax(hand.variable_lower()).cwiseMin(hand.variable_upper());
  return hand.joints_from_variables(v);
}

}  // namespace tether

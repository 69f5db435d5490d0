#include "sim/follower/follower.hpp"

#include <mujoco/mujoco.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <stdexcept>

#include <tether/authority_t.hpp>

#include "common/channels.hpp"
#include "common/frames.hpp"
#include "common/random.hpp"
#include "common/robot/robot_model.hpp"

namespace tether {
namespace {

double uniform(uint64_t& s, double lo, double hi) {
  return lo + (hi - lo) * uniform01(s);
}

int require_id(const mjModel* m, mjtObj type, const std::string& name, const char* what) {
  const int id = mj_name2id(m, type, name.c_str());
  if (id < 0) throw std::runtime_error(std::string("scene has no ") + what + " '" + name + "'");
  return id;
}

Eigen::Isometry3d body_pose(const mjData* d, int body) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  const mjtNum* q = d->xquat + 4 * body;
  T.linear() = Eigen::Quaterniond(q[0], q[1], q[2], q[3]).toRotationMatrix();
  T.translation() = Eigen::Vector3d(d->xpos[3 * body], d->xpos[3 * body + 1], d->xpos[3 * body + 2]);
  return T;
}

}  // namespace

FollowerConfig FollowerConfig::from(Config& cfg, const std::string& base_dir) {
  FollowerConfig c;
  c.robot_config = resolve_path(
      cfg.get_string(
          {"follower.robot", "path", "the robot TOML, relative to the config file; \"\" = the shipped robot `--robot` names"},
          c.robot_config),
      base_dir);
  c.scene = resolve_path(
      cfg.get_string({"follower.scene", "path", "MJCF scene including the robot; \"\" = the shipped scene of `--robot`"},
                     c.scene),
      base_dir);
  c.physics_rate_hz = cfg.get_double({"follower.physics_rate_hz", "Hz", "MuJoCo steps"}, c.physics_rate_hz, 100, 20000);
  c.command_rate_hz = cfg.get_double({"follower.command_rate_hz", "Hz", "nominal command rate (sets the stale default)"},
                                     c.command_rate_hz, 1, 10000);
  c.stale_timeout_s =
      cfg.get_double({"follower.stale_timeout_s", "s", "no fresh command for this long: hold (0 = 3 command periods)"},
                     c.stale_timeout_s, 0, 10);
  c.authority_timeout_s = cfg.get_double({"follower.authority_timeout_s", "s",
                                          "position commands need ACTIVE/DEGRADED heard this recently (and an authority or lease "
                                          "message's stamp must be this close to now)"},
                                         c.authority_timeout_s, 0.005, 10);
  c.max_speed_factor = cfg.get_double(
      {"follower.max_speed_factor", "", "the control target moves at most this × the URDF velocity limit per physics step"},
      c.max_speed_factor, 0.1, 10);
  c.reset_arm = cfg.get_bool({"follower.reset_arm", "",
                              "an episode reset puts the arm at home (a teleport); false: only the object and the gripper "
                              "are reset, the arm stays where it is (it went home by a planned path: `tether-episode --home`)"},
                             c.reset_arm);
  c.read_only = cfg.get_bool({"follower.read_only", "",
                              "publish state and refuse every command, the announced owner's under ACTIVE authority "
                              "included (a real arm connected before it may move: docs/follower-contract.md, \"Read-only\")"},
                             c.read_only);
  c.plant.payload_kg = cfg.get_double({"follower.plant.payload_kg", "kg",
                                       "stand-in for a real arm: a weight at the hand that gravity compensation does not know"},
                                      c.plant.payload_kg, 0, 50);
  c.plant.friction_nm = cfg.get_double({"follower.plant.friction_nm", "N m", "stand-in: dry friction on every arm joint"},
                                       c.plant.friction_nm, 0, 100);
  c.plant.damping_scale =
      cfg.get_double({"follower.plant.damping_scale", "", "stand-in: arm joint damping ×"}, c.plant.damping_scale, 0.01, 100);
  c.plant.gain_scale =
      cfg.get_double({"follower.plant.gain_scale", "", "stand-in: arm position-actuator gain ×"}, c.plant.gain_scale, 0.05, 20);
  c.plant.joint_offset_rad = cfg.get_doubles(
      {"follower.plant.joint_offset_rad", "rad", "stand-in: encoder offset per joint (reported = true + offset; [] = none)"},
      c.plant.joint_offset_rad);
  c.gravity_compensation =
      cfg.get_bool({"follower.gravity_compensation", "", "arm joints get MuJoCo's bias forces"}, c.gravity_compensation);
  c.cube_x_min_m = cfg.get_double({"follower.cube_x_min_m", "m", "cube start region (base frame)"}, c.cube_x_min_m);
  c.cube_x_max_m = cfg.get_double({"follower.cube_x_max_m", "m", "cube start region (base frame)"}, c.cube_x_max_m);
  c.cube_y_min_m = cfg.get_double({"follower.cube_y_min_m", "m", "cube start region (base frame)"}, c.cube_y_min_m);
  c.cube_y_max_m = cfg.get_double({"follower.cube_y_max_m", "m", "cube start region (base frame)"}, c.cube_y_max_m);
  c.cube_yaw_max_rad =
      cfg.get_double({"follower.cube_yaw_max_rad", "rad", "yaw drawn from [−max, max]"}, c.cube_yaw_max_rad, 0, M_PI);
  c.success_hold_s =
      cfg.get_double({"follower.success_hold_s", "s", "cube at rest in the goal this long = success"}, c.success_hold_s, 0, 60);
  c.rest_speed_m_s = cfg.get_double({"follower.rest_speed_m_s", "m/s", "\"at rest\""}, c.rest_speed_m_s, 0, 10);
  if (c.cube_x_min_m > c.cube_x_max_m || c.cube_y_min_m > c.cube_y_max_m)
    throw ConfigError(cfg.source() + ": follower cube region has min > max");
  return c;
}

Micros FollowerConfig::stale_timeout_us() const {
  return stale_timeout_s > 0 ? from_seconds(stale_timeout_s) : 3 * period_from_rate_hz(command_rate_hz);
}

MujocoFollower::MujocoFollower(const FollowerConfig& config)
    : cfg_(config), robot_(RobotDescription::load(config.robot_config)), gate_({}) {
  const RobotModel model = RobotModel::load_urdf_file(robot_.urdf, {robot_.base_link, robot_.tip_link});
  joint_names_ = model.joint_names();
  if (robot_.home.size() != joint_names_.size())
    throw std::runtime_error(config.robot_config + ": robot.home has " + std::to_string(robot_.home.size()) + " values for " +
                             std::to_string(joint_names_.size()) + " joints");
  gate_ = CommandGate(joint_names_);
  for (const auto& lim : model.joint_limits()) {
    lower_.push_back(lim.continuous ? -1e9 : lim.lower);
    upper_.push_back(lim.continuous ? 1e9 : lim.upper);
    max_step_.push_back(cfg_.max_speed_factor * lim.velocity / cfg_.physics_rate_hz);
  }

  char err[1000] = "";
  if (!std::filesystem::is_regular_file(cfg_.scene)) throw std::runtime_error(cfg_.scene + ": no such scene file");
  m_ = mj_loadXML(cfg_.scene.c_str(), nullptr, err, sizeof err);
  if (!m_) throw std::runtime_error(cfg_.scene + ": " + err);
  d_ = mj_makeData(m_);
  dt_us_ = period_from_rate_hz(cfg_.physics_rate_hz);
  m_->opt.timestep = static_cast<double>(dt_us_) * 1e-6;
  stale_timeout_us_ = cfg_.stale_timeout_us();

  for (const auto& name : joint_names_) {
    const int j = require_id(m_, mjOBJ_JOINT, name, "joint");
    qpos_adr_.push_back(m_->jnt_qposadr[j]);
    dof_adr_.push_back(m_->jnt_dofadr[j]);
    int act = -1;
    for (int a = 0; a < m_->nu; ++a)
      if (m_->actuator_trntype[a] == mjTRN_JOINT && m_->actuator_trnid[2 * a] == j) act = a;
    if (act < 0) throw std::runtime_error(cfg_.scene + ": joint '" + name + "' has no actuator");
    actuator_.push_back(act);
  }
  apply_plant();
  const int gj = require_id(m_, mjOBJ_JOINT, robot_.gripper_joint, "gripper joint");
  gripper_qpos_ = m_->jnt_qposadr[gj];
  gripper_dof_ = m_->jnt_dofadr[gj];
  gripper_actuator_ = require_id(m_, mjOBJ_ACTUATOR, robot_.gripper_actuator, "gripper actuator");
  cube_body_ = require_id(m_, mjOBJ_BODY, cfg_.cube_body, "cube body");
  if (m_->body_jntnum[cube_body_] != 1 || m_->jnt_type[m_->body_jntadr[cube_body_]] != mjJNT_FREE)
    throw std::runtime_error(cfg_.scene + ": body '" + cfg_.cube_body + "' needs exactly one free joint");
  cube_qpos_ = m_->jnt_qposadr[m_->body_jntadr[cube_body_]];
  cube_geom_ = m_->body_geomadr[cube_body_];
  goal_geom_ = require_id(m_, mjOBJ_GEOM, cfg_.goal_geom, "goal geom");
  for (const auto& g : robot_.finger_geoms) finger_geoms_.push_back(require_id(m_, mjOBJ_GEOM, g, "finger geom"));
  reset(0, "", 0);
}

// The stand-in's differences from the model, on the loaded mjModel: friction and damping on the
// arm's dofs, the arm actuators' gain (a position actuator's bias is -kp q: both scale).
void MujocoFollower::apply_plant() {
  const auto& p = cfg_.plant;
  if (!p.joint_offset_rad.empty() && p.joint_offset_rad.size() != qpos_adr_.size())
    throw std::runtime_error(cfg_.robot_config + ": follower.plant.joint_offset_rad has " +
                             std::to_string(p.joint_offset_rad.size()) + " values for " + std::to_string(qpos_adr_.size()) +
                             " joints");
  for (size_t i = 0; i < dof_adr_.size(); ++i) {
    m_->dof_frictionloss[dof_adr_[i]] += p.friction_nm;
    m_->dof_damping[dof_adr_[i]] *= p.damping_scale;
    m_->actuator_gainprm[mjNGAIN * actuator_[i]] *= p.gain_scale;
    m_->actuator_biasprm[mjNBIAS * actuator_[i] + 1] *= p.gain_scale;
  }
  const int site = mj_name2id(m_, mjOBJ_SITE, robot_.tip_link.c_str());
  payload_body_ = site >= 0 ? m_->site_bodyid[site] : -1;
  // The TCP site's body may be a massless frame: the weight goes on the first body up with mass.
  while (payload_body_ > 0 && m_->body_mass[payload_body_] <= 0) payload_body_ = m_->body_parentid[payload_body_];
}

double MujocoFollower::offset(size_t i) const {
  return cfg_.plant.joint_offset_rad.empty() ? 0.0 : cfg_.plant.joint_offset_rad[i];
}

MujocoFollower::~MujocoFollower() {
  mj_deleteData(d_);
  mj_deleteModel(m_);
}

void MujocoFollower::reset(int64_t seed, const std::string& episode_id, Micros now_us) {
  // reset_arm = false: the arm stays where it is (a real arm cannot teleport: it went home by a
  // planned path); only the object and the gripper are reset.
  std::vector<double> arm = robot_.home;
  if (!cfg_.reset_arm && steps_ > 0)
    for (size_t i = 0; i < qpos_adr_.size(); ++i) arm[i] = d_->qpos[qpos_adr_[i]];
  mj_resetData(m_, d_);
  measured_hold_latched_ = false;
  for (size_t i = 0; i < qpos_adr_.size(); ++i) {
    d_->qpos[qpos_adr_[i]] = arm[i];
    d_->ctrl[actuator_[i]] = arm[i];
  }
  goal_ = arm;
  // Gripper open; a joint coupled to it by an equality (the mimic finger) opens with it.
  const int gj = mj_name2id(m_, mjOBJ_JOINT, robot_.gripper_joint.c_str());
  d_->qpos[gripper_qpos_] = robot_.gripper_travel_m;
  for (int e = 0; e < m_->neq; ++e)
    if (m_->eq_type[e] == mjEQ_JOINT && m_->eq_obj2id[e] == gj)
      d_->qpos[m_->jnt_qposadr[m_->eq_obj1id[e]]] = robot_.gripper_travel_m;
  gripper_cmd_ = 1.0;
  d_->ctrl[gripper_actuator_] = robot_.gripper_travel_m;

  uint64_t rng = static_cast<uint64_t>(seed) * 0x2545F4914F6CDD1Dull + 1;
  const double x = uniform(rng, cfg_.cube_x_min_m, cfg_.cube_x_max_m);
  const double y = uniform(rng, cfg_.cube_y_min_m, cfg_.cube_y_max_m);
  const double yaw = uniform(rng, -cfg_.cube_yaw_max_rad, cfg_.cube_yaw_max_rad);
  const double half = m_->geom_size[3 * cube_geom_ + 2];
  double* cq = d_->qpos + cube_qpos_;
  cq[0] = x;
  cq[1] = y;
  cq[2] = half;
  cq[3] = std::cos(yaw / 2);
  cq[4] = 0;
  cq[5] = 0;
  cq[6] = std::sin(yaw / 2);
  mj_forward(m_, d_);

  t0_us_ = now_us;
  steps_ = 0;
  mode_ = cfg_.read_only ? follower_state_t::MODE_READ_ONLY : follower_state_t::MODE_IDLE;
  gate_.clear();
  last_trace_ = trace_t{};
  last_trace_.device_seq = -1;
  episode_id_ = episode_id;
  seed_ = seed;
  grasped_ = in_goal_ = was_lifted_ = success_ = false;
  phase_ = task_state_t::PHASE_RESET;
  rest_since_us_ = -1;
}

void MujocoFollower::advance_to(Micros now_us) {
  const int64_t target = (now_us - t0_us_) / dt_us_;
  while (steps_ < target) step_once();
}

void MujocoFollower::step_once() {
  const Micros t = t0_us_ + steps_ * dt_us_;
  const bool commanded = mode_ == follower_state_t::MODE_FOLLOWING || mode_ == follower_state_t::MODE_HOLD_COMMANDED;
  if (mode_ == follower_state_t::MODE_FOLLOWING && !motion_authorized(t)) {
    refuse_motion();  // the authority went silent: a consumer that stops hearing it treats it as REVOKED
  } else if (commanded && t - gate_.last_accept_us() > stale_timeout_us_) {
    hold_measured();  // defense in depth: stale commands never keep the arm moving
    mode_ = follower_state_t::MODE_HOLD_STALE;
    measured_hold_latched_ = true;
    ++stale_holds_;
  }
  slew_control();
  if (cfg_.gravity_compensation)  // bias forces of the current state (computed by the last step)
    for (int dof : dof_adr_) d_->qfrc_applied[dof] = d_->qfrc_bias[dof];
  if (cfg_.plant.payload_kg > 0 && payload_body_ > 0)  // the unknown payload's weight
    d_->xfrc_applied[6 * payload_body_ + 2] = -cfg_.plant.payload_kg * 9.81;
  if (step_observer_) step_observer_(m_, d_);
  const auto t_step = std::chrono::steady_clock::now();
  mj_step(m_, d_);
  mj_step_s_ += std::chrono::duration<double>(std::chrono::steady_clock::now() - t_step).count();
  ++mj_steps_total_;
  ++steps_;
  update_task();
}

// The arm holds where it is; the gripper keeps its last command. Latching the gripper's measured
// opening would take the squeeze off a held object and drop it on every fault.
void MujocoFollower::hold_measured() {
  for (size_t i = 0; i < qpos_adr_.size(); ++i) goal_[i] = d_->ctrl[actuator_[i]] = d_->qpos[qpos_adr_[i]];
}

// The follower's own step bound: whatever it was told, the control target moves at most
// max_speed_factor x the joint's velocity limit per physics step, inside the joint limits.
void MujocoFollower::slew_control() {
  bool clamped = false;
  for (size_t i = 0; i < actuator_.size(); ++i) {
    double& ctrl = d_->ctrl[actuator_[i]];
    const double goal = std::clamp(goal_[i], lower_[i], upper_[i]);
    const double step = std::clamp(goal - ctrl, -max_step_[i], max_step_[i]);
    clamped = clamped || step != goal - ctrl;
    ctrl += step;
  }
  if (clamped) ++clamped_steps_;
}

void MujocoFollower::on_authority(int8_t state, Micros stamp_us, Micros now_us) {
  advance_to(now_us);
  if (!stamp_fresh(stamp_us, now_us, cfg_.authority_timeout_us())) {
    ++stale_authority_;
    return;
  }
  authority_state_ = state;
  authority_rx_ = now_us;
  if (!motion_authorized(now_us)) refuse_motion();
}

void MujocoFollower::on_lease(const std::string& holder, Micros stamp_us, Micros now_us) {
  if (!stamp_fresh(stamp_us, now_us, cfg_.authority_timeout_us())) {
    ++stale_authority_;
    return;
  }
  lease_holder_ = holder;
  lease_rx_ = now_us;
}

bool MujocoFollower::motion_authorized(Micros now_us) const {
  const bool fresh = authority_rx_ >= 0 && now_us - authority_rx_ <= cfg_.authority_timeout_us();
  return fresh && (authority_state_ == authority_t::STATE_ACTIVE || authority_state_ == authority_t::STATE_DEGRADED);
}

// Without authority the arm stops where it is (REVOKED holds the measured position); a hold the
// owner already commanded stays as it is.
void MujocoFollower::refuse_motion() {
  if (mode_ != follower_state_t::MODE_FOLLOWING) return;
  hold_measured();
  mode_ = follower_state_t::MODE_HOLD_NO_AUTHORITY;
  measured_hold_latched_ = true;
}

CommandGate::Verdict MujocoFollower::apply_command(const joint_command_t& c, Micros now_us) {
  // Read-only by configuration: before the gate, so nobody even takes the lease.
  if (cfg_.read_only) {
    ++rejected_;  // the node counts command.read_only from the verdict
    return CommandGate::Verdict::kReadOnly;
  }
  const bool lease_fresh = lease_rx_ >= 0 && now_us - lease_rx_ <= lease_max_age_us();
  const auto v = gate_.check(c, now_us, stale_timeout_us_, lease_fresh ? lease_holder_ : std::string());
  if (v != CommandGate::Verdict::kAccepted && v != CommandGate::Verdict::kTakeover) {
    ++rejected_;
    return v;
  }
  if (c.mode == joint_command_t::MODE_POSITION && !motion_authorized(now_us)) {
    // The owner is who it says, but the follower has not heard that motion is allowed.
    ++rejected_;
    ++refused_no_authority_;
    refuse_motion();
    last_trace_ = c.trace;
    return CommandGate::Verdict::kNoAuthority;
  }
  switch (c.mode) {
    case joint_command_t::MODE_POSITION:
      for (size_t i = 0; i < actuator_.size(); ++i) goal_[i] = c.position[i] - offset(i);  // commands are in encoder terms
      gripper_cmd_ = std::clamp(c.gripper_opening, 0.0, 1.0);
      d_->ctrl[gripper_actuator_] = gripper_cmd_ * robot_.gripper_travel_m;
      mode_ = follower_state_t::MODE_FOLLOWING;
      measured_hold_latched_ = false;
      break;
    case joint_command_t::MODE_HOLD:  // keep the last approved command
      if (mode_ == follower_state_t::MODE_HOLD_STALE || mode_ == follower_state_t::MODE_IDLE ||
          mode_ == follower_state_t::MODE_HOLD_NO_AUTHORITY)
        hold_measured();
      mode_ = follower_state_t::MODE_HOLD_COMMANDED;
      measured_hold_latched_ = false;
      break;
    default:  // MODE_HOLD_MEASURED
      // Latch the measured pose once, when the hold begins. Re-latching on every command (500 Hz)
      // leaves no restoring force: a moving or loaded arm creeps (the fault drill measured 5-7 mm
      // of drift after braking).
      if (!measured_hold_latched_) hold_measured();
      measured_hold_latched_ = true;
      mode_ = follower_state_t::MODE_HOLD_COMMANDED;
      break;
  }
  last_trace_ = c.trace;
  return v;
}

bool MujocoFollower::cube_touches(int geom) const {
  for (int i = 0; i < d_->ncon; ++i) {
    const mjContact& c = d_->contact[i];
    if ((c.geom1 == geom && c.geom2 == cube_geom_) || (c.geom2 == geom && c.geom1 == cube_geom_)) return true;
  }
  return false;
}

void MujocoFollower::update_task() {
  bool all_fingers = true, any_finger = false;
  for (int g : finger_geoms_) {
    const bool t = cube_touches(g);
    all_fingers = all_fingers && t;
    any_finger = any_finger || t;
  }
  grasped_ = all_fingers;
  const double half = m_->geom_size[3 * cube_geom_ + 2];
  const double* p = d_->xpos + 3 * cube_body_;
  const double* gp = d_->geom_xpos + 3 * goal_geom_;
  const double* gs = m_->geom_size + 3 * goal_geom_;
  const bool on_table = p[2] < half + 0.005;
  const bool lifted = p[2] > half + 0.01;
  if (grasped_ && lifted) was_lifted_ = true;
  in_goal_ = std::abs(p[0] - gp[0]) <= gs[0] && std::abs(p[1] - gp[1]) <= gs[1] && on_table;
  const double* v = d_->qvel + m_->jnt_dofadr[m_->body_jntadr[cube_body_]];
  const bool at_rest = std::sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]) < cfg_.rest_speed_m_s;
  const Micros t = t0_us_ + steps_ * dt_us_;
  if (in_goal_ && !any_finger && at_rest) {
    if (rest_since_us_ < 0) rest_since_us_ = t;
    success_ = t - rest_since_us_ >= from_seconds(cfg_.success_hold_s);
  } else {
    rest_since_us_ = -1;
    success_ = false;
  }
  if (in_goal_ && !any_finger)
    phase_ = task_state_t::PHASE_PLACED;
  else if (grasped_)
    phase_ = lifted ? task_state_t::PHASE_TRANSPORT : task_state_t::PHASE_GRASPED;
  else if (was_lifted_ && on_table && !in_goal_)
    phase_ = task_state_t::PHASE_DROPPED;
  else if (phase_ != task_state_t::PHASE_DROPPED)
    phase_ = task_state_t::PHASE_REACH;
}

std::vector<double> MujocoFollower::measured_positions() const {
  std::vector<double> q;
  for (size_t i = 0; i < qpos_adr_.size(); ++i) q.push_back(d_->qpos[qpos_adr_[i]] + offset(i));
  return q;
}

follower_state_t MujocoFollower::state(Micros now_us) const {
  follower_state_t s{};
  s.trace = last_trace_;
  s.trace.utime_state = now_us;
  s.robot = robot_.name;
  s.num_joints = static_cast<int16_t>(joint_names_.size());
  s.joint_names = joint_names_;
  for (size_t i = 0; i < joint_names_.size(); ++i) {
    s.position.push_back(d_->qpos[qpos_adr_[i]] + offset(i));
    s.velocity.push_back(d_->qvel[dof_adr_[i]]);
    s.effort.push_back(d_->actuator_force[actuator_[i]]);
  }
  s.gripper_opening = std::clamp(d_->qpos[gripper_qpos_] / robot_.gripper_travel_m, 0.0, 1.0);
  const int base = mj_name2id(m_, mjOBJ_BODY, robot_.base_link.c_str());
  const int site = mj_name2id(m_, mjOBJ_SITE, robot_.tip_link.c_str());
  Eigen::Isometry3d tcp = Eigen::Isometry3d::Identity();
  if (site >= 0) {
    Eigen::Matrix3d R;
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 3; ++c) R(r, c) = d_->site_xmat[9 * site + 3 * r + c];
    tcp.linear() = R;
    tcp.translation() = Eigen::Vector3d(d_->site_xpos[3 * site], d_->site_xpos[3 * site + 1], d_->site_xpos[3 * site + 2]);
  }
  s.tcp_pose = to_pose(body_pose(d_, std::max(base, 0)).inverse() * tcp);
  s.mode = mode_;
  s.accepted_owner = gate_.owner();
  s.last_command_seq = gate_.has_owner() ? gate_.last_seq() : -1;
  s.rejected_commands = rejected_;
  return s;
}

task_state_t MujocoFollower::task(Micros now_us) const {
  task_state_t t{};
  t.trace.utime_state = now_us;
  t.trace.device_seq = -1;
  t.task = "pick_place_cube";
  t.episode_id = episode_id_;
  t.seed = seed_;
  const int base = mj_name2id(m_, mjOBJ_BODY, robot_.base_link.c_str());
  const Eigen::Isometry3d base_inv = body_pose(d_, std::max(base, 0)).inverse();
  t.object_pose = to_pose(base_inv * body_pose(d_, cube_body_));
  Eigen::Isometry3d goal = Eigen::Isometry3d::Identity();
  goal.translation() =
      Eigen::Vector3d(d_->geom_xpos[3 * goal_geom_], d_->geom_xpos[3 * goal_geom_ + 1], d_->geom_xpos[3 * goal_geom_ + 2]);
  t.goal_pose = to_pose(base_inv * goal);
  t.grasp_detected = grasped_;
  t.object_in_goal = in_goal_;
  t.success = success_;
  t.phase = phase_;
  return t;
}

}  // namespace tether

#include "services/servo/servo.hpp"

#include <algorithm>
#include <cmath>

#include "common/channels.hpp"
#include "common/frames.hpp"
#include "services/servo/servo_stages.hpp"

namespace tether {
namespace {
constexpr double kHalted = 0.01;  // a scale under 1% is reported as a halt
}  // namespace

ServoConfig ServoConfig::from(Config& cfg) {
  ServoConfig c;
  c.rate_hz =
      cfg.get_double({"servo.rate_hz", "Hz", "command rate when no new target arrives: holds, timeouts and the ramp (the floor)"},
                     c.rate_hz, 10, 5000);
  c.shadow = cfg.get_bool({"servo.shadow", "",
                           "shadow: compute every command and publish it on TETHER_COMMAND_SHADOW, never on TETHER_COMMAND "
                           "(it never owns the follower; beside a read-only real arm)"},
                          c.shadow);
  c.command_on_target = cfg.get_bool({"servo.command_on_target", "",
                                      "also command at once on every new target or joint target (event-driven: no wait for "
                                      "the timer); each step integrates over the time since the last, at most 1.5 periods"},
                                     c.command_on_target);
  c.linear_gain = cfg.get_double({"servo.linear_gain", "1/s", "pose error → twist"}, c.linear_gain, 0.1, 1000);
  c.angular_gain = cfg.get_double({"servo.angular_gain", "1/s", "pose error → twist"}, c.angular_gain, 0.1, 1000);
  c.joint_gain = cfg.get_double({"servo.joint_gain", "1/s",
                                 "joint error → joint velocity for a leader's joint target (`TETHER_JOINT_TARGET`, tracked in "
                                 "joint space when it is the fresher input and engaged)"},
                                c.joint_gain, 0.1, 1000);
  c.max_linear_m_s = cfg.get_double({"servo.max_linear_m_s", "m/s", "TCP speed caps"}, c.max_linear_m_s, 0.001, 10);
  c.max_angular_rad_s = cfg.get_double({"servo.max_angular_rad_s", "rad/s", "TCP speed caps"}, c.max_angular_rad_s, 0.001, 50);
  c.damping_min =
      cfg.get_double({"servo.damping_min", "", "DLS damping grows as σ_min falls under damping_sigma"}, c.damping_min, 0, 1);
  c.damping_max =
      cfg.get_double({"servo.damping_max", "", "DLS damping grows as σ_min falls under damping_sigma"}, c.damping_max, 0, 1);
  c.damping_sigma = cfg.get_double({"servo.damping_sigma", "", "DLS damping grows as σ_min falls under damping_sigma"},
                                   c.damping_sigma, 1e-6, 1);
  c.singularity_slow =
      cfg.get_double({"servo.singularity_slow", "", "condition number (MoveIt Servo defaults)"}, c.singularity_slow, 1, 1e6);
  c.singularity_halt =
      cfg.get_double({"servo.singularity_halt", "", "condition number (MoveIt Servo defaults)"}, c.singularity_halt, 1, 1e6);
  c.joint_margin_rad = cfg.get_double({"servo.joint_margin_rad", "rad", "slow-down zone before a joint limit (MoveIt: 0.1)"},
                                      c.joint_margin_rad, 0, 1);
  c.velocity_scale =
      cfg.get_double({"servo.velocity_scale", "", "fraction of the URDF velocity limits"}, c.velocity_scale, 0.01, 1);
  c.max_joint_accel_rad_s2 =
      cfg.get_double({"servo.max_joint_accel_rad_s2", "rad/s²", "on speed-ups"}, c.max_joint_accel_rad_s2, 0.1, 1000);
  c.self_stop_m = cfg.get_double({"servo.self_stop_m", "m", "stop distances (MoveIt: 0.01, 0.02)"}, c.self_stop_m, 0, 1);
  c.scene_stop_m = cfg.get_double({"servo.scene_stop_m", "m", "stop distances (MoveIt: 0.01, 0.02)"}, c.scene_stop_m, 0, 1);
  c.slow_band_m =
      cfg.get_double({"servo.slow_band_m", "m", "slowing starts this far before the stop distance"}, c.slow_band_m, 0.001, 1);
  c.collision_approach_m_s = cfg.get_double(
      {"servo.collision_approach_m_s", "m/s",
       "how fast a pair may close at the slow band's edge; the allowed approach speed falls linearly to 0 at the stop "
       "distance (a velocity damper: the distance converges to the stop, and motion that barely closes a pair is not slowed)"},
      c.collision_approach_m_s, 0.001, 10);
  c.collision_exact_margin_m =
      cfg.get_double({"servo.collision_exact_margin_m", "m",
                      "pairs a bound puts farther than stop + slow band + this (+ the cycle's motion) get that lower bound "
                      "(bounding capsules, face planes) instead of an exact distance (they cannot scale the motion; "
                      "`min_distance_m` is then a lower bound)"},
                     c.collision_exact_margin_m, 0, 10);
  c.target_max_age_s = cfg.get_double({"servo.target_max_age_s", "s", "older targets: HOLD"}, c.target_max_age_s, 0.001, 10);
  c.authority_timeout_s =
      cfg.get_double({"servo.authority_timeout_s", "s", "no `TETHER_AUTHORITY`: REVOKED"}, c.authority_timeout_s, 0.001, 10);
  c.ramp_time_s = cfg.get_double({"servo.ramp_time_s", "s", "ramp-in after every grant"}, c.ramp_time_s, 0, 10);
  c.drift_bound_rad =
      cfg.get_double({"servo.drift_bound_rad", "rad", "commanded stays this close to measured"}, c.drift_bound_rad, 0.001, 1);
  c.lease_periods =
      cfg.get_double({"servo.lease_periods", "periods", "lease expiry ahead of each command"}, c.lease_periods, 1, 1000);
  c.state_max_age_s =
      cfg.get_double({"servo.state_max_age_s", "s", "a follower state stamped longer ago (or further ahead) is ignored"},
                     c.state_max_age_s, 0.001, 10);
  c.state_rebind_s =
      cfg.get_double({"servo.state_rebind_s", "s",
                      "the followed state stream silent this long: follow the next one, re-seeded from what it measures"},
                     c.state_rebind_s, 0.01, 10);
  if (c.singularity_halt <= c.singularity_slow)
    throw ConfigError(cfg.source() + ": servo.singularity_halt must exceed singularity_slow");
  return c;
}

Servo::Servo(const RobotModel& model, const CollisionChecker* collision, ServoConfig config, std::string owner, int64_t lease_id)
    : model_(model),
      collision_(collision),
      cfg_(config),
      owner_(std::move(owner)),
      lease_id_(lease_id),
      jac_(std::make_unique<KDL::ChainJntToJacSolver>(model.chain())),
      n_(model.num_joints()) {
  q_meas_ = q_cmd_ = v_prev_ = Eigen::VectorXd::Zero(n_);
  joint_names_ = model.joint_names();
  // Each pair's stop distance is fixed with the checker: set once, not on every cycle.
  if (collision_)
    for (const auto& pair : collision_->pairs()) pair_stop_m_.push_back(pair.scene ? cfg_.scene_stop_m : cfg_.self_stop_m);
}

namespace {
// How far a follower's seq may move on between two states we hear (lost packets).
constexpr int64_t kStateSeqWindow = 100;
}  // namespace

void Servo::on_state(const follower_state_t& s, Micros now) {
  if (s.joint_names != joint_names_) return;  // not our robot
  if (!stamp_fresh(s.trace.utime_state, now, from_seconds(cfg_.state_max_age_s))) {
    ++stale_states_;  // a replayed log's states, or a follower whose stamps are off
    return;
  }
  const bool followed_alive = have_state_ && now - state_rx_ <= from_seconds(cfg_.state_rebind_s);
  if (followed_alive && (s.seq <= state_seq_ || s.seq > state_seq_ + kStateSeqWindow)) {
    ++foreign_states_;  // not the stream we follow: a second follower, or a forged state
    return;
  }
  if (!followed_alive) {
    // A new stream (start-up, or the followed one went silent): start again from what it
    // measures, never from a remembered state.
    for (int i = 0; i < n_; ++i) q_meas_[i] = s.position[i];
    q_cmd_ = q_meas_;
    v_prev_.setZero();
  }
  for (int i = 0; i < n_; ++i) q_meas_[i] = s.position[i];
  state_seq_ = s.seq;
  state_rx_ = now;
  accepted_owner_ = s.accepted_owner;
  have_state_ = true;
}

void Servo::on_lease(const command_lease_t& l, Micros now) {
  if (!stamp_fresh(l.utime, now, from_seconds(cfg_.authority_timeout_s))) return;
  lease_holder_ = l.holder;
  lease_rx_ = now;
}

void Servo::on_target(const target_t& t, Micros now) {
  input_arrived(t.trace.utime_acquire, target_.trace.utime_acquire, !have_target_);
  target_ = t;
  target_rx_ = now;
  have_target_ = true;
}

void Servo::on_joint_target(const joint_target_t& t, Micros now) {
  if (joint_target_index_.empty() || joint_target_.joint_names != t.joint_names) {
    joint_target_index_.assign(static_cast<size_t>(n_), -1);
    const std::vector<std::string> names = model_.joint_names();
    for (int i = 0; i < n_; ++i)
      for (int k = 0; k < t.num_joints; ++k)
        if (t.joint_names[static_cast<size_t>(k)] == names[static_cast<size_t>(i)])
          joint_target_index_[static_cast<size_t>(i)] = k;
  }
  input_arrived(t.trace.utime_acquire, joint_target_.trace.utime_acquire, !have_joint_target_);
  joint_target_ = t;
  joint_target_rx_ = now;
  have_joint_target_ = true;
}

void Servo::on_authority(const authority_t& a, Micros now) {
  // A state evaluated long ago (a replayed log's ACTIVE) is not permission now.
  if (!stamp_fresh(a.utime, now, from_seconds(cfg_.authority_timeout_s))) {
    ++stale_authority_;
    return;
  }
  const bool moving = a.state == authority_t::STATE_ACTIVE || a.state == authority_t::STATE_DEGRADED;
  if (moving && a.grant_epoch != ramp_epoch_) {
    ramp_epoch_ = a.grant_epoch;
    ramp_start_ = now;
    grant_time_ = a.since_utime;
  }
  authority_ = a;
  authority_rx_ = now;
}

void Servo::on_command_heard(const joint_command_t& c, Micros now) {
  if (c.owner == owner_ && c.lease_id == lease_id_) return;
  // Anyone else on the channel is an intruder unless the authority announced it: keep
  // commanding (the follower refuses it) and say so. Standing by for an unknown owner would let
  // the lease lapse and hand the arm to whoever is publishing.
  const bool announced =
      lease_rx_ >= 0 && now - lease_rx_ <= lease_max_age_us() && !lease_holder_.empty() && c.owner == lease_holder_;
  if (!announced) {
    ++intruder_commands_;
    intruder_owner_ = c.owner;
    intruder_seen_ = now;
    return;
  }
  conflict_ = true;  // the authority named the other servo: stand by and say so
  conflict_owner_ = c.owner;
  conflict_seen_ = now;
}

void Servo::input_arrived(Micros acquire_us, Micros previous_acquire_us, bool first) {
  if (!cfg_.command_on_target) return;
  const bool news = first || acquire_us <= 0 || acquire_us > previous_acquire_us;  // a repeated packet is not
  if (!news) return;
  step_pending_ = true;
  if (!verdict_covers(acquire_us)) ++awaited_verdicts_;
}

bool Servo::verdict_covers(Micros acquire_us) const {
  return acquire_us <= 0 || (authority_rx_ >= 0 && authority_.utime >= acquire_us);
}

bool Servo::step_due(Micros now) const {
  return step_pending_ && last_step_us_ != now && verdict_covers(newest_input_acquire_us());
}

Micros Servo::newest_input_acquire_us() const {
  const bool joint = have_joint_target_ && (!have_target_ || joint_target_rx_ >= target_rx_);
  if (joint) return joint_target_.trace.utime_acquire;
  return have_target_ ? target_.trace.utime_acquire : 0;
}

int8_t Servo::effective_authority(Micros now) const {
  if (authority_rx_ < 0 || now - authority_rx_ > from_seconds(cfg_.authority_timeout_s)) return authority_t::STATE_REVOKED;
  return authority_.state;
}

double Servo::condition_number(const Eigen::VectorXd& q) const {
  KDL::JntArray jq(n_);
  jq.data = q;
  KDL::Jacobian J(n_);
  jac_->JntToJac(jq, J);
  return servo::condition_number(servo::JacobianGram(J.data, false).singular_values());
}

joint_command_t Servo::base_command(Micros now, int8_t mode, int8_t authority) {
  joint_command_t c{};
  c.seq = seq_++;
  const bool joint = have_joint_target_ && (!have_target_ || joint_target_rx_ >= target_rx_);
  c.trace = joint ? joint_target_.trace : have_target_ ? target_.trace : trace_t{};
  if (!have_target_ && !joint) c.trace.device_seq = -1;
  c.trace.utime_command = now;
  c.owner = owner_;
  c.lease_id = lease_id_;
  c.lease_expiry_utime = now + static_cast<Micros>(cfg_.lease_periods * static_cast<double>(cfg_.period_us()));
  c.mode = mode;
  c.authority_state = authority;
  c.num_joints = static_cast<int16_t>(n_);
  c.joint_names = joint_names_;
  c.position.assign(q_cmd_.data(), q_cmd_.data() + n_);
  c.velocity.assign(n_, 0.0);
  c.gripper_opening = joint ? joint_target_.gripper_opening : have_target_ ? target_.gripper_opening : 1.0;
  c.scale_authority = authority_.scale;
  c.scale_joint_limit = c.scale_velocity = c.scale_singularity = c.scale_collision = 1.0;
  c.min_distance_m = -1;
  return c;
}

// servo::limit_velocity_uniformly with this arm's limits, flagging the limit.
double Servo::limit_velocity_uniformly(Eigen::VectorXd& v, int32_t& limiting) const {
  const double s = servo::limit_velocity_uniformly(v, model_.joint_limits(), cfg_.velocity_scale);
  if (s < 1.0) limiting |= joint_command_t::LIMIT_JOINT_VELOCITY;
  return s;
}

// The TCP target's step: pose error -> twist -> damped least squares, velocity limit and the
// singularity handling (slow what raises the condition number; probe out when blocked).
Eigen::VectorXd Servo::cartesian_step(double dt, double ramp, joint_command_t& c, int32_t& limiting, double& s_vel) {
  const Eigen::Isometry3d T_tgt = to_isometry(target_.tcp_target);
  servo::Twist twist = servo::pose_error_twist(model_.forward_kinematics(q_cmd_), T_tgt, cfg_.linear_gain, cfg_.angular_gain,
                                               cfg_.max_linear_m_s, cfg_.max_angular_rad_s);
  twist *= ramp * authority_.scale;
  if (authority_.scale < 1.0) limiting |= joint_command_t::LIMIT_AUTHORITY;
  if (target_.saturated) limiting |= joint_command_t::LIMIT_WORKSPACE;

  KDL::JntArray jq(n_);
  jq.data = q_cmd_;
  KDL::Jacobian J(n_);
  jac_->JntToJac(jq, J);
  const servo::JacobianGram gram(J.data);
  Eigen::VectorXd dq = gram.damped_least_squares(twist * dt, cfg_.damping_min, cfg_.damping_max, cfg_.damping_sigma);
  const double cond = servo::condition_number(gram.singular_values());
  c.condition_number = cond;

  Eigen::VectorXd vq = dq / dt;
  s_vel = limit_velocity_uniformly(vq, limiting);
  dq = vq * dt;

  dq = singularity_stage(dq, cond, T_tgt, limiting, c);
  if (dq.norm() < 1e-9 && cond > cfg_.singularity_slow) {
    // Rare (blocked at a singularity): the joint-space null directions come from the full SVD.
    const Eigen::JacobiSVD<Eigen::MatrixXd> svd(J.data, Eigen::ComputeThinU | Eigen::ComputeThinV);
    dq = probe_out_of_singularity(svd, cond, T_tgt, dt, ramp, dq);
  }
  return dq;
}

// Only the part of the motion that raises the condition number is slowed (to nothing at the
// halt threshold); the rest proceeds if it brings the TCP closer, so the arm can always leave.
Eigen::VectorXd Servo::singularity_stage(const Eigen::VectorXd& dq, double cond, const Eigen::Isometry3d& T_tgt,
                                         int32_t& limiting, joint_command_t& c) const {
  c.scale_singularity = 1.0;
  if (!(cond > cfg_.singularity_slow && condition_number(q_cmd_ + dq) > cond)) return dq;
  const double s_sing = servo::singularity_scale(cond, cfg_.singularity_slow, cfg_.singularity_halt);
  c.scale_singularity = s_sing;
  limiting |= s_sing < kHalted ? int{joint_command_t::LIMIT_SINGULARITY_HALT} : int{joint_command_t::LIMIT_SINGULARITY_SLOW};
  Eigen::VectorXd grad(n_);  // numerical gradient of the condition number
  for (int i = 0; i < n_; ++i) {
    Eigen::VectorXd qh = q_cmd_;
    qh[i] += 1e-6;
    grad[i] = (condition_number(qh) - cond) / 1e-6;
  }
  Eigen::VectorXd free = servo::without_uphill_component(dq, grad);
  // The cond-neutral part is only worth taking if it brings the TCP closer to the target;
  // otherwise it just winds joints around while chasing a target out of reach.
  if (servo::task_error(T_tgt, model_.forward_kinematics(q_cmd_ + free)) >=
      servo::task_error(T_tgt, model_.forward_kinematics(q_cmd_)))
    free.setZero();
  return s_sing * dq + (1.0 - s_sing) * free;
}

// Blocked at a singularity: first-order motion cannot leave it (the target needs a direction
// whose singular value is ~0). Probe small steps along the near-null joint directions and take
// the one that lowers the condition number and the pose error most: leaving is always allowed.
Eigen::VectorXd Servo::probe_out_of_singularity(const Eigen::JacobiSVD<Eigen::MatrixXd>& svd, double cond,
                                                const Eigen::Isometry3d& T_tgt, double dt, double ramp,
                                                const Eigen::VectorXd& blocked) const {
  Eigen::VectorXd dq = blocked;                             // kept when no probe lowers the condition number
  const double probe = 0.5 * dt * ramp * authority_.scale;  // 0.5 rad/s along the null directions
  double best_err = std::numeric_limits<double>::infinity();
  for (const auto& d : servo::null_probe_directions(svd.matrixV(), svd.singularValues(), cfg_.damping_sigma)) {
    const Eigen::VectorXd q_try = q_cmd_ + probe * d;
    if (condition_number(q_try) >= cond) continue;
    const double err = servo::task_error(T_tgt, model_.forward_kinematics(q_try));
    if (err < best_err) {
      best_err = err;
      dq = probe * d;
    }
  }
  return dq;
}

// The joint target's step (a leader arm): the joint error at a gain, no IK and no singularity
// stage (a joint-space motion has none); the common limits follow in step().
Eigen::VectorXd Servo::joint_step(double dt, double ramp, joint_command_t& c, int32_t& limiting, double& s_vel) {
  Eigen::VectorXd goal = q_cmd_;
  for (int i = 0; i < n_; ++i)
    if (joint_target_index_[static_cast<size_t>(i)] >= 0)
      goal[i] = joint_target_.position[static_cast<size_t>(joint_target_index_[static_cast<size_t>(i)])];
  Eigen::VectorXd vq = cfg_.joint_gain * (goal - q_cmd_) * ramp * authority_.scale;
  if (authority_.scale < 1.0) limiting |= joint_command_t::LIMIT_AUTHORITY;
  s_vel = limit_velocity_uniformly(vq, limiting);
  c.condition_number = condition_number(q_cmd_);
  c.scale_singularity = 1.0;
  return vq * dt;
}

std::optional<joint_command_t> Servo::step(Micros now) {
  if (!have_state_) return std::nullopt;
  if (conflict_) {
    if (now - conflict_seen_ <= static_cast<Micros>(cfg_.lease_periods * static_cast<double>(cfg_.period_us())))
      return std::nullopt;
    conflict_ = false;  // the other servo's lease lapsed
  }
  // The time this step integrates over: since the last step, never more than the floor (1.5
  // periods: a stalled process does not make one long step) and never zero.
  const Micros period = cfg_.period_us();
  const Micros dt_us = last_step_us_ < 0 ? period : std::clamp<Micros>(now - last_step_us_, 1, cfg_.floor_us());
  last_step_us_ = now;
  step_pending_ = false;
  const int8_t auth = effective_authority(now);
  if (auth == authority_t::STATE_REVOKED) {
    q_cmd_ = q_meas_;
    v_prev_.setZero();
    joint_command_t c = base_command(now, joint_command_t::MODE_HOLD_MEASURED, auth);
    c.scale_authority = 0;
    c.limiting = joint_command_t::LIMIT_AUTHORITY;
    return c;
  }
  const Micros max_age = from_seconds(cfg_.target_max_age_s);
  // Age is since arrival and since acquisition (the device's stamp, carried by the trace): a
  // target that arrives on time but was sampled long ago is as stale as a missing one.
  auto fresh = [&](Micros rx, const trace_t& tr) {
    return now - rx <= max_age && (tr.utime_acquire <= 0 || std::abs(now - tr.utime_acquire) <= max_age);
  };
  const bool target_ok = have_target_ && fresh(target_rx_, target_.trace) && target_.trace.utime_mapped >= grant_time_;
  // A leader arm's joint target, when it is the fresher input and its gate lets it move.
  const bool joint_ok = have_joint_target_ && joint_target_.engaged && fresh(joint_target_rx_, joint_target_.trace) &&
                        joint_target_.trace.utime_mapped >= grant_time_ && (!target_ok || joint_target_rx_ >= target_rx_);
  if (auth == authority_t::STATE_HOLD || (!target_ok && !joint_ok)) {
    v_prev_.setZero();
    joint_command_t c = base_command(now, joint_command_t::MODE_HOLD, auth);
    c.limiting = joint_command_t::LIMIT_AUTHORITY;
    return c;
  }

  const double dt = to_seconds(dt_us);
  const double ramp = cfg_.ramp_time_s > 0 ? std::clamp(to_seconds(now - ramp_start_) / cfg_.ramp_time_s, 0.0, 1.0) : 1.0;
  joint_command_t c = base_command(now, joint_command_t::MODE_POSITION, auth);
  int32_t limiting = 0;

  double s_vel = 1.0;
  Eigen::VectorXd dq = joint_ok ? joint_step(dt, ramp, c, limiting, s_vel) : cartesian_step(dt, ramp, c, limiting, s_vel);

  dq *= collision_stage(dq, dt, c, limiting);

  const double s_jl = servo::joint_margin_stage(dq, q_cmd_, model_.joint_limits(), cfg_.joint_margin_rad);
  if (s_jl < 1.0) limiting |= joint_command_t::LIMIT_JOINT_POSITION;
  c.scale_joint_limit = s_jl;

  // The singularity projection can enlarge single joints: the velocity limits hold on the final
  // step too (a uniform scale down is always safe).
  Eigen::VectorXd v_out = dq / dt;
  if (servo::cap_joint_velocities(v_out, model_.joint_limits(), cfg_.velocity_scale, s_vel))
    limiting |= joint_command_t::LIMIT_JOINT_VELOCITY;
  dq = v_out * dt;
  const double s_acc = servo::limit_acceleration(v_out, v_prev_, q_cmd_, model_.joint_limits(), cfg_.max_joint_accel_rad_s2, dt);
  dq = v_out * dt;
  if (s_acc < 1.0) limiting |= joint_command_t::LIMIT_JOINT_ACCELERATION;
  c.scale_velocity = s_vel * s_acc;
  v_prev_ = v_out;

  // Never run ahead of the real arm by more than the drift bound (contact, saturation), and let
  // the correction move no joint faster than its velocity limit: a jump in the measured state
  // (a forged or replayed state) cannot make the command jump.
  servo::drift_bounded_update(q_cmd_, dq, q_meas_, model_.joint_limits(), cfg_.velocity_scale, cfg_.drift_bound_rad, dt);

  c.position.assign(q_cmd_.data(), q_cmd_.data() + n_);
  c.velocity.assign(v_out.data(), v_out.data() + n_);
  c.limiting = limiting;
  return c;
}

// Collision: direction-aware, per pair. Only pairs within the slow band (plus this cycle's motion)
// can scale the motion: those are computed exactly (in closed form where the nearest features
// allow, FCL otherwise) and their distance after the step is predicted along the same separating
// direction; the rest get a cheaper lower bound that is beyond the band anyway. This cycle's
// motion moves any point of the arm by at most sum|dq_j| x reach (1.5 m bounds both shipped arms'
// reach), so the band grows with the step.
double Servo::collision_stage(const Eigen::VectorXd& dq, double dt, joint_command_t& c, int32_t& limiting) const {
  c.scale_collision = 1.0;
  if (!collision_ || collision_->pairs().empty()) return 1.0;
  const double band = std::max(cfg_.scene_stop_m, cfg_.self_stop_m) + cfg_.slow_band_m + cfg_.collision_exact_margin_m +
                      1.5 * dq.cwiseAbs().sum();
  const auto d = collision_->distances_now_and_next(q_cmd_, q_cmd_ + dq, band);
  const auto& d_now = d.now;
  const auto& d_next = d.next;
  size_t nearest = 0;
  const double s_col =
      servo::collision_scale(d_now, d_next, pair_stop_m_, cfg_.slow_band_m, cfg_.collision_approach_m_s * dt, nearest);
  c.min_distance_m = d_now[nearest];
  c.nearest_pair = collision_->pair_name(collision_->pairs()[nearest]);
  if (s_col < 1.0)
    limiting |= s_col < kHalted ? int{joint_command_t::LIMIT_COLLISION_HALT} : int{joint_command_t::LIMIT_COLLISION_SLOW};
  c.scale_collision = s_col;
  return s_col;
}

std::optional<joint_command_t> Servo::shutdown_command(Micros now) {
  if (!have_state_ || conflict_) return std::nullopt;
  joint_command_t c = base_command(now, joint_command_t::MODE_HOLD, effective_authority(now));
  c.limiting = joint_command_t::LIMIT_AUTHORITY;
  return c;
}

}  // namespace tether

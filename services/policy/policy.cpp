#include "services/policy/policy.hpp"

#include <algorithm>
#include <cmath>

#include "common/frames.hpp"

namespace tether {

PolicyConfig PolicyConfig::from_card(const ExperimentCard& card) {
  PolicyConfig c;
  c.rate_hz = card.control_rate_hz;
  c.max_observation_age_s = card.max_observation_age_s;
  c.max_speed_m_s = card.max_speed_m_s;
  c.max_rotation_speed_rad_s = card.max_rotation_speed_rad_s;
  c.calibration_epoch = card.calibration_epoch;
  c.gripper_binary = card.gripper_binary;
  c.max_target_lead_m = card.max_target_lead_m;
  return c;
}

device_sample_t leader_sample(const std::string& device_id, int64_t seq, Micros observation_us, Micros now_us,
                              const Eigen::Isometry3d& target, double gripper_opening, int8_t authority_state) {
  device_sample_t s{};
  s.seq = seq;
  s.trace.utime_device = observation_us;
  s.trace.utime_acquire = now_us;
  s.trace.device_seq = seq;
  s.device_id = device_id;
  s.device_kind = device_sample_t::KIND_SYNTHETIC;
  s.pose = to_pose(target);
  s.pose_valid = true;
  s.twist_valid = false;
  s.buttons = authority_state == authority_t::STATE_REVOKED ? 0 : device_sample_t::BUTTON_CLUTCH;
  s.trigger = static_cast<float>(1.0 - std::clamp(gripper_opening, 0.0, 1.0));
  s.tracking = device_sample_t::TRACKING_OK;
  s.confidence = 1;
  return s;
}

target_t leader_target(const device_sample_t& sample, Micros now_us, const Eigen::Isometry3d& target,
                       const Eigen::Isometry3d& raw, double gripper_opening, bool engaged, const std::string& base_frame) {
  target_t t{};
  t.seq = sample.seq;
  t.trace = sample.trace;
  t.trace.utime_mapped = now_us;
  t.base_frame = base_frame;
  t.tcp_target = to_pose(target);
  t.tcp_target_raw = to_pose(raw);
  t.gripper_opening = std::clamp(gripper_opening, 0.0, 1.0);
  t.clutch_engaged = engaged;
  t.scale_translation = 1;
  t.scale_rotation = 1;
  t.zone = target_t::ZONE_OPERATING;
  return t;
}

PolicyCore::PolicyCore(const PolicyModel& model, PolicyConfig config) : model_(model), cfg_(std::move(config)) {}

void PolicyCore::on_state(const follower_state_t& s) {
  state_ = s;
}
void PolicyCore::on_task(const task_state_t& t) {
  task_ = t;
}

void PolicyCore::on_authority(const authority_t& a) {
  if (a.state == authority_t::STATE_REVOKED && authority_ != authority_t::STATE_REVOKED) last_target_.reset();
  authority_ = a.state;
  grant_epoch_ = a.grant_epoch;
}

// Temporal ensembling (ACT, Zhao et al. 2023): the action for this step is the weighted mean of
// what every chunk still covering it predicted for it, weight exp(-ensemble_decay * i) with i = 0
// the oldest chunk. One-step models pass through unchanged. A target_ahead chunk is a path of
// targets fixed in the base frame when it was predicted (ACT's absolute actions), so each is
// re-expressed relative to the TCP of now before averaging; the other actions are relative to
// whatever they move and average as they are.
Action PolicyCore::ensemble(std::vector<Action> chunk, const Eigen::Isometry3d& tcp) {
  const int64_t k = static_cast<int64_t>(chunk.size());
  if (k <= 1) {
    ++step_;
    return chunk.front();
  }
  const bool anchored = model_.info().card.action == "target_ahead";
  chunks_.push_back({step_, tcp, std::move(chunk)});
  while (!chunks_.empty() && chunks_.front().step + k <= step_) chunks_.pop_front();
  Action sum;
  sum.dpos.setZero();
  sum.drot.setZero();
  sum.gripper = 0;
  double total = 0;
  const double decay = model_.info().card.ensemble_decay;
  for (size_t i = 0; i < chunks_.size(); ++i) {
    const Chunk& c = chunks_[i];
    Action a = c.actions[static_cast<size_t>(step_ - c.step)];
    if (anchored) a = action_from_target(target_from_action(a, c.tcp), a.gripper, tcp);
    const double w = std::exp(-decay * static_cast<double>(i));
    sum.dpos += w * a.dpos;
    sum.drot += w * a.drot;
    sum.gripper += w * a.gripper;
    total += w;
  }
  sum.dpos /= total;
  sum.drot /= total;
  sum.gripper /= total;
  if (model_.info().card.gripper_from == "newest") sum.gripper = chunks_.back().actions.front().gripper;
  ++step_;
  return sum;
}

void PolicyCore::on_reset() {
  history_.clear();
  chunks_.clear();
  step_ = 0;
  last_target_.reset();
  state_.reset();
  task_.reset();
}

std::optional<PolicyOutput> PolicyCore::tick(Micros now_us) {
  if (!state_ || !task_) {
    skip_reason_ = "no observation yet";
    skip_code_ = "no_observation";
    counters_.add("skip.no_observation");
    return std::nullopt;
  }
  const Micros max_age = from_seconds(cfg_.max_observation_age_s);
  const Micros state_age = now_us - state_->trace.utime_state, task_age = now_us - task_->trace.utime_state;
  if (state_age > max_age || task_age > max_age) {
    skip_reason_ = "stale observation (state " + std::to_string(state_age / 1000) + " ms, task " +
                   std::to_string(task_age / 1000) + " ms old; limit " + std::to_string(max_age / 1000) + " ms)";
    counters_.add("skip.stale_observation");
    skip_code_ = "stale_observation";
    return std::nullopt;
  }
  skip_reason_.clear();
  skip_code_.clear();
  Observation obs = observation_from(*state_, *task_);
  // The target this step starts from: the one a target_step model moves (below).
  const bool leading = authority_ == authority_t::STATE_ACTIVE || authority_ == authority_t::STATE_DEGRADED;
  Eigen::Isometry3d current = obs.tcp;
  if (cfg_.shadow && leader_target_)
    current = *leader_target_;
  else if (!cfg_.shadow && leading && last_target_)
    current = *last_target_;
  obs.target_rel = current.translation() - obs.tcp.translation();
  history_.push_front(obs);
  while (static_cast<int>(history_.size()) > model_.info().input_horizon) history_.pop_back();
  std::vector<const Observation*> newest_first;
  for (const auto& o : history_) newest_first.push_back(&o);
  PolicyOutput out;
  out.action =
      ensemble(model_.act_chunk(stacked_input(newest_first, model_.info().input_fields, model_.info().input_horizon)), obs.tcp);
  counters_.add("actions");
  if (cfg_.gripper_binary) out.action.gripper = out.action.gripper >= 0.5 ? 1.0 : 0.0;

  // The model's target, then the policy's own limits: lead over the TCP, speed between steps, the
  // workspace box. A target_step model moves its own last target (from the TCP when it starts
  // leading, so the grant edge never jumps); a tcp_delta or target_ahead model places the target
  // off the TCP (target_ahead: the ensemble is already relative to this TCP). The lead limit holds
  // for the two kinds whose target can run away from the TCP.
  const std::string& action = model_.info().card.action;
  Eigen::Isometry3d raw = target_from_action(out.action, action == "target_step" ? current : obs.tcp);
  const Eigen::Vector3d lead = raw.translation() - obs.tcp.translation();
  if (action != "tcp_delta" && lead.norm() > cfg_.max_target_lead_m) {
    raw.translation() = obs.tcp.translation() + lead * (cfg_.max_target_lead_m / lead.norm());
    counters_.add("limit.lead");
  }
  Eigen::Isometry3d target = raw;
  if (!leading && !cfg_.shadow) target = obs.tcp;  // not ours to move: ask for where it is
  if (last_target_) {
    const double dt = 1.0 / cfg_.rate_hz;
    Eigen::Vector3d step = target.translation() - last_target_->translation();
    const double max_step = cfg_.max_speed_m_s * dt;
    if (step.norm() > max_step) {
      step *= max_step / step.norm();
      target.translation() = last_target_->translation() + step;
      counters_.add("limit.speed");
    }
    const Eigen::AngleAxisd r(target.linear() * last_target_->linear().transpose());
    const double max_rot = cfg_.max_rotation_speed_rad_s * dt;
    if (std::abs(r.angle()) > max_rot) {
      target.linear() = Eigen::AngleAxisd(max_rot, r.axis()).toRotationMatrix() * last_target_->linear();
      counters_.add("limit.rotation_speed");
    }
  }
  Eigen::Vector3d p = target.translation();
  const Eigen::Vector3d clamped = p.cwiseMax(cfg_.workspace.min).cwiseMin(cfg_.workspace.max);
  const double saturation = (clamped - p).norm();
  if (saturation > 0) counters_.add("limit.workspace");
  target.translation() = clamped;
  last_target_ = target;

  const Micros stamp = state_->trace.utime_state;  // the observation's time is the "device" time
  out.sample = leader_sample(cfg_.device_id, seq_, stamp, now_us, target, out.action.gripper, authority_);
  const device_sample_t& s = out.sample;

  ++seq_;
  out.target = leader_target(s, now_us, target, raw, out.action.gripper, leading || cfg_.shadow, cfg_.base_frame);
  target_t& t = out.target;
  t.mapping_epoch = static_cast<int32_t>(std::max<int64_t>(grant_epoch_, 0));
  t.calibration_epoch = cfg_.calibration_epoch;
  if (saturation > 0) t.zone = target_t::ZONE_FORBIDDEN;
  t.saturated = saturation > 0;
  t.saturation_distance_m = saturation;
  return out;
}

}  // namespace tether

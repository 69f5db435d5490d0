#include "services/leader/leader_mapper.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>

namespace tether {

LeaderCalibration LeaderCalibration::load(const std::string& path) {
  Config cfg = Config::load_file(path);
  LeaderCalibration c;
  c.leader_id = cfg.get_string("leader.id", "leader0");
  c.epoch = cfg.get_int("leader.epoch", 1, 1);
  for (size_t i = 0; i < cfg.array_size("joint"); ++i) {
    const std::string k = "joint[" + std::to_string(i) + "].";
    c.joint_names.push_back(cfg.get_string(k + "name", ""));
    if (c.joint_names.back().empty()) throw ConfigError(path + ": " + k + "name is missing");
    c.offset_rad.push_back(cfg.get_double(k + "offset_rad", 0, -20, 20));
    const double s = cfg.get_double(k + "sign", 1);
    if (s != 1 && s != -1) throw ConfigError(path + ": " + k + "sign must be 1 or -1");
    c.sign.push_back(s);
  }
  if (c.joint_names.empty()) throw ConfigError(path + ": no [[joint]]");
  cfg.finish();
  return c;
}

LeaderConfig LeaderConfig::from(Config& cfg) {
  LeaderConfig c;
  c.gate_rad = cfg.get_double("leader.gate_deg", c.gate_rad * 180 / M_PI, 0.5, 90) * M_PI / 180;
  c.ramp_rad_s = cfg.get_double("leader.ramp_deg_s", c.ramp_rad_s * 180 / M_PI, 1, 360) * M_PI / 180;
  c.tracking_tolerance_rad =
      cfg.get_double("leader.tracking_tolerance_deg", c.tracking_tolerance_rad * 180 / M_PI, 0.01, 10) * M_PI / 180;
  c.max_jump_rad = cfg.get_double("leader.max_jump_deg", c.max_jump_rad * 180 / M_PI, 1, 180) * M_PI / 180;
  return c;
}

LeaderMapper::LeaderMapper(LeaderCalibration calibration, LeaderConfig config) : cal_(std::move(calibration)), cfg_(config) {
  const auto n = static_cast<Eigen::Index>(cal_.joint_names.size());
  q_follower_ = q_cmd_ = q_leader_prev_ = Eigen::VectorXd::Zero(n);
}

void LeaderMapper::on_state(const follower_state_t& s) {
  if (follower_index_.empty()) {
    follower_index_.assign(cal_.joint_names.size(), -1);
    for (size_t i = 0; i < cal_.joint_names.size(); ++i)
      for (int k = 0; k < s.num_joints; ++k)
        if (s.joint_names[static_cast<size_t>(k)] == cal_.joint_names[i]) follower_index_[i] = k;
  }
  for (size_t i = 0; i < follower_index_.size(); ++i)
    if (follower_index_[i] >= 0) q_follower_[static_cast<Eigen::Index>(i)] = s.position[static_cast<size_t>(follower_index_[i])];
  have_state_ = true;
}

void LeaderMapper::on_authority(int8_t state, int64_t grant_epoch) {
  authority_ = state;
  grant_epoch_ = grant_epoch;
}

std::optional<joint_target_t> LeaderMapper::on_device(const device_sample_t& s, Micros now) {
  if (!have_state_ || s.device_kind != device_sample_t::KIND_LEADER_ARM) return std::nullopt;
  const size_t n = cal_.joint_names.size();
  if (static_cast<size_t>(s.num_joints) != n) return std::nullopt;
  const double dt = last_us_ >= 0 ? std::clamp(to_seconds(now - last_us_), 0.0, 0.05) : 0.0;
  last_us_ = now;
  Eigen::VectorXd q(static_cast<Eigen::Index>(n));
  for (size_t i = 0; i < n; ++i) q[static_cast<Eigen::Index>(i)] = cal_.sign[i] * (s.joint_position[i] - cal_.offset_rad[i]);
  const double jump = have_prev_ ? (q - q_leader_prev_).cwiseAbs().maxCoeff() : 0.0;
  q_leader_prev_ = q;
  have_prev_ = true;
  const double gap = (q - q_follower_).cwiseAbs().maxCoeff();
  const bool moving = authority_ == authority_t::STATE_ACTIVE || authority_ == authority_t::STATE_DEGRADED;
  const bool engage = moving && (s.buttons & device_sample_t::BUTTON_CLUTCH) && s.tracking != device_sample_t::TRACKING_LOST;
  char why[160];
  if (!engage) {
    gate_ = joint_target_t::GATE_RELEASED;
    q_cmd_ = q_follower_;
  } else if (gate_ == joint_target_t::GATE_RELEASED || grant_epoch_ != gate_epoch_) {
    gate_ = joint_target_t::GATE_WAITING;  // every engagement (and every new grant) passes the gate
    gate_epoch_ = grant_epoch_;
    q_cmd_ = q_follower_;
  }
  const bool jumped = engage && jump > cfg_.max_jump_rad && gate_ != joint_target_t::GATE_WAITING;
  if (jumped) {
    std::snprintf(why, sizeof why, "a leader joint jumped %.2f rad in one sample (encoder wrap?): back to the gate", jump);
    refusal_ = why;
    gate_ = joint_target_t::GATE_WAITING;
    q_cmd_ = q_follower_;
  }
  if (gate_ == joint_target_t::GATE_WAITING) {
    q_cmd_ = q_follower_;  // the follower holds where it is
    if (gap <= cfg_.gate_rad && !jumped) {
      gate_ = joint_target_t::GATE_RAMPING;
      refusal_.clear();
    } else if (!jumped) {
      std::snprintf(why, sizeof why, "leader and follower differ by %.2f rad (gate %.2f): bring the leader into line", gap,
                    cfg_.gate_rad);
      refusal_ = why;
    }
  }
  if (gate_ == joint_target_t::GATE_RAMPING) {
    const double step = cfg_.ramp_rad_s * dt;
    for (Eigen::Index i = 0; i < q.size(); ++i) q_cmd_[i] += std::clamp(q[i] - q_cmd_[i], -step, step);
    if ((q - q_cmd_).cwiseAbs().maxCoeff() <= cfg_.tracking_tolerance_rad) gate_ = joint_target_t::GATE_TRACKING;
  } else if (gate_ == joint_target_t::GATE_TRACKING) {
    q_cmd_ = q;
  }
  if (engage) gripper_ = std::clamp(1.0 - static_cast<double>(s.trigger), 0.0, 1.0);

  joint_target_t t{};
  t.trace = s.trace;
  t.trace.device_seq = s.seq;
  t.trace.utime_mapped = now;
  t.num_joints = static_cast<int16_t>(n);
  t.joint_names = cal_.joint_names;
  t.position.assign(q_cmd_.data(), q_cmd_.data() + n);
  t.gripper_opening = gripper_;
  t.engaged = gate_ == joint_target_t::GATE_RAMPING || gate_ == joint_target_t::GATE_TRACKING;
  t.gate = gate_;
  t.max_gap_rad = gap;
  t.calibration_epoch = cal_.epoch;
  return t;
}

}  // namespace tether

#include "services/hand_sim/hand_sim_node.hpp"

#include "common/channels.hpp"

namespace tether {

HandSimNodeConfig HandSimNodeConfig::from(Config& cfg, const std::string& base_dir, const std::string& default_mjcf) {
  HandSimNodeConfig c;
  // Declared whether or not it is set, so --print-config and the README table list it.
  const std::string mjcf =
      cfg.get_string({"hand_sim.mjcf", "path", "the hand's MJCF, relative to the config file; \"\" = the shipped hand16"}, "");
  c.sim.mjcf = mjcf.empty() ? default_mjcf : resolve_path(mjcf, base_dir);
  c.sim.max_target_age_s =
      cfg.get_double({"hand_sim.max_target_age_s", "s", "a hand target older than this is not followed: the hand holds"},
                     c.sim.max_target_age_s, 0.001, 10);
  c.physics_rate_hz = cfg.get_double({"hand_sim.physics_rate_hz", "Hz", "MuJoCo steps per second"}, c.physics_rate_hz, 10, 1000);
  c.state_rate_hz = cfg.get_double({"hand_sim.state_rate_hz", "Hz", "`TETHER_HAND_STATE` rate"}, c.state_rate_hz, 1, 1000);
  return c;
}

void HandSimNode::setup(NodeContext& ctx) {
  ctx.subscribe<hand_target_t>(channel::kHandTarget, [this](const hand_target_t& t, const ReceiveInfo& i) {
    sim_->advance_to(i.now_us);
    sim_->set_target(t.joint_names, t.position, i.now_us);
    last_trace_ = t.trace;
    last_target_seq_ = t.seq;
  });
  ctx.add_timer("physics", period_from_rate_hz(cfg_.physics_rate_hz), [this](Micros now) { sim_->advance_to(now); });
  ctx.add_timer("state", period_from_rate_hz(cfg_.state_rate_hz), [this, &ctx](Micros now) {
    sim_->advance_to(now);
    follower_state_t s{};
    s.seq = seq_++;
    s.trace = last_trace_;
    s.trace.utime_state = now;
    s.robot = "hand16";
    s.joint_names = sim_->joint_names();
    s.num_joints = static_cast<int16_t>(s.joint_names.size());
    s.position = sim_->position();
    s.velocity = sim_->velocity();
    s.effort = sim_->actuator_force();
    s.tcp_pose.orientation[0] = 1;  // the palm is the hand's base: identity
    s.mode = sim_->following(now) ? follower_state_t::MODE_FOLLOWING : follower_state_t::MODE_HOLD_STALE;
    s.accepted_owner = "retarget";
    s.last_command_seq = last_target_seq_;
    if (const int n = sim_->penetrating_contacts()) ctx.counters().add("hand_sim.penetration", n);
    ctx.publish(channel::kHandState, s);
  });
}

}  // namespace tether

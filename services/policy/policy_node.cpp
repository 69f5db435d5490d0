#include "services/policy/policy_node.hpp"

#include "common/channels.hpp"
#include "common/frames.hpp"

namespace tether {

PolicyNodeOptions PolicyNodeOptions::from(Config& cfg, const std::string& base_dir) {
  PolicyNodeOptions o;
  o.checkpoint =
      cfg.get_string({"policy.checkpoint", "path", "the trained checkpoint (`tether-train`); `--checkpoint` sets it"}, "");
  if (!o.checkpoint.empty()) o.checkpoint = resolve_path(o.checkpoint, base_dir);
  o.shadow =
      cfg.get_bool({"policy.shadow", "",
                    "beside a person: its targets go to `TETHER_POLICY_SHADOW` (compared with the leader's), never to the servo"},
                   false);
  return o;
}

PolicyNode::PolicyNode(PolicyNodeOptions options, Config* overrides) : options_(std::move(options)) {
  if (options_.checkpoint.empty()) throw std::runtime_error("no checkpoint given (--checkpoint or policy.checkpoint)");
  model_ = PolicyModel::load(options_.checkpoint);
  PolicyConfig pc = PolicyConfig::from_card(model_->info().card);
  pc.shadow = options_.shadow;
  if (overrides) {
    pc.rate_hz =
        overrides->get_double({"policy.rate_hz", "Hz", "overrides the card: how often the policy acts"}, pc.rate_hz, 1, 500);
    pc.max_observation_age_s = overrides->get_double(
        {"policy.max_observation_age_s", "s", "overrides the card: an older observation makes the policy hold"},
        pc.max_observation_age_s, 0.001, 10);
    pc.max_speed_m_s =
        overrides->get_double({"policy.max_speed_m_s", "m/s", "overrides the card: TCP speed limit of the policy's targets"},
                              pc.max_speed_m_s, 0.001, 5);
    pc.max_rotation_speed_rad_s =
        overrides->get_double({"policy.max_rotation_speed_rad_s", "rad/s", "overrides the card: TCP rotation speed limit"},
                              pc.max_rotation_speed_rad_s, 0.001, 20);
    const MapperConfig m = MapperConfig::from(*overrides);
    pc.workspace = m.workspace;
    pc.base_frame = m.base_frame;
  }
  core_ = std::make_unique<PolicyCore>(*model_, pc);
}

void PolicyNode::setup(NodeContext& ctx) {
  ctx.subscribe<follower_state_t>(channel::kState, [this](const follower_state_t& s, const ReceiveInfo&) { core_->on_state(s); });
  ctx.subscribe<task_state_t>(channel::kTask, [this](const task_state_t& t, const ReceiveInfo&) { core_->on_task(t); });
  ctx.subscribe<authority_t>(channel::kAuthority, [this](const authority_t& a, const ReceiveInfo&) { core_->on_authority(a); });
  ctx.subscribe<episode_event_t>(channel::kEpisode, [this](const episode_event_t& e, const ReceiveInfo&) {
    if (e.kind == episode_event_t::KIND_RESET) core_->on_reset();
  });
  if (options_.shadow)
    ctx.subscribe<target_t>(channel::kTarget, [this](const target_t& t, const ReceiveInfo&) {
      if (t.clutch_engaged) core_->on_leader_target(to_isometry(t.tcp_target));
    });
  const Micros period = static_cast<Micros>(1e6 / core_->config().rate_hz);
  ctx.add_timer("policy", period, [this, &ctx](Micros now) {
    auto out = core_->tick(now);
    if (!out) {
      if (core_->skip_code() != last_skip_) ctx.log("no action: " + core_->skip_reason());  // once per kind
      last_skip_ = core_->skip_code();
      return;
    }
    last_skip_.clear();
    if (options_.shadow) {
      ctx.publish(channel::kPolicyShadow, out->target);
      return;
    }
    ctx.publish(channel::kDevice, out->sample);
    ctx.publish(channel::kTarget, out->target);
  });
}

Health PolicyNode::health() const {
  if (!core_->skip_reason().empty()) return {heartbeat_t::STATUS_WARN, "no action: " + core_->skip_reason()};
  return {heartbeat_t::STATUS_OK, options_.shadow ? "shadow" : "leading"};
}

}  // namespace tether

#include "services/leader/leader_node.hpp"

#include "common/channels.hpp"

namespace tether {

void LeaderNode::setup(NodeContext& ctx) {
  ctx.subscribe<follower_state_t>(channel::kState, [this](const follower_state_t& s, const ReceiveInfo&) { core_.on_state(s); });
  ctx.subscribe<authority_t>(channel::kAuthority,
                             [this](const authority_t& a, const ReceiveInfo&) { core_.on_authority(a.state, a.grant_epoch); });
  ctx.subscribe<device_sample_t>(channel::kDevice, [this, &ctx](const device_sample_t& s, const ReceiveInfo& i) {
    if (s.device_kind != device_sample_t::KIND_LEADER_ARM) return;
    auto t = core_.on_device(s, i.now_us);
    if (!t) {
      ctx.counters().add("leader.unusable_sample");
      return;
    }
    t->seq = seq_++;
    ctx.publish(channel::kJointTarget, *t);
    if (t->gate != last_gate_) {
      static const char* names[] = {"released", "waiting at the start gate", "ramping in", "tracking"};
      ctx.log(std::string("gate: ") + names[t->gate] + (core_.last_refusal().empty() ? "" : " (" + core_.last_refusal() + ")"));
      last_gate_ = t->gate;
    }
  });
}

}  // namespace tether

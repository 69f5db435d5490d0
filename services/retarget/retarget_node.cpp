#include "services/retarget/retarget_node.hpp"

#include <chrono>

#include "common/channels.hpp"

namespace tether {

RetargetNode::RetargetNode(RetargetNodeConfig config) : hand_(std::make_unique<HandModel>(HandModel::load(config.hand))) {
  std::optional<GloveCalibration> glove;
  if (!config.glove_calibration.empty()) glove = GloveCalibration::load(config.glove_calibration);
  core_ = std::make_unique<RetargetCore>(*hand_, std::move(config), std::move(glove));
}

Health RetargetNode::health() const {
  Health h;
  if (last_hold_ == hand_target_t::HOLD_STALE || last_hold_ == hand_target_t::HOLD_LOST) {
    h.status = heartbeat_t::STATUS_WARN;
    h.text = last_hold_ == hand_target_t::HOLD_STALE ? "holding: no hand input" : "holding: hand not tracked";
  }
  return h;
}

void RetargetNode::publish(NodeContext& ctx, hand_target_t& t) {
  t.seq = seq_++;
  ctx.publish(channel::kHandTarget, t);
  if (t.hold != last_hold_ || t.fingers_held != last_fingers_) {
    static const char* names[] = {"tracking", "holding occluded fingers", "holding: no hand input (stale)",
                                  "holding: hand not tracked", "holding: no motion authority"};
    std::string line = std::string(names[t.hold]);
    if (t.hold == hand_target_t::HOLD_FINGERS) {
      line += " (";
      for (size_t f = 0; f < core_->hand().fingers().size(); ++f)
        if (t.fingers_held >> f & 1) line += (line.back() == '(' ? "" : " ") + core_->hand().fingers()[f].name;
      line += ")";
    }
    ctx.log(line);
    last_hold_ = t.hold;
    last_fingers_ = t.fingers_held;
  }
}

void RetargetNode::setup(NodeContext& ctx) {
  ctx.subscribe<authority_t>(channel::kAuthority,
                             [this](const authority_t& a, const ReceiveInfo& i) { core_->on_authority(a.state, i.now_us); });
  ctx.subscribe<hand_sample_t>(channel::kHand, [this, &ctx](const hand_sample_t& s, const ReceiveInfo& i) {
    std::string reason;
    // The solve's wall time is a measurement for the log, never an input to a decision.
    const auto t0 = std::chrono::steady_clock::now();
    hand_target_t t = core_->on_hand(s, i.now_us, &reason);
    t.solve_time_us = static_cast<int32_t>(
        std::chrono::duration_cast<std::chrono::microseconds>(std::chrono::steady_clock::now() - t0).count());
    if (!reason.empty()) {
      ctx.counters().add("retarget.unusable_sample");
      ctx.log("unusable hand sample: " + reason);
    }
    if (t.evaluations > 0) ctx.counters().add("retarget.solved");
    if (t.hold != hand_target_t::HOLD_NONE)
      ctx.counters().add(std::string("retarget.hold.") + (t.hold == hand_target_t::HOLD_FINGERS ? "fingers"
                                                          : t.hold == hand_target_t::HOLD_LOST  ? "lost"
                                                                                                : "authority"));
    publish(ctx, t);
  });
  ctx.add_timer("stale", period_from_rate_hz(core_->config().stale_publish_rate_hz), [this, &ctx](Micros now) {
    if (auto t = core_->on_tick(now)) {
      ctx.counters().add("retarget.hold.stale");
      publish(ctx, *t);
    }
  });
}

}  // namespace tether

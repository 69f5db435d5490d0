#include "services/device_evdev/evdev_node.hpp"

#include "common/channels.hpp"

namespace tether {

EvdevNode::EvdevNode(DeviceMap map, std::unique_ptr<EventSource> source) : core_(std::move(map)), source_(std::move(source)) {
  source_->describe(core_);
}

Health EvdevNode::health() const {
  if (last_lost_.empty()) return {};
  return {heartbeat_t::STATUS_WARN, last_lost_};
}

void EvdevNode::setup(NodeContext& ctx) {
  ctx.add_timer("device", period_from_rate_hz(core_.map().rate_hz), [this, &ctx](Micros now) {
    for (const auto& e : source_->poll(now)) core_.on_event(e, now);
    const device_sample_t s = core_.sample(now, source_->state(), source_->reason());
    for (auto& e : core_.take_events()) ctx.publish(channel::kOperator, e);
    ctx.publish(channel::kDevice, s);
    if (core_.lost_reason() != last_lost_) {  // one line per change, not per sample
      last_lost_ = core_.lost_reason();
      if (!last_lost_.empty()) {
        ctx.counters().add("tracking_lost");
        ctx.log("tracking LOST: " + last_lost_);
      } else {
        ctx.log("tracking OK again");
      }
    }
  });
}

}  // namespace tether

#pragma once
// tether-device-evdev on the bus: polls its event source at the map's rate and publishes one
// TETHER_DEVICE rate-device sample per tick (twist, buttons, trigger, tracking), and the button
// actions that are events (ACK, stop, recenter, episode keys) on TETHER_OPERATOR.
#include <memory>

#include "common/node.hpp"
#include "services/device_evdev/event_source.hpp"

namespace tether {

class EvdevNode final : public Node {
 public:
  EvdevNode(DeviceMap map, std::unique_ptr<EventSource> source);
  std::string service_name() const override { return "device-evdev"; }
  void setup(NodeContext& ctx) override;
  Health health() const override;
  const EvdevCore& core() const { return core_; }

 private:
  EvdevCore core_;
  std::unique_ptr<EventSource> source_;
  std::string last_lost_;
};

}  // namespace tether

#pragma once
// tether-mapper on the bus: TETHER_DEVICE, TETHER_STATE (measured TCP), TETHER_AUTHORITY and
// TETHER_CALIBRATION in; one TETHER_TARGET per device sample out.
#include "common/node.hpp"
#include "services/mapper/mapper.hpp"

namespace tether {

class MapperNode final : public Node {
 public:
  explicit MapperNode(MapperConfig cfg) : core_(std::move(cfg)) {}
  std::string service_name() const override { return "mapper"; }
  void setup(NodeContext& ctx) override;

 private:
  Mapper core_;
  int64_t seq_ = 0, calibration_epoch_ = -1;
};

}  // namespace tether

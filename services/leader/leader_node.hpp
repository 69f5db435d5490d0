#pragma once
// tether-leader on the bus: TETHER_DEVICE (a leader arm's joint readings), TETHER_STATE and
// TETHER_AUTHORITY in; one TETHER_JOINT_TARGET per leader sample out. The gate's refusals are
// logged once per change, with the gap.
#include "common/node.hpp"
#include "services/leader/leader_mapper.hpp"

namespace tether {

class LeaderNode final : public Node {
 public:
  LeaderNode(LeaderCalibration calibration, LeaderConfig config) : core_(std::move(calibration), config) {}
  std::string service_name() const override { return "leader"; }
  void setup(NodeContext& ctx) override;
  const LeaderMapper& core() const { return core_; }

 private:
  LeaderMapper core_;
  int64_t seq_ = 0;
  int8_t last_gate_ = -1;
};

}  // namespace tether

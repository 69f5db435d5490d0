#pragma once
// tether-retarget on the bus: TETHER_HAND (a tracked human hand) and TETHER_AUTHORITY in; one
// TETHER_HAND_TARGET per hand sample out, and a stale hold at stale_publish_rate_hz while the
// input is quiet. Holds and their reasons are logged once per change.
#include <memory>

#include "common/node.hpp"
#include "services/retarget/retarget_core.hpp"

namespace tether {

class RetargetNode final : public Node {
 public:
  // Loads the hand and the glove calibration named in the config (throws with the reason).
  explicit RetargetNode(RetargetNodeConfig config);
  std::string service_name() const override { return "retarget"; }
  void setup(NodeContext& ctx) override;
  Health health() const override;
  const RetargetCore& core() const { return *core_; }
  int64_t published() const { return seq_; }

 private:
  void publish(NodeContext& ctx, hand_target_t& t);
  std::unique_ptr<HandModel> hand_;
  std::unique_ptr<RetargetCore> core_;
  int64_t seq_ = 0;
  int8_t last_hold_ = -1;
  int16_t last_fingers_ = -1;
};

}  // namespace tether

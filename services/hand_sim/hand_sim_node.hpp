#pragma once
// tether-hand-sim on the bus: TETHER_HAND_TARGET in, the simulated hand's measured joints out on
// TETHER_HAND_STATE (follower_state_t: mode FOLLOWING while the target is fresh, HOLD_STALE
// after). Hand-to-hand penetrations MuJoCo finds are counted (hand_sim.penetration).
#include <memory>

#include "common/config.hpp"
#include "common/node.hpp"
#include "sim/hand/hand_sim.hpp"

namespace tether {

struct HandSimNodeConfig {
  HandSimConfig sim;
  double physics_rate_hz = 500;  // [Hz] how often the physics is advanced (1 ms steps)
  double state_rate_hz = 100;    // [Hz] TETHER_HAND_STATE
  // [hand_sim] keys; mjcf relative to base_dir (default: the shipped hand16.xml).
  static HandSimNodeConfig from(Config& cfg, const std::string& base_dir, const std::string& default_mjcf);
};

class HandSimNode final : public Node {
 public:
  explicit HandSimNode(HandSimNodeConfig config) : cfg_(std::move(config)), sim_(std::make_unique<HandSim>(cfg_.sim)) {}
  std::string service_name() const override { return "hand-sim"; }
  void setup(NodeContext& ctx) override;
  const HandSim& sim() const { return *sim_; }

 private:
  HandSimNodeConfig cfg_;
  std::unique_ptr<HandSim> sim_;
  trace_t last_trace_{};
  int64_t seq_ = 0, last_target_seq_ = -1;
};

}  // namespace tether

#pragma once
// tether-policy on the bus: TETHER_STATE, TETHER_TASK, TETHER_AUTHORITY and TETHER_EPISODE in;
// at the card's control rate TETHER_DEVICE (device "policy") and TETHER_TARGET out, or only
// TETHER_POLICY_SHADOW in shadow mode. No mapper runs beside it: the policy is the leader.
#include <memory>

#include "common/config.hpp"
#include "common/node.hpp"
#include "services/policy/policy.hpp"

namespace tether {

struct PolicyNodeOptions {
  std::string checkpoint;  // a checkpoint folder (or its checkpoint.json)
  bool shadow = false;
  // [policy] keys override the card: rate_hz, max_observation_age_s, max_speed_m_s,
  // max_rotation_speed_rad_s, shadow; [mapper.workspace_*] is shared with the mapper.
  static PolicyNodeOptions from(Config& cfg, const std::string& base_dir);
};

class PolicyNode final : public Node {
 public:
  // Loads the checkpoint: throws std::runtime_error with the reason.
  explicit PolicyNode(PolicyNodeOptions options, Config* overrides = nullptr);
  std::string service_name() const override { return "policy"; }
  void setup(NodeContext& ctx) override;
  Health health() const override;
  const PolicyCore& core() const { return *core_; }
  const PolicyModel& model() const { return *model_; }

 private:
  PolicyNodeOptions options_;
  std::unique_ptr<PolicyModel> model_;
  std::unique_ptr<PolicyCore> core_;
  std::string last_skip_;
};

}  // namespace tether

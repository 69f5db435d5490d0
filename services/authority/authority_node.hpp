#pragma once
// tether-authority on the bus: TETHER_DEVICE (and its rejects), TETHER_OPERATOR, TETHER_HEARTBEAT,
// TETHER_EPISODE in; TETHER_AUTHORITY on every device sample (its verdict on it) and at its rate
// when none arrives, TETHER_LEASE at its rate, both at once on a transition, and every
// transition on TETHER_WATCHDOG out.
#include <map>
#include <string>

#include "common/node.hpp"
#include "services/authority/authority.hpp"

namespace tether {

class AuthorityNode final : public Node {
 public:
  explicit AuthorityNode(AuthorityConfig cfg) : cfg_(std::move(cfg)), core_(cfg_, 0) {}
  std::string service_name() const override { return "authority"; }
  void setup(NodeContext& ctx) override;
  Health health() const override;
  const AuthorityMonitor& core() const { return core_; }

 private:
  bool publish_transitions(NodeContext& ctx);            // true when there was one (and the state went out)
  void publish_authority(NodeContext& ctx, Micros now);  // TETHER_AUTHORITY
  void publish_state(NodeContext& ctx, Micros now);      // TETHER_AUTHORITY and TETHER_LEASE
  void publish_lease(NodeContext& ctx, Micros now);
  // The sample with its acquire stamp on this host's clock, or nullptr (the core told why) when
  // its host's clock is not measured or has stepped.
  const device_sample_t* on_local_clock(NodeContext& ctx, const device_sample_t& s, const ReceiveInfo& i);
  AuthorityConfig cfg_;
  AuthorityMonitor core_;
  int64_t seq_ = 0, event_seq_ = 0, lease_seq_ = 0;
  std::string last_holder_;
  NodeContext::TimerId authority_timer_ = 0;
  device_sample_t local_sample_;                     // a remote host's sample, its stamps made ours
  std::map<std::string, int64_t> clock_steps_seen_;  // per remote host
  operator_event_t local_event_{};                   // an operator event from another host, its stamp on this host's clock
};

}  // namespace tether

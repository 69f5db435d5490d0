#pragma once
#include <cstdio>
#include <optional>
#include <string>

#include "common/node.hpp"
#include "services/clock/clock_service.hpp"

namespace tether {

// tether-clock on the bus. Reference: requests on TETHER_CLOCK_EXCHANGE at exchange_rate_hz,
// replies into the estimators, TETHER_CLOCK per remote host at publish_rate_hz. Responder: a
// reply to every request, t2 at dispatch and t3 just before it goes.
class ClockNode final : public Node {
 public:
  // record_path: every published estimate as one JSON line (benchmarks, commissioning), or "".
  // kernel_stamps (real time only): t2 and t4 are when the kernel received the datagram
  // (SO_TIMESTAMP, the bus's receive stamp), not when the node got to it, so neither host's
  // wake-up, seal check and decode sits in the bounds. Lockstep keeps it off (determinism).
  explicit ClockNode(ClockServiceConfig config, std::string record_path = "", bool kernel_stamps = false)
      : cfg_(std::move(config)), record_path_(std::move(record_path)), kernel_stamps_(kernel_stamps) {}
  ~ClockNode() override {
    if (record_) std::fclose(record_);
  }
  ClockNode(const ClockNode&) = delete;
  ClockNode& operator=(const ClockNode&) = delete;
  std::string service_name() const override { return "clock"; }
  void setup(NodeContext& ctx) override;
  Health health() const override { return health_; }

 private:
  void publish_estimates(NodeContext& ctx, Micros now);  // TETHER_CLOCK, one message per remote host
  // When the message arrived, on the node's clock (see kernel_stamps).
  Micros arrival_us(const NodeContext& ctx, const ReceiveInfo& i) const;
  ClockServiceConfig cfg_;
  std::string record_path_;
  bool kernel_stamps_;
  std::FILE* record_ = nullptr;
  std::optional<ClockReference> reference_;
  std::string host_;
  int64_t seq_ = 0, offset_seq_ = 0;
  Health health_;
};

}  // namespace tether

#pragma once
// Lockstep's bus (common/transport/bus.hpp): every node of the process on one queue, no system
// call. LCM's memq:// provider did the same through a pipe (a write per publish, a select and a
// read per delivery) and a malloc'd copy per message; here publish copies into a reused buffer and
// handle_ready hands the queue's messages to the subscribers in publish order (FIFO over all
// publishers, handlers in subscription order: what memq did, so streams are byte-identical).
#include <deque>
#include <mutex>

#include "common/transport/bus.hpp"
#include "common/transport/subscription_table.hpp"

namespace tether {

class InProcessBus final : public Bus {
 public:
  InProcessBus() = default;
  int publish(const std::string& channel, const void* data, unsigned size) override;
  void unsubscribe(BusSubscription* s) override { subs_.remove(s); }
  int fileno() override { return -1; }  // nothing to wait for: the owner drains
  int handle_ready(int max_messages) override;
  void filter_channels(const std::optional<std::vector<std::string>>&, std::string* why) override {
    if (why) *why = "no kernel channel filter (in-process bus)";
  }
  size_t queued() const;

 protected:
  BusSubscription* add_subscription(const std::string& channel, Handler fn, int) override {
    return subs_.add(channel, std::move(fn));
  }

 private:
  struct Message {
    std::string channel;
    std::vector<uint8_t> data;
    int64_t recv_utime = 0;
  };
  SubscriptionTable subs_;
  mutable std::mutex mutex_;    // publish is allowed from any thread
  std::deque<Message> queue_;   // published, not yet delivered
  std::vector<Message> spare_;  // delivered messages whose buffers are reused
};

}  // namespace tether

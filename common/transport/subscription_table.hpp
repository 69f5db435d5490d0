#pragma once
// Who hears a channel, for the transports that dispatch themselves (UdpmBus, InProcessBus): exact
// names and LCM regular expressions (anchored at both ends, as LCM's), handlers called in the
// order they subscribed (LCM's order, so lockstep streams stay byte-identical), the receivers of a
// channel cached until the next (un)subscribe, and an unsubscribe from inside a handler safe.
#include <memory>
#include <regex>
#include <string>
#include <unordered_map>
#include <vector>

#include "common/transport/bus.hpp"

namespace tether {

class SubscriptionTable {
 public:
  SubscriptionTable();
  ~SubscriptionTable();
  // Throws std::runtime_error for a pattern that is not a regular expression.
  BusSubscription* add(const std::string& channel, Bus::Handler fn);
  void remove(BusSubscription* s);
  // Calls every handler of channel; returns false when there is none.
  bool dispatch(const std::string& channel, const lcm::ReceiveBuffer& rbuf);
  bool empty() const { return subs_.empty(); }

 private:
  struct Sub;
  const std::vector<Sub*>& receivers_of(const std::string& channel);
  void reap();
  std::vector<std::unique_ptr<Sub>> subs_;
  std::unordered_map<std::string, std::vector<Sub*>> by_channel_;  // cleared on every (un)subscribe
  std::vector<Sub*> receivers_;                                    // of the message being dispatched
  int dispatching_ = 0;                                            // > 0 inside handlers
  bool reap_pending_ = false;
};

}  // namespace tether

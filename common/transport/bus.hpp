#pragma once
// The transport a node talks through (docs/design.md §3), apart from what it says: publish bytes on
// a channel, subscribe to a channel (or an LCM regex) and be handed each message's bytes. The wire
// is LCM's in every case, so lcm-spy, lcm-logger and any LCM program read and write the same bus.
//   - UdpmBus (common/transport/udpm_bus.hpp): UDP multicast in LCM's packet format, received on
//     the caller's thread (real-time processes: no receive thread, one wake-up per message).
//   - LcmBus (common/transport/lcm_bus.hpp): an lcm::LCM instance for any LCM URL (memq://, file://,
//     udpm:// through LCM's own receive thread).
// The node runtime (common/node.hpp) and raw subscribers (the logger, the fault relay) use only
// this interface; which transport carries it is the runtime's choice.
#include <lcm/lcm-cpp.hpp>

#include <functional>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

#include "common/bus_filter.hpp"

namespace tether {

// Owned by the bus that returned it; valid until unsubscribe or the bus's destruction.
class BusSubscription {
 public:
  virtual ~BusSubscription() = default;
};

class Bus {
 public:
  // rbuf->data, rbuf->data_size: the message as published; rbuf->recv_utime: receive wall clock
  // (the kernel's stamp on udpm); never a latency stamp.
  using Handler = std::function<void(const lcm::ReceiveBuffer* rbuf, const std::string& channel)>;

  virtual ~Bus() = default;

  // 0 when the message left (the size on a short send, -1 on an error). Safe from any thread.
  virtual int publish(const std::string& channel, const void* data, unsigned size) = 0;

  // channel is an exact name or an LCM regular expression (matched against the whole name).
  // queue_capacity bounds the messages a transport may hold for this subscription between two
  // handle calls (LCM's subscription queue); a transport that delivers straight from the kernel
  // has none (the socket's receive buffer is the queue).
  BusSubscription* subscribe(const std::string& channel, Handler fn, int queue_capacity = 0) {
    return add_subscription(channel, std::move(fn), queue_capacity);
  }
  // The member-function form, as lcm::LCM::subscribe.
  template <class C>
  BusSubscription* subscribe(const std::string& channel, void (C::*method)(const lcm::ReceiveBuffer*, const std::string&), C* obj,
                             int queue_capacity = 0) {
    return add_subscription(
        channel, [obj, method](const lcm::ReceiveBuffer* r, const std::string& c) { (obj->*method)(r, c); }, queue_capacity);
  }
  // Latest-value delivery, for state a node only samples when it acts (ZeroMQ's CONFLATE, a ROS
  // queue of one): messages on channel (an exact name) never wake the node by themselves. At each
  // handle_latest() (the runtime calls it before every timer and every delivery) fn gets the
  // newest message that arrived since the last call; if fn refuses it (returns false: a forgery, a
  // message that did not decode) the one before it, until one is taken, so a flood of forgeries
  // cannot hide the genuine state. A transport that cannot hold messages back (lockstep's
  // in-process bus, LCM's) delivers every message as it comes: fn must only store what it gets.
  // Throws std::invalid_argument for an LCM pattern.
  using LatestHandler = std::function<bool(const lcm::ReceiveBuffer* rbuf, const std::string& channel)>;
  BusSubscription* subscribe_latest(const std::string& channel, LatestHandler fn) {
    if (is_channel_pattern(channel))
      throw std::invalid_argument("a latest-value subscription names one channel, not a pattern: '" + channel + "'");
    return add_latest_subscription(channel, std::move(fn));
  }
  // Hands the latest-value subscriptions the newest message each, without blocking; returns how
  // many were taken (< 0 on an error of the transport). Nothing to do on transports without them.
  virtual int handle_latest() { return 0; }

  // Safe from inside a handler (also the handler's own subscription).
  virtual void unsubscribe(BusSubscription* s) = 0;

  // A descriptor that becomes readable when handle_ready has work; -1 while there is nothing to
  // receive (no subscription yet).
  virtual int fileno() = 0;
  // Delivers what has arrived, without blocking: at most max_messages. Returns how many messages
  // were handed to handlers (0: nothing was ready), < 0 on an error of the transport.
  virtual int handle_ready(int max_messages) = 0;

  // The kernel's channel filter (common/bus_filter.hpp) on this bus's receive socket(s): only the
  // exact channels given, or everything (nullopt). *why gets one line for the log.
  virtual void filter_channels(const std::optional<std::vector<std::string>>& channels, std::string* why) = 0;

  // Datagrams the transport itself dropped, by reason (not LCM, a bad header, a message whose
  // fragments never completed), cumulative: the runtime shows them as bus.dropped.<reason>.
  virtual std::vector<std::pair<const char*, int64_t>> drops() const { return {}; }
  virtual int64_t drops_total() const { return 0; }  // cheap: the runtime asks after every wake-up

 protected:
  virtual BusSubscription* add_subscription(const std::string& channel, Handler fn, int queue_capacity) = 0;
  // Transports that deliver every message: a latest-value subscription is an ordinary one.
  virtual BusSubscription* add_latest_subscription(const std::string& channel, LatestHandler fn) {
    return add_subscription(
        channel, [fn = std::move(fn)](const lcm::ReceiveBuffer* r, const std::string& c) { fn(r, c); }, 0);
  }
};

}  // namespace tether

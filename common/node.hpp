#pragma once
// The node runtime (docs/design.md §3). A Node binds a pure core to the bus: in setup() it subscribes
// (decode-and-validate included) and adds periodic timers; the runtime owns the LCM instance,
// the clock and the schedule. The same node runs
//   - in real time: one process, UDP multicast (common/transport/udpm_bus.hpp), SystemClock
//     (run_realtime), or
//   - in lockstep: many nodes in one process on one in-process bus, ManualClock (Lockstep).
// Nodes never read a clock themselves and never sleep.
#include <lcm/lcm-cpp.hpp>

#include <cstdint>
#include <cstdio>
#include <exception>
#include <functional>
#include <stdexcept>
#include <memory>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "common/channels.hpp"
#include "common/clock.hpp"
#include "common/counters.hpp"
#include "common/decode.hpp"
#include "common/host_clocks.hpp"
#include "common/seal.hpp"
#include "common/transport/bus.hpp"

namespace tether {

// Capacity for subscription queues (LCM's default of 30 silently drops under load).
inline constexpr int kDefaultQueueCapacity = 1000;
inline constexpr Micros kDefaultHeartbeatPeriod_us = 200'000;  // 5 Hz (channel table)

// A handler or timer of a node threw: the runtime stopped it (after on_shutdown). Tools map it to
// a different exit code from a bad config.
struct NodeFailure : std::runtime_error {
  using std::runtime_error::runtime_error;
};

struct ReceiveInfo {
  const std::string& channel;
  Micros now_us;                 // runtime clock at dispatch
  int64_t lcm_recv_utime;        // LCM's receive stamp (wall clock): never use it for latency
  size_t bytes;                  // on the wire (the envelope included)
  std::string_view sender = {};  // the sealing instance; empty on an unsealed channel
};

struct Health {
  int8_t status = heartbeat_t::STATUS_OK;
  std::string text = "ok";
};

class NodeContext;

class Node {
 public:
  virtual ~Node() = default;
  virtual std::string service_name() const = 0;
  // Subscribe and add timers here. Called once, before the first tick.
  virtual void setup(NodeContext& ctx) = 0;
  // Last words before the runtime stops (e.g. command HOLD). May publish.
  virtual void on_shutdown(NodeContext& /*ctx*/) {}
  // Reported in every heartbeat.
  virtual Health health() const { return {}; }
  // SIGINT or SIGTERM under run_realtime. false (the default): the runtime stops now, through
  // on_shutdown. true: the node stops in its own order and calls ctx.request_stop when it is done
  // (the supervisor stops its children first); a later signal is offered again.
  virtual bool on_stop_signal(NodeContext& /*ctx*/, int /*sig*/) { return false; }
};

struct Timer {
  std::string name;
  Micros period_us;
  Micros next_us;
  std::function<void(Micros now_us)> fire;
};

struct NodeOptions {
  Micros heartbeat_period_us = kDefaultHeartbeatPeriod_us;  // 0 = no heartbeat
  bool log_rejects = true;                                  // one stderr line per new reason
  // The bus keyring (common/seal.hpp). Without one the node can neither publish nor subscribe
  // to a sealed channel (subscribe throws at setup; publish throws). A file-backed keyring is
  // re-read once a second (rotation without a restart).
  std::shared_ptr<Keyring> keys;
  int64_t seal_epoch = 1;  // the sender's boot epoch (run_realtime: wall clock)
  // Lockstep tests only (run_realtime forces it on): false treats every channel as unsealed, the
  // bus as it was before sealing, to show what the forgery drills catch without it.
  bool sealing = true;
  Micros seal_max_age_us = kSealMaxAge_us;  // freshness bound on a sealed message's stamp
};

class NodeContext {
 public:
  NodeContext(Bus& bus, const Clock& clock, std::string service, std::string instance, int32_t pid, NodeOptions options = {});
  NodeContext(const NodeContext&) = delete;
  NodeContext& operator=(const NodeContext&) = delete;
  ~NodeContext();

  Micros now_us() const { return clock_.now_us(); }
  const std::string& service() const { return service_; }
  const std::string& instance() const { return instance_; }
  Counters& counters() { return counters_; }
  const Counters& counters() const { return counters_; }

  // Calls fn(now) at start + phase + k * period. Timers fire in order of deadline; ties in the
  // order they were added. period must be positive. The id is for restart_timer.
  using TimerId = size_t;
  TimerId add_timer(std::string name, Micros period_us, std::function<void(Micros)> fn, Micros phase_us = 0);
  // Moves a timer's next deadline to now + its period: an event-driven stage that has just done
  // the timer's work on an event (the servo commanding on a new target, the follower publishing
  // its state after a command) keeps the timer only as the floor for when events stop. Call from
  // a message handler, not from the timer's own callback (the runtime adds the period after it).
  // delay_us > 0 sets the next deadline that far ahead instead of one period (a floor that must
  // not fire just before an event that is merely a little late).
  void restart_timer(TimerId id, Micros delay_us = 0);

  // Subscribes to an exact channel name (or an LCM regex). fn only ever sees messages that
  // decoded and validated; everything else is counted as rx.<channel>.<reason>. A payload over
  // the channel table's max_bytes is refused undecoded (too_large), and the queue holds at most
  // kMaxQueueBytes of such payloads.
  // fn runs on the runtime's thread, inside LCM's dispatch. If it throws, the exception never
  // unwinds through LCM's C frames: it is counted (rx.<channel>.handler_error) and held, and the
  // runtime rethrows it once dispatch has returned (take_pending_error).
  template <class Msg>
  void subscribe(const std::string& channel, std::function<void(const Msg&, const ReceiveInfo&)> fn,
                 int queue_capacity = kDefaultQueueCapacity);
  // The latest value of an exact channel, for state this node only samples when it acts
  // (Bus::subscribe_latest): live, the channel never wakes the node; before each of its timers and
  // deliveries fn gets the newest message that arrived (the newest that opens and decodes: a
  // forgery does not hide the state behind it). Rejects are counted as for subscribe. In lockstep
  // fn gets every message in order, so fn must only store what it is given.
  template <class Msg>
  void subscribe_latest(const std::string& channel, std::function<void(const Msg&, const ReceiveInfo&)> fn);

  // Called (after counting) for every message that failed decode or validation, with the channel
  // and the reason: for nodes that must act on bad input (the authority revokes on a NaN pose).
  void on_reject(std::function<void(const std::string& channel, const Reason& reason)> fn) { reject_hook_ = std::move(fn); }

  // Publishes and counts tx.<channel>; a sealed channel's message goes out in its envelope.
  // Throws on a message that cannot be encoded, or on a sealed channel without a bus key.
  template <class Msg>
  void publish(const std::string& channel, const Msg& msg) {
    encode_into(msg, tx_buffer_);
    publish_raw(channel, tx_buffer_.data(), tx_buffer_.size());
  }
  // An encoded inner message: sealed when the channel is.
  void publish_raw(const std::string& channel, const void* data, size_t size);
  // Bytes exactly as given, never sealed: what a forger without the key can send (the fault
  // tool's drills), or recorded wire traffic replayed as it was.
  void publish_wire(const std::string& channel, const void* data, size_t size);

  // For raw subscribers (the logger, the fault relay): checks a received message as a typed
  // subscription would (the seal on a sealed channel) and points payload at the inner message.
  // Does not count; the caller decides. nullopt when the message may be used.
  Check open(const std::string& channel, const void* data, size_t size, const uint8_t*& payload, size_t& payload_size,
             std::string_view* sender = nullptr);

  // The clocks of the other hosts, as TETHER_CLOCK describes them (common/host_clocks.hpp). Every
  // node with a bus key follows that channel from start(), and its seal holds a sender on another
  // host to the freshness bound through it.
  const HostClocks& clocks() const { return clocks_; }
  // A stamp a message carries, taken on the sending instance's host (info.sender), on this host's
  // clock; nullopt (and *why) when that host's clock is not measured. Exact on one host.
  std::optional<LocalStamp> to_local(Micros stamp_us, const ReceiveInfo& info, std::string* why = nullptr) const {
    return clocks_.to_local(stamp_us, host_of_instance(info.sender), info.now_us, why);
  }
  // For a node that opens every channel itself (the logger's raw subscription): it hands the
  // TETHER_CLOCK messages it opened here, and the context does not subscribe to them as well
  // (a second open of one message would be refused as a replay). Call in setup().
  void feed_clocks_from_raw() { clocks_from_raw_ = true; }
  // An opened TETHER_CLOCK payload (feed_clocks_from_raw); refused ones are counted.
  void on_clock_payload(const uint8_t* payload, size_t size);
  // The message came from an instance on another host (its stamps need to_local / localize).
  bool from_other_host(const ReceiveInfo& info) const {
    const std::string_view host = host_of_instance(info.sender);
    return !host.empty() && host != clocks_.own_host();
  }
  bool localize(trace_t& trace, const ReceiveInfo& info, std::string* why = nullptr) const {
    return clocks_.localize(trace, host_of_instance(info.sender), info.now_us, why);
  }

  // Ask the runtime to stop after the current callback, with an exit code and a reason.
  void request_stop(int exit_code, std::string reason);
  bool stop_requested() const { return stop_requested_; }
  int exit_code() const { return exit_code_; }
  const std::string& stop_reason() const { return stop_reason_; }

  // One line on stderr, prefixed with the service name.
  void log(const std::string& line) const;

  // Runtime side.
  // Holds the first exception a handler or timer threw; the runtime takes and rethrows it.
  void hold_error(std::exception_ptr e) {
    if (!pending_error_) pending_error_ = std::move(e);
  }
  std::exception_ptr take_pending_error() { return std::exchange(pending_error_, nullptr); }
  bool has_pending_error() const { return static_cast<bool>(pending_error_); }
  // Lockstep's SIGSTOP: messages for a suspended node are dropped (counted rx.<channel>.suspended).
  void set_suspended(bool s) { suspended_ = s; }
  bool suspended() const { return suspended_; }
  std::vector<Timer>& timers() { return timers_; }
  void start(Micros start_us, Node& node);  // sets the first deadlines, adds the heartbeat
  void publish_heartbeat(Micros now_us, int8_t status, const std::string& text);
  // The raw bus (the logger, the fault relay, camera frames): bytes as they are on the wire, no
  // seal opened, nothing counted. Taking it means this process may read any channel, so the
  // kernel's channel filter comes off (common/bus_filter.hpp).
  Bus& bus() {
    if (!raw_bus_) {
      raw_bus_ = true;
      if (subscriptions_changed_) subscriptions_changed_();
    }
    return bus_;
  }
  // The channels the typed subscriptions name, or nullopt once bus() was taken.
  std::optional<std::vector<std::string>> subscribed_channels() const {
    if (raw_bus_) return std::nullopt;
    return subscribed_;
  }
  // Called after every change of subscribed_channels() (run_realtime re-applies the filter).
  void on_subscriptions_changed(std::function<void()> fn) { subscriptions_changed_ = std::move(fn); }

 private:
  struct RawHandler {
    virtual ~RawHandler() = default;
    // true when the message reached the node's handler (or a suspended node swallowed it).
    virtual bool handle(const lcm::ReceiveBuffer* rbuf, const std::string& channel) = 0;
  };
  template <class Msg>
  struct TypedHandler;
  // A typed handler for channel, owned by the context (its key checked first).
  template <class Msg>
  RawHandler* add_handler(const std::string& channel, std::function<void(const Msg&, const ReceiveInfo&)> fn);
  void remember(const std::string& channel, BusSubscription* s);

 public:
  // Counts rx.<channel>.<reason.code>, logs the first and every power of ten, calls on_reject.
  void count_reject(const std::string& channel, const Reason& reason);

 private:
  Bus& bus_;
  const Clock& clock_;
  std::string service_, instance_;
  int32_t pid_;
  NodeOptions options_;
  Counters counters_;
  std::vector<Timer> timers_;
  std::vector<std::unique_ptr<RawHandler>> handlers_;
  std::vector<BusSubscription*> subscriptions_;
  std::vector<std::string> subscribed_;
  bool raw_bus_ = false;
  std::function<void()> subscriptions_changed_;
  std::function<void(const std::string&, const Reason&)> reject_hook_;
  std::vector<uint8_t> tx_buffer_;
  HostClocks clocks_;
  bool clocks_from_raw_ = false;
  BusSeal seal_;
  std::string tx_key_;  // reused for "tx.<channel>": no allocation per publish
  int64_t heartbeat_seq_ = 0;
  const Node* node_ = nullptr;
  std::exception_ptr pending_error_;
  bool stop_requested_ = false, suspended_ = false;
  int exit_code_ = 0;
  std::string stop_reason_;
};

template <class Msg>
struct NodeContext::TypedHandler final : NodeContext::RawHandler {
  NodeContext* ctx;
  std::function<void(const Msg&, const ReceiveInfo&)> fn;
  Msg msg;  // reused: no allocation per message once arrays have grown
  std::string ok_key;
  size_t max_bytes = 0;  // the channel table's bound
  bool handle(const lcm::ReceiveBuffer* rbuf, const std::string& channel) override {
    if (ctx->suspended_) {
      ctx->counters_.add("rx." + channel + ".suspended");
      return true;
    }
    if (rbuf->data_size > max_bytes) {  // refused before the decoder sees it
      ctx->count_reject(channel, Reason{"too_large", std::to_string(rbuf->data_size) + " bytes is over the channel's " +
                                                         std::to_string(max_bytes) + "-byte bound"});
      return false;
    }
    // The seal is checked before any decoder runs; the inner message is decoded in place.
    const uint8_t* data = nullptr;
    size_t size = 0;
    std::string_view sender;
    if (auto r = ctx->open(channel, rbuf->data, rbuf->data_size, data, size, &sender)) {
      ctx->count_reject(channel, *r);
      return false;
    }
    if (auto r = decode_plain_and_validate(data, size, msg)) {
      ctx->count_reject(channel, *r);
      return false;
    }
    if (ok_key.empty()) ok_key = "rx." + channel + ".ok";  // built once: no allocation per message
    ctx->counters_.add(ok_key);
    try {
      fn(msg, ReceiveInfo{channel, ctx->now_us(), rbuf->recv_utime, rbuf->data_size, sender});
    } catch (...) {  // never unwind through LCM's C dispatch
      ctx->counters_.add("rx." + channel + ".handler_error");
      ctx->hold_error(std::current_exception());
    }
    return true;
  }
};

template <class Msg>
void NodeContext::subscribe(const std::string& channel, std::function<void(const Msg&, const ReceiveInfo&)> fn,
                            int queue_capacity) {
  RawHandler* raw = add_handler<Msg>(channel, std::move(fn));
  remember(channel, bus_.subscribe(
                        channel, [raw](const lcm::ReceiveBuffer* rbuf, const std::string& ch) { raw->handle(rbuf, ch); },
                        queue_capacity_for(channel, queue_capacity)));
}

template <class Msg>
void NodeContext::subscribe_latest(const std::string& channel, std::function<void(const Msg&, const ReceiveInfo&)> fn) {
  RawHandler* raw = add_handler<Msg>(channel, std::move(fn));
  // Listed with the others: the bus itself keeps it off the main socket's filter.
  remember(channel, bus_.subscribe_latest(
                        channel, [raw](const lcm::ReceiveBuffer* rbuf, const std::string& ch) { return raw->handle(rbuf, ch); }));
}

template <class Msg>
NodeContext::RawHandler* NodeContext::add_handler(const std::string& channel,
                                                  std::function<void(const Msg&, const ReceiveInfo&)> fn) {
  seal_.require_key_for(channel, "subscribe to");
  auto h = std::make_unique<TypedHandler<Msg>>();
  h->ctx = this;
  h->fn = std::move(fn);
  h->max_bytes = max_payload_bytes(channel);
  handlers_.push_back(std::move(h));
  return handlers_.back().get();
}

inline void NodeContext::remember(const std::string& channel, BusSubscription* s) {
  subscriptions_.push_back(s);
  subscribed_.push_back(channel);
  if (subscriptions_changed_) subscriptions_changed_();
}

// Identity of a process-hosted node for heartbeats: "service@host:pid:start_us".
std::string process_instance_name(const std::string& service, Micros start_us);

}  // namespace tether

#pragma once
// The two runtimes that drive nodes (docs/design.md §3): real time (one process, UDP multicast, host
// clock, sleeps until the next timer or message) and lockstep (many nodes, one in-process bus,
// manual clock, timers in deadline order, the bus drained between ticks: deterministic and faster
// than real time). The node code is the same in both.
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "common/node.hpp"
#include "common/transport/bus.hpp"
#include "common/transport/lcm_bus.hpp"  // open_lcm

namespace tether {

// Where Tether talks when nothing else is said: TETHER_LCM_URL, else this (loopback only, ttl=0;
// not LCM's default port 7667, so other LCM programs on the host are not disturbed).
inline constexpr const char* kTetherDefaultLcmUrl = "udpm://239.255.76.67:7670?ttl=0";
std::string default_lcm_url();

// The bus a real-time process's node talks through: udpm:// received on the node's own thread
// (common/transport/udpm_bus.hpp), unless TETHER_TRANSPORT=lcm asks for LCM's receive thread;
// any other URL through lcm::LCM. Throws one line when it cannot.
std::unique_ptr<Bus> open_bus(const std::string& url);

struct RealtimeOptions {
  std::string lcm_url = default_lcm_url();
  // The bus key file (tether-keys). Required: every node publishes a sealed heartbeat. Ignored
  // when node.keys is already set.
  std::string key_file = bus_key_path_from_env();
  NodeOptions node;
  // Descriptors the runtime polls beside the bus, for a node whose input is not on the bus (a
  // device's own server thread: tether-device-webxr). on_readable runs on the node's thread, as a
  // handler does, whenever fd is readable; it must drain what made it readable. Live only.
  struct WatchedFd {
    int fd = -1;
    std::function<void(NodeContext& ctx, Micros now_us)> on_readable;
  };
  std::vector<WatchedFd> watch;
};

// Loads the key file for a real-time process; throws one line when there is none or it is refused.
std::shared_ptr<Keyring> load_bus_keys(const std::string& key_file);

// Runs one node until SIGINT/SIGTERM or until it requests a stop; returns its exit code.
// On the way out the node's on_shutdown runs and a STOPPING heartbeat is sent.
int run_realtime(Node& node, const RealtimeOptions& options);

struct LockstepOptions {
  Micros start_us = 1'000'000;  // not 0: "0 = unknown" in trace stamps
  NodeOptions node;
  size_t max_messages_per_drain = 1'000'000;  // guards against two nodes echoing forever
};

// The boot epoch of a sender: wall-clock microseconds (a restart is always later).
int64_t wall_epoch_us();

// Code outside a node that talks on the bus (the supervisor's loop, the viewer, the episode
// tool, tests): publishes and receives by the channel table's seal, as NodeContext does.
class BusClient {
 public:
  BusClient(Bus& bus, const Clock& clock, std::shared_ptr<Keyring> keys, std::string sender, int64_t epoch = wall_epoch_us())
      : bus_(&bus), clock_(clock), seal_(std::move(keys), std::move(sender), epoch) {}
  // Over an lcm::LCM the caller keeps alive (the supervisor, the viewer, the process tests).
  BusClient(lcm::LCM& lcm, const Clock& clock, std::shared_ptr<Keyring> keys, std::string sender,
            int64_t epoch = wall_epoch_us());
  // 0 on success (lcm's return). Throws on a sealed channel without a key.
  template <class Msg>
  int publish(const std::string& channel, const Msg& msg) {
    encode_into(msg, buffer_);
    return publish_raw(channel, buffer_.data(), buffer_.size());
  }
  int publish_raw(const std::string& channel, const void* data, size_t size) {
    const auto [wire, n] = seal_.wire(channel, static_cast<const uint8_t*>(data), size, clock_.now_us());
    return bus_->publish(channel, wire, static_cast<unsigned>(n));
  }
  // Opens the seal (on a sealed channel), then decodes and validates the inner message.
  template <class Msg>
  Check receive(const std::string& channel, const void* data, size_t size, Msg& out) {
    const uint8_t* payload = nullptr;
    size_t n = 0;
    if (auto r = seal_.open(channel, static_cast<const uint8_t*>(data), size, clock_.now_us(), payload, n)) return r;
    return decode_plain_and_validate(payload, n, out);
  }
  BusSeal& seal() { return seal_; }

 private:
  std::unique_ptr<Bus> owned_;  // the LcmBus over a caller's lcm::LCM
  Bus* bus_;
  const Clock& clock_;
  BusSeal seal_;
  std::vector<uint8_t> buffer_;
};

// Where a lockstep node runs: one host by default. A node on another host has its own clock,
// the scheduler's plus clock_offset_us (its timers are kept on it), and its instance name says the
// host, as a process's does: two hosts' stamps then disagree as they would between machines.
struct LockstepHost {
  std::string name = "lockstep";
  Micros clock_offset_us = 0;
};

class Lockstep {
 public:
  explicit Lockstep(LockstepOptions options = {});
  ~Lockstep();

  // Adds a node (not owned; must outlive the scheduler). Only before the first run.
  NodeContext& add(Node& node, const LockstepHost& host = {});
  // Steps the clock of every node on host by step_us (the host's clock was set): their timers
  // keep their next deadlines in elapsed time, as a process's sleeps would.
  void step_host_clock(const std::string& host, Micros step_us);

  // Fires every timer whose deadline is <= t_end_us, in deadline order (ties: node order, then
  // timer order), setting the clock to each deadline and draining the bus after each. Leaves the
  // clock at t_end_us. Returns false once a node has requested a stop.
  bool run_until(Micros t_end_us);
  bool run_for(Micros duration_us) { return run_until(clock_.now_us() + duration_us); }

  // A process that stops (SIGSTOP, or killed and not restarted): no timers, no heartbeats, and
  // the messages it would have received are dropped. resume() continues it (SIGCONT): timers
  // that fell due meanwhile fire once, then keep their period.
  void suspend(const Node& node);
  void resume(const Node& node);
  // A process restart: the old node's subscriptions and timers go, the new node is set up and
  // started now with a new instance name ("<service>@lockstep#<n>"). The old node may be
  // destroyed after this returns. Call from a timer, never from a message handler.
  void replace(const Node& old_node, Node& new_node);

  // Delivers every queued message (and what they cause). Returns how many were delivered.
  size_t drain();
  // on_shutdown for every node, then a final drain. Idempotent.
  void shutdown();

  // What the nodes talk through: tests and tools publish and subscribe here (raw bytes, as on the
  // wire; BusClient seals).
  Bus& bus() { return *bus_; }
  ManualClock& clock() { return clock_; }
  const std::shared_ptr<Keyring>& keys() const { return options_.node.keys; }  // what the nodes seal with
  Micros now_us() const { return clock_.now_us(); }
  uint64_t ticks() const { return ticks_; }
  // The first node stop request, if any.
  const NodeContext* stopped_by() const;

 private:
  void start();
  LockstepOptions options_;
  ManualClock clock_;
  std::unique_ptr<Bus> bus_;
  struct Entry {
    Node* node;
    std::unique_ptr<NodeContext> ctx;
    bool suspended = false;
    LockstepHost host;
    std::unique_ptr<OffsetClock> clock;  // the host's clock: the scheduler's plus its offset
  };
  Entry& entry(const Node& node);
  int restarts_ = 0;
  std::vector<Entry> entries_;
  bool started_ = false, shut_down_ = false;
  uint64_t ticks_ = 0;
};

}  // namespace tether

#include "common/runtime.hpp"

#include "common/bus_filter.hpp"
#include "common/transport/inprocess_bus.hpp"
#include "common/transport/lcm_bus.hpp"
#include "common/transport/udpm_bus.hpp"

#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <cstdlib>
#include <cstring>
#include <limits>
#include <stdexcept>

namespace tether {

std::string default_lcm_url() {
  const char* env = std::getenv("TETHER_LCM_URL");
  return env && *env ? env : kTetherDefaultLcmUrl;
}

std::unique_ptr<Bus> open_bus(const std::string& url) {
  const char* transport = std::getenv("TETHER_TRANSPORT");
  const std::string t = transport ? transport : "";
  if (!t.empty() && t != "lcm" && t != "direct")
    throw std::runtime_error("TETHER_TRANSPORT='" + t + "': expected 'direct' (the default) or 'lcm'");
  if (url.rfind("udpm://", 0) == 0 && t != "lcm") return std::make_unique<UdpmBus>(url);
  return std::make_unique<LcmBus>(url);
}

// ---------------------------------------------------------------------------------------------
// Real time

namespace {
int g_stop_pipe[2] = {-1, -1};
std::atomic<int> g_stop_signal{0};

void on_stop_signal(int sig) {
  g_stop_signal.store(sig);
  const char c = 1;
  [[maybe_unused]] ssize_t n = write(g_stop_pipe[1], &c, 1);  // async-signal-safe wake-up
}

void install_stop_handlers() {
  if (g_stop_pipe[0] < 0) {
    if (pipe2(g_stop_pipe, O_CLOEXEC | O_NONBLOCK) != 0) throw std::runtime_error(std::string("pipe2: ") + std::strerror(errno));
  }
  struct sigaction sa {};
  sa.sa_handler = on_stop_signal;
  sigemptyset(&sa.sa_mask);
  sigaction(SIGINT, &sa, nullptr);
  sigaction(SIGTERM, &sa, nullptr);
}

Timer* earliest(std::vector<Timer>& timers) {
  Timer* best = nullptr;
  for (auto& t : timers)
    if (!best || t.next_us < best->next_us) best = &t;
  return best;
}
}  // namespace

namespace {
std::string what_of(const std::exception_ptr& e) {
  try {
    std::rethrow_exception(e);
  } catch (const std::exception& x) {
    return x.what();
  } catch (...) {
    return "an exception that is not a std::exception";
  }
}
}  // namespace

int64_t wall_epoch_us() {
  timespec wall{};
  clock_gettime(CLOCK_REALTIME, &wall);
  return static_cast<int64_t>(wall.tv_sec) * kMicrosPerSecond + wall.tv_nsec / 1000;
}

std::shared_ptr<Keyring> load_bus_keys(const std::string& key_file) {
  if (key_file.empty())
    throw std::runtime_error(std::string("no bus key: set ") + kBusKeyEnv +
                             " to a key file (tether-keys generate <file>; deploy/run-session makes one)");
  return Keyring::load(key_file);
}

constexpr int kNodeRecvBufBytes = 2 << 20;
constexpr int kMessagesPerWake = 64;

namespace {
// The latest-value subscriptions' newest messages, before the node acts (a timer, a delivery).
bool take_latest(Bus& bus, NodeContext& ctx) {
  if (bus.handle_latest() >= 0) return true;
  ctx.hold_error(std::make_exception_ptr(
      std::runtime_error("the bus failed to receive (latest values): " + std::string(std::strerror(errno)))));
  return false;
}
}  // namespace

int run_realtime(Node& node, const RealtimeOptions& options) {
  install_stop_handlers();
  SystemClock clock;
  NodeOptions node_options = options.node;
  node_options.sealing = true;  // a process always seals: the switch is for lockstep tests
  if (!node_options.keys) node_options.keys = load_bus_keys(options.key_file);
  node_options.seal_epoch = wall_epoch_us();
  // A receive buffer of kNodeRecvBufBytes unless the URL names one: the kernel's default 208 KB
  // is ~10 ms of a 20k msg/s flood on a channel this node reads, and a node that misses that
  // much of its own inputs degrades (capped by net.core.rmem_max; the logger asks for more).
  const std::string url = with_recv_buf_size(options.lcm_url, kNodeRecvBufBytes);
  auto bus = open_bus(url);
  const Micros start = clock.now_us();
  NodeContext ctx(*bus, clock, node.service_name(), process_instance_name(node.service_name(), start),
                  static_cast<int32_t>(getpid()), node_options);
  node.setup(ctx);
  ctx.start(start, node);
  // The kernel drops the channels this node does not read (common/bus_filter.hpp); again on
  // every change of its subscriptions.
  auto filter = [&ctx, &bus, said = std::string()]() mutable {
    std::string why;
    bus->filter_channels(ctx.subscribed_channels(), &why);
    if (why != said) std::fprintf(stderr, "%s: %s\n", ctx.service().c_str(), why.c_str());
    said = why;
  };
  filter();
  ctx.on_subscriptions_changed(filter);

  // Every way out of the loop (a signal, a stop request, a handler or timer that threw) goes
  // through on_shutdown, so the servo always sends its HOLD.
  int stopped_by_signal = 0;
  std::vector<int64_t> drops_seen(bus->drops().size(), 0);
  std::vector<pollfd> fds;
  int64_t drops_total = 0;
  while (!ctx.stop_requested() && !ctx.has_pending_error()) {
    if (const int sig = g_stop_signal.exchange(0)) {
      char drain[64];
      while (read(g_stop_pipe[0], drain, sizeof drain) > 0) {
      }
      bool node_stops_itself = false;
      try {
        node_stops_itself = node.on_stop_signal(ctx, sig);
      } catch (...) {
        ctx.hold_error(std::current_exception());
      }
      if (!node_stops_itself) {
        stopped_by_signal = sig;
        break;
      }
      continue;  // the node stops by itself; a second signal arrives here again
    }
    Timer* next = earliest(ctx.timers());
    const Micros now = clock.now_us();
    if (next && now >= next->next_us) {
      if (!take_latest(*bus, ctx)) break;  // what the timer reads, as fresh as it arrived
      try {
        next->fire(now);
      } catch (...) {
        ctx.counters().add("timer." + next->name + ".error");
        ctx.hold_error(std::current_exception());
      }
      next->next_us += next->period_us;
      if (next->next_us <= now) {  // overran by a whole period: skip the missed ticks
        const Micros missed = (now - next->next_us) / next->period_us + 1;
        next->next_us += missed * next->period_us;
        ctx.counters().add("timer." + next->name + ".skipped", missed);
      }
      continue;
    }
    // The bus's descriptor is read each time: a subscription made later opens its socket.
    fds.assign({{bus->fileno(), POLLIN, 0}, {g_stop_pipe[0], POLLIN, 0}});
    for (const auto& w : options.watch) fds.push_back({w.fd, POLLIN, 0});
    timespec timeout{};
    timespec* timeout_ptr = nullptr;
    if (next) {
      const Micros wait = next->next_us - now;
      timeout.tv_sec = wait / kMicrosPerSecond;
      timeout.tv_nsec = (wait % kMicrosPerSecond) * 1000;
      timeout_ptr = &timeout;
    }
    const int n = ppoll(fds.data(), fds.size(), timeout_ptr, nullptr);
    if (n < 0 && errno != EINTR) {
      ctx.hold_error(std::make_exception_ptr(std::runtime_error(std::string("ppoll: ") + std::strerror(errno))));
      break;
    }
    for (size_t i = 0; n > 0 && i < options.watch.size(); ++i) {
      if (!(fds[2 + i].revents & (POLLIN | POLLERR | POLLHUP))) continue;
      try {
        options.watch[i].on_readable(ctx, clock.now_us());
      } catch (...) {
        ctx.hold_error(std::current_exception());
      }
    }
    if (ctx.has_pending_error()) break;
    // A burst is delivered in one go, but bounded, so a flood cannot starve the timers.
    if (n > 0 && (fds[0].revents & POLLIN)) {
      if (!take_latest(*bus, ctx)) break;
      if (bus->handle_ready(kMessagesPerWake) < 0) {
        ctx.hold_error(
            std::make_exception_ptr(std::runtime_error("the bus failed to receive: " + std::string(std::strerror(errno)))));
        break;
      }
      if (bus->drops_total() == drops_total) continue;
      drops_total = bus->drops_total();
      const auto drops = bus->drops();  // what the transport refused: bus.dropped.<reason>
      for (size_t i = 0; i < drops.size(); ++i) {
        if (drops[i].second == drops_seen[i]) continue;
        ctx.counters().add(std::string("bus.dropped.") + drops[i].first, drops[i].second - drops_seen[i]);
        drops_seen[i] = drops[i].second;
      }
    }
  }

  std::exception_ptr failed = ctx.take_pending_error();
  try {
    node.on_shutdown(ctx);
  } catch (...) {
    if (!failed) failed = std::current_exception();
  }
  const int sig = stopped_by_signal;
  std::string why = failed                 ? "failed: " + what_of(failed)
                    : ctx.stop_requested() ? ctx.stop_reason()
                                           : (sig ? std::string("signal ") + strsignal(sig) : "stopped");
  ctx.publish_heartbeat(clock.now_us(), heartbeat_t::STATUS_STOPPING, why);
  if (failed) throw NodeFailure(node.service_name() + " failed: " + what_of(failed));
  return ctx.stop_requested() ? ctx.exit_code() : 0;
}

// ---------------------------------------------------------------------------------------------
// Lockstep

BusClient::BusClient(lcm::LCM& lcm, const Clock& clock, std::shared_ptr<Keyring> keys, std::string sender, int64_t epoch)
    : owned_(std::make_unique<LcmBus>(lcm, "")),
      bus_(owned_.get()),
      clock_(clock),
      seal_(std::move(keys), std::move(sender), epoch) {}

namespace {
// TETHER_LOCKSTEP_BUS=memq runs lockstep on LCM's memq:// provider instead (the A/B of
// tether-bench-lockstep); anything else but unset or "inprocess" is an error.
std::unique_ptr<Bus> lockstep_bus() {
  const char* env = std::getenv("TETHER_LOCKSTEP_BUS");
  const std::string b = env ? env : "";
  if (b == "memq") return std::make_unique<LcmBus>("memq://");
  if (!b.empty() && b != "inprocess")
    throw std::runtime_error("TETHER_LOCKSTEP_BUS='" + b + "': expected 'inprocess' (the default) or 'memq'");
  return std::make_unique<InProcessBus>();
}
}  // namespace

Lockstep::Lockstep(LockstepOptions options) : options_(options), clock_(options.start_us), bus_(lockstep_bus()) {
  // Lockstep seals too, with a fixed key and epoch: determinism tests cover the sealed path.
  if (!options_.node.keys) options_.node.keys = Keyring::lockstep();
}

Lockstep::~Lockstep() = default;

NodeContext& Lockstep::add(Node& node, const LockstepHost& host) {
  if (started_) throw std::logic_error("Lockstep::add after the first run");
  if (host.name.empty() || host.name.find_first_of("@:+#") != std::string::npos)
    throw std::invalid_argument("lockstep host name '" + host.name + "' is empty or has one of @:+#");
  // Two nodes of one service (a drill's second servo) get distinct instance names, as two
  // processes would.
  int same = 0;
  for (const auto& e : entries_) same += e.node->service_name() == node.service_name();
  std::string instance = node.service_name() + "@" + host.name;
  if (same) instance.append("+").append(std::to_string(same));
  auto clock = std::make_unique<OffsetClock>(clock_, host.clock_offset_us);
  auto ctx = std::make_unique<NodeContext>(*bus_, *clock, node.service_name(), instance, 0, options_.node);
  entries_.push_back(Entry{&node, std::move(ctx), false, host, std::move(clock)});
  return *entries_.back().ctx;
}

void Lockstep::step_host_clock(const std::string& host, Micros step_us) {
  for (auto& e : entries_) {
    if (e.host.name != host) continue;
    e.host.clock_offset_us += step_us;
    e.clock->set_offset_us(e.host.clock_offset_us);
    for (auto& t : e.ctx->timers()) t.next_us += step_us;
  }
}

void Lockstep::start() {
  if (started_) return;
  started_ = true;
  for (auto& e : entries_) e.node->setup(*e.ctx);
  for (auto& e : entries_) e.ctx->start(e.clock->now_us(), *e.node);
  drain();
}

size_t Lockstep::drain() {
  size_t delivered = 0;
  while (bus_->handle_ready(1) > 0) {
    if (++delivered > options_.max_messages_per_drain)
      throw std::runtime_error("lockstep: more than " + std::to_string(options_.max_messages_per_drain) +
                               " messages in one drain: nodes are echoing each other");
  }
  // A handler that threw was held by its context (never unwound through LCM): rethrow it here.
  for (auto& e : entries_)
    if (auto err = e.ctx->take_pending_error()) std::rethrow_exception(err);
  return delivered;
}

Lockstep::Entry& Lockstep::entry(const Node& node) {
  for (auto& e : entries_)
    if (e.node == &node) return e;
  throw std::logic_error("Lockstep: node " + node.service_name() + " was not added");
}

void Lockstep::suspend(const Node& node) {
  Entry& e = entry(node);
  e.suspended = true;
  e.ctx->set_suspended(true);
}

void Lockstep::resume(const Node& node) {
  Entry& e = entry(node);
  e.suspended = false;
  e.ctx->set_suspended(false);
  for (auto& t : e.ctx->timers())
    if (t.next_us < e.clock->now_us()) t.next_us = e.clock->now_us();
}

void Lockstep::replace(const Node& old_node, Node& new_node) {
  Entry& e = entry(old_node);
  e.ctx.reset();  // unsubscribes the old node
  e.ctx = std::make_unique<NodeContext>(*bus_, *e.clock, new_node.service_name(),
                                        new_node.service_name() + "@" + e.host.name + "#" + std::to_string(++restarts_), 0,
                                        options_.node);
  e.node = &new_node;
  e.suspended = false;
  if (started_) {
    new_node.setup(*e.ctx);
    e.ctx->start(e.clock->now_us(), new_node);
  }
}

const NodeContext* Lockstep::stopped_by() const {
  for (const auto& e : entries_)
    if (e.ctx->stop_requested()) return e.ctx.get();
  return nullptr;
}

bool Lockstep::run_until(Micros t_end_us) {
  start();
  drain();  // what was published from outside the nodes is delivered at the current time
  while (!stopped_by()) {
    // Deadlines are on each node's host clock; the schedule is on the scheduler's.
    Timer* best = nullptr;
    Micros best_at = 0;
    for (auto& e : entries_) {
      if (e.suspended) continue;
      for (auto& t : e.ctx->timers()) {
        const Micros at = t.next_us - e.host.clock_offset_us;
        if (!best || at < best_at) best = &t, best_at = at;  // strict <: ties keep insertion order
      }
    }
    if (!best || best_at > t_end_us) break;
    clock_.set_us(std::max(best_at, clock_.now_us()));
    best->fire(best->next_us);
    best->next_us += best->period_us;
    ++ticks_;
    drain();
  }
  if (!stopped_by() && clock_.now_us() < t_end_us) clock_.set_us(t_end_us);
  return stopped_by() == nullptr;
}

void Lockstep::shutdown() {
  if (!started_ || shut_down_) return;
  shut_down_ = true;
  for (auto& e : entries_)
    if (!e.suspended) e.node->on_shutdown(*e.ctx);
  drain();
}

}  // namespace tether

#include "services/logger/logger_node.hpp"

#include <lcm/lcm-cpp.hpp>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <regex>
#include <nlohmann/json.hpp>

#include "common/channels.hpp"
#include "common/version.hpp"
#include "common/decode.hpp"

namespace tether {

struct LoggerNode::ExcludeFilter {
  std::regex regex;
};

LoggerOptions LoggerOptions::from(Config& cfg) {
  LoggerOptions o;
  o.out_dir = cfg.get_string({"logger.out_dir", "path", "sessions go to `<out_dir>/<session_id>/`"}, o.out_dir);
  o.session_id = cfg.get_string({"logger.session_id", "", "the session folder's name; empty: UTC time and pid"}, o.session_id);
  o.include = cfg.get_string({"logger.include", "", "channels to record (LCM regex)"}, o.include);
  o.exclude = cfg.get_string({"logger.exclude", "", "channels not to record (regex), e.g. `TETHER_CAMERA_.*`"}, o.exclude);
  o.flush_interval_s = cfg.get_double({"logger.flush_interval_s", "s", "written data older than this is in the kernel"},
                                      o.flush_interval_s, 0.0, 60);
  o.recv_buf_bytes =
      cfg.get_int({"logger.recv_buf_bytes", "bytes",
                   "socket receive buffer asked of LCM (`recv_buf_size` in the URL; the kernel caps it at `net.core.rmem_max`): "
                   "rides out stalls that the 208 KB default turns into loss; 0 = LCM's default"},
                  o.recv_buf_bytes, 0, 1LL << 31);
  o.queue_events =
      cfg.get_int({"logger.queue_events", "events", "queue between bus and writer"}, o.queue_events, 10, 100'000'000);
  try {
    std::regex check(o.exclude);
  } catch (const std::regex_error& e) {
    throw ConfigError(cfg.source() + ": logger.exclude is not a regular expression: " + e.what());
  }
  return o;
}

LoggerNode::LoggerNode(LoggerOptions options) : options_(std::move(options)) {
  if (!options_.exclude.empty()) {
    exclude_ = std::make_unique<ExcludeFilter>(ExcludeFilter{std::regex(options_.exclude)});
  }
  if (options_.session_id.empty()) {
    std::string t = wall_clock_iso8601();
    for (char& c : t)
      if (c == ':') c = '-';
    options_.session_id = t + "-" + std::to_string(getpid());
  }
  session_dir_ = (std::filesystem::path(options_.out_dir) / options_.session_id).string();
}

LoggerNode::~LoggerNode() {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    stop_ = true;
  }
  wake_.notify_all();
  if (thread_.joinable()) thread_.join();
}

void LoggerNode::setup(NodeContext& ctx) {
  ctx_ = &ctx;
  // This node opens every message it records; TETHER_CLOCK among them is handed to the context
  // rather than opened a second time by its own subscription (a replay, to the seal).
  if (std::regex_match(std::string(channel::kClock), std::regex(options_.include))) ctx.feed_clocks_from_raw();
  sub_ = ctx.bus().subscribe(
      options_.include, [this](const lcm::ReceiveBuffer* rb, const std::string& channel) { on_event(rb, channel); },
      static_cast<int>(std::min<int64_t>(options_.queue_events, 1'000'000)));
  last_flush_ = std::chrono::steady_clock::now();
  thread_ = std::thread(&LoggerNode::writer, this);
  ctx.add_timer("report", 200'000, [this, &ctx](Micros now) {
    auto& c = ctx.counters();
    c.add("events_written", static_cast<int64_t>(written_.load()) - c.get("events_written"));
    c.add("events_dropped", static_cast<int64_t>(dropped_.load()) - c.get("events_dropped"));
    c.add("queue_max", static_cast<int64_t>(max_queue_.load()) - c.get("queue_max"));
    if (failed_.load() && !revoke_sent_.exchange(true)) {
      // Recording stopped: motion without a record is not allowed. Ask the authority to revoke.
      operator_event_t e{};
      e.utime = now;
      e.source = "logger";
      e.kind = operator_event_t::KIND_STOP;
      {
        std::lock_guard<std::mutex> lock(mutex_);
        e.label = "recording failed: " + error_;
      }
      ctx.publish(channel::kOperator, e);
      ctx.log("requested REVOKE: " + e.label);
    }
  });
}

void LoggerNode::on_event(const lcm::ReceiveBuffer* rb, const std::string& channel) {
  // The clock estimates are opened here even when excluded from the file: this node's seal and
  // the manifest's "clocks" need them (feed_clocks_from_raw).
  const bool excluded = exclude_ && std::regex_match(channel, exclude_->regex);
  if (excluded && channel != channel::kClock) return;
  const auto* d = static_cast<const uint8_t*>(rb->data);
  // What was on the wire is recorded as it was. A message that fails its seal (a forgery, a
  // replay) is recorded too, but under <CHANNEL>/REJECTED, so the evidence stays and no offline
  // reader (dataset, latency, review) mistakes it for the session's own traffic.
  std::string filed = channel;
  const uint8_t* inner = nullptr;
  size_t inner_size = 0;
  std::string_view sender;
  ClockNote clock;
  if (auto r = ctx_->open(channel, d, rb->data_size, inner, inner_size, &sender)) {
    ctx_->count_reject(channel, *r);
    filed.append(kRejectedSuffix);
    SealedView v;  // authentic but from a host whose clock is not measured: whose it was
    if (r->code == "clock_unmeasured" && !parse_sealed(d, rb->data_size, v)) clock.host = host_of_instance(v.sender);
  } else {
    if (channel == channel::kClock) ctx_->on_clock_payload(inner, inner_size);  // opened once, here
    if (const std::string_view host = host_of_instance(sender); !host.empty() && host != ctx_->clocks().own_host())
      clock.host = host;
  }
  if (excluded) return;
  if (!clock.host.empty()) {  // from another host: how well its clock was known now
    const HostClocks& hc = ctx_->clocks();
    const auto uncertainty = hc.uncertainty_now(clock.host, ctx_->now_us());
    clock.measured = uncertainty.has_value();
    clock.uncertainty_us = uncertainty.value_or(0);
    clock.reference_host = hc.reference_host();
    if (const clock_offset_t* e = hc.estimate(clock.host)) {
      clock.offset_us = e->offset_us;
      clock.method = e->method;
      clock.steps = e->steps;
    }
  }
  std::lock_guard<std::mutex> lock(mutex_);
  if (static_cast<int64_t>(queue_.size()) >= options_.queue_events) {
    ++dropped_;  // the writer cannot keep up: count, never block the bus
    return;
  }
  queue_.push_back({std::move(filed), std::vector<uint8_t>(d, d + rb->data_size), rb->recv_utime, std::move(clock)});
  if (queue_.size() > max_queue_.load()) max_queue_ = queue_.size();
  // Wake the writer for a batch, not for every message: a wake is a futex round trip between two
  // threads, and per message it was 15 % of a lockstep run (perf). The writer's 20 ms timed wait
  // picks up a smaller queue; sync() and shutdown wake it at once.
  if (queue_.size() >= kWakeBatch) wake_.notify_one();
}

void LoggerNode::sync() {
  std::unique_lock<std::mutex> lock(mutex_);
  wake_.notify_one();
  idle_.wait(lock, [this] { return queue_.empty() && !busy_; });
  if (file_ && !failed_.load()) std::fflush(file_->getFilePtr());
}

void LoggerNode::fail(const std::string& what) {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    if (error_.empty()) error_ = what;
  }
  failed_ = true;
  std::fprintf(stderr, "tether-logger: recording stopped: %s\n", what.c_str());
}

void LoggerNode::open(const std::string& kind, const std::string& id) {
  if (failed_.load()) return;
  std::error_code ec;
  std::filesystem::create_directories(session_dir_, ec);
  if (ec) return fail("cannot create " + session_dir_ + ": " + ec.message());
  const std::string name =
      kind == "session" ? (session_segment_++ ? "session-" + std::to_string(session_segment_ - 1) : "session") : id;
  const std::string path = free_log_name(session_dir_, name);
  auto f = std::make_unique<lcm::LogFile>(path, "w");
  if (!f->good()) return fail("cannot open " + path + ": " + std::strerror(errno));
  file_ = std::move(f);
  log_ = std::make_unique<EpisodeLog>(kind, id, options_.session_id, path);
  log_->set_hosts(ctx_->clocks().own_host());  // fixed at the node's start: safe from this thread
  event_number_ = 0;
}

void LoggerNode::close(const std::string& outcome, const std::string& reason, int64_t onset) {
  if (!file_ || !log_) return;
  log_->finish(outcome, reason, onset);
  const bool flushed = std::fflush(file_->getFilePtr()) == 0;
  if (!flushed) fail(std::string("cannot flush ") + log_->file() + ": " + std::strerror(errno));
  file_.reset();
  std::string err;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    err = error_;
  }
  const std::string manifest_path = log_->file().substr(0, log_->file().size() - 7) + ".manifest.json";
  std::ofstream m(manifest_path);
  m << log_->manifest(software_version(), dropped_.load(), err).dump(2) << "\n";
  m.flush();
  if (!m) fail("cannot write " + manifest_path);
  log_.reset();
}

void LoggerNode::write_item(const Item& it) {
  // Episode markers switch files: a start opens the episode's file before it is written, a
  // stop/abort is the last event of its file.
  episode_event_t ep;
  const bool is_episode = it.channel == channel::kEpisode && !decode_only(it.data.data(), it.data.size(), ep);
  if (is_episode && ep.kind == episode_event_t::KIND_START) {
    close(log_ && log_->id() != "" ? "superseded" : "session", "", 0);
    open("episode", ep.episode_id);
  }
  if (!file_ && !failed_.load()) open("session", "");
  if (failed_.load() || !file_) {
    ++dropped_;
    return;
  }
  lcm::LogEvent e{};
  e.eventnum = event_number_++;
  e.timestamp = it.utime;
  e.channel = it.channel;
  e.datalen = static_cast<int32_t>(it.data.size());
  e.data = const_cast<uint8_t*>(it.data.data());
  if (file_->writeEvent(&e) != 0) return fail(std::string("cannot write ") + log_->file() + ": " + std::strerror(errno));
  ++written_;
  log_->add(it.channel, it.data.data(), it.data.size(), it.utime);
  if (!it.clock.host.empty()) log_->note_clock(it.clock);

  // What the manifest needs beyond counts.
  if (it.channel == channel::kCalibration) {
    calibration_t c;
    if (!decode_only(it.data.data(), it.data.size(), c)) log_->note_calibration_epoch(c.epoch);
  } else if (it.channel == channel::kTarget) {
    target_t t;
    if (log_->events() % 50 == 1 && !decode_only(it.data.data(), it.data.size(), t))
      log_->note_calibration_epoch(t.calibration_epoch);
  } else if (it.channel == channel::kState && !log_->knows_robot()) {  // decoded until known
    follower_state_t s;
    if (!decode_only(it.data.data(), it.data.size(), s)) log_->note_robot(s.robot);
  } else if (it.channel == channel::kDevice && !log_->knows_device()) {
    device_sample_t s;
    if (!decode_only(it.data.data(), it.data.size(), s)) log_->note_device(s.device_id);
  } else if (it.channel == channel::kOperator) {
    operator_event_t o;
    if (!decode_only(it.data.data(), it.data.size(), o)) {
      if (o.kind == operator_event_t::KIND_LABEL) log_->note_label(o.utime, o.source, o.label);
      if (o.kind == operator_event_t::KIND_INTERVENTION_START || o.kind == operator_event_t::KIND_INTERVENTION_END)
        log_->note_intervention(o.utime, o.kind == operator_event_t::KIND_INTERVENTION_START, o.source);
    }
  } else if (is_episode && ep.kind == episode_event_t::KIND_LABEL) {
    log_->note_label(ep.utime, "episode", ep.label);
  }

  if (is_episode && (ep.kind == episode_event_t::KIND_STOP || ep.kind == episode_event_t::KIND_ABORT)) {
    const char* outcome = ep.outcome == episode_event_t::OUTCOME_SUCCESS   ? "success"
                          : ep.outcome == episode_event_t::OUTCOME_ABORTED ? "aborted"
                          : ep.outcome == episode_event_t::OUTCOME_FAILURE ? "failure"
                                                                           : "unknown";
    close(outcome, ep.failure_reason, ep.failure_onset_utime);  // failures are kept, labelled
  }
}

void LoggerNode::writer() {
  std::unique_lock<std::mutex> lock(mutex_);
  while (true) {
    wake_.wait_for(lock, std::chrono::milliseconds(20), [this] { return stop_ || !queue_.empty(); });
    while (!queue_.empty()) {
      Item it = std::move(queue_.front());
      queue_.pop_front();
      busy_ = true;
      lock.unlock();
      write_item(it);
      lock.lock();
      busy_ = false;
    }
    idle_.notify_all();
    const auto now = std::chrono::steady_clock::now();
    if (file_ && !failed_.load() && now - last_flush_ >= std::chrono::duration<double>(options_.flush_interval_s)) {
      lock.unlock();
      if (std::fflush(file_->getFilePtr()) != 0) fail(std::string("cannot flush: ") + std::strerror(errno));
      lock.lock();
      last_flush_ = now;
    }
    if (stop_ && queue_.empty()) break;
  }
  lock.unlock();
  close("session", "", 0);
}

void LoggerNode::on_shutdown(NodeContext&) {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    stop_ = true;
  }
  wake_.notify_all();
  if (thread_.joinable()) thread_.join();
}

Health LoggerNode::health() const {
  if (failed_.load()) {
    std::lock_guard<std::mutex> lock(mutex_);
    return {heartbeat_t::STATUS_ERROR, "recording stopped: " + error_};
  }
  if (dropped_.load() > 0) return {heartbeat_t::STATUS_WARN, std::to_string(dropped_.load()) + " events dropped"};
  return {heartbeat_t::STATUS_OK, "recording to " + session_dir_};
}

}  // namespace tether

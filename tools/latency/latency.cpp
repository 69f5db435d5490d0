#include "tools/latency/latency.hpp"

#include <lcm/lcm-cpp.hpp>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <sstream>
#include <stdexcept>
#include <utility>

#include "common/channels.hpp"
#include "common/clock.hpp"
#include "common/decode.hpp"
#include "common/seal.hpp"

namespace tether {

void LatencyAnalyzer::add(const std::string& stage, double us) {
  auto& s = report_.stages[stage];
  s["all"].add(us);
  s[moving_ ? "moving" : "stationary"].add(us);
  auto& v = samples_ms_[stage];
  if (v.size() < kMaxSamples) v.push_back(us * 1e-3);
}

std::vector<double> LatencyAnalyzer::samples_ms(const std::string& stage) const {
  auto it = samples_ms_.find(stage);
  return it == samples_ms_.end() ? std::vector<double>{} : it->second;
}

uint64_t ChannelRate::seq_missing() const {
  uint64_t n = 0;
  for (const auto& [sender, t] : seq) n += t.missing();
  return n;
}

void LatencyAnalyzer::remember_remote_sample(int64_t device_seq, std::string_view host, int64_t utime_acquire) {
  if (remote_samples_.size() >= kSampleGeneration) older_remote_samples_ = std::exchange(remote_samples_, {});
  remote_samples_[device_seq] = {std::string(host), utime_acquire};
}

const LatencyAnalyzer::RemoteSample* LatencyAnalyzer::remote_sample(int64_t device_seq) const {
  for (const auto* generation : {&remote_samples_, &older_remote_samples_})
    if (auto it = generation->find(device_seq); it != generation->end()) return &it->second;
  return nullptr;
}

std::optional<double> LatencyAnalyzer::add_from_acquire(const std::string& stage, const trace_t& trace, int64_t end_us,
                                                        std::string_view msg_host) {
  const RemoteSample* remote = remote_sample(trace.device_seq);
  if (!remote || remote->host == msg_host) {
    const double us = static_cast<double>(end_us - trace.utime_acquire);
    add(stage, us);
    return us;
  }
  CrossHostStage& x = report_.cross_host[stage];
  if (x.hosts.empty()) x.hosts = remote->host + "->" + std::string(msg_host);
  // Only the reference's own stamps can be read here: the log's offsets are all against it.
  const auto local =
      clocks_ && clocks_->own_host() == msg_host ? clocks_->to_local(remote->utime_acquire, remote->host, end_us) : std::nullopt;
  if (!local) {
    ++x.unmeasured;
    return std::nullopt;
  }
  x.uncertainty_us.add(local->uncertainty_us);
  const double us = static_cast<double>(end_us - local->us);
  add(stage, us);
  return us;
}

void LatencyAnalyzer::add_path(const std::string& path) {
  namespace fs = std::filesystem;
  std::error_code ec;
  if (fs::is_directory(path, ec)) {
    std::vector<std::string> files;
    for (const auto& e : fs::recursive_directory_iterator(path))
      if (e.path().extension() == ".lcmlog") files.push_back(e.path().string());
    std::sort(files.begin(), files.end());
    if (files.empty()) throw std::runtime_error(path + ": no .lcmlog files in this folder");
    for (const auto& f : files) add_log(f);
    return;
  }
  if (!fs::exists(path, ec)) throw std::runtime_error(path + ": no such file or folder");
  add_log(path);
}

void LatencyAnalyzer::add_log(const std::string& path) {
  lcm::LogFile log(path, "r");
  if (!log.good()) throw std::runtime_error(path + ": cannot open as an LCM log");
  ++report_.files;
  struct CloseSpans {  // at the end of the file, add each channel's span
    LatencyReport& r;
    ~CloseSpans() {
      for (auto& [name, c] : r.channels)
        if (c.in_file) {
          c.active_s += to_seconds(c.file_last - c.file_first);
          c.in_file = false;
        }
    }
  } close_spans{report_};
  target_t t;
  joint_command_t c;
  follower_state_t s;
  while (const lcm::LogEvent* e = log.readNextEvent()) {
    ++report_.events;
    const auto [d, n] = inner_message(e->data, static_cast<size_t>(e->datalen));  // a sealed log's inner messages
    ChannelRate& r = report_.channels[e->channel];
    ++r.events;
    if (!r.in_file) {
      r.in_file = true;
      r.file_first = e->timestamp;
    } else {
      r.intervals_us.add(static_cast<double>(e->timestamp - r.file_last));
    }
    r.file_last = e->timestamp;
    SealedView v;
    const std::string_view sender =
        parse_sealed(static_cast<const uint8_t*>(e->data), static_cast<size_t>(e->datalen), v) ? std::string_view() : v.sender;
    const std::string_view host = host_of_instance(sender);
    if (n >= 16 && find_channel(e->channel)) {
      auto q = r.seq.find(sender);
      if (q == r.seq.end()) q = r.seq.emplace(std::string(sender), SeqTracker{}).first;
      q->second.observe(wire_fingerprint(d + 8));
    }
    if (e->channel == channel::kClock) {
      clock_offset_t m;
      if (decode_only(d, n, m)) {
        ++report_.undecodable;
        continue;
      }
      if (!clocks_) clocks_.emplace(m.reference_host);
      clocks_->on_offset(m, m.utime);  // read as the reference read it when it published
    } else if (e->channel == channel::kDevice) {
      device_sample_t m;
      if (!host.empty() && !decode_only(d, n, m) && m.trace.device_seq >= 0)
        remember_remote_sample(m.trace.device_seq, host, m.trace.utime_acquire);
    } else if (e->channel == channel::kState) {
      if (decode_only(d, n, s)) {
        ++report_.undecodable;
        continue;
      }
      double vmax = 0;
      for (double v : s.velocity) vmax = std::max(vmax, std::abs(v));
      moving_ = vmax > kMovingJointSpeed;
      if (s.mode != follower_state_t::MODE_FOLLOWING) continue;
      if (s.trace.utime_command > 0) add("command->state", static_cast<double>(s.trace.utime_state - s.trace.utime_command));
      if (const auto us =
              s.trace.utime_acquire > 0 ? add_from_acquire("acquire->state", s.trace, s.trace.utime_state, host) : std::nullopt) {
        if (s.trace.device_seq >= 0 && first_state_seen_.insert({s.trace.device_seq, s.trace.utime_acquire}).second)
          add_from_acquire("acquire->first state", s.trace, s.trace.utime_state, host);
        if (states_++ % 10 == 0) {
          e2e_.emplace_back(s.trace.utime_state, *us * 1e-3);  // sorted in report(): files need not come in time order
        }
      }
    } else if (e->channel == channel::kTarget) {
      if (decode_only(d, n, t)) {
        ++report_.undecodable;
        continue;
      }
      if (t.clutch_engaged && t.trace.utime_acquire > 0 && t.trace.utime_mapped > 0)
        add_from_acquire("acquire->mapped", t.trace, t.trace.utime_mapped, host);
    } else if (e->channel == channel::kCommand) {
      if (decode_only(d, n, c)) {
        ++report_.undecodable;
        continue;
      }
      if (c.mode == joint_command_t::MODE_POSITION && c.trace.utime_mapped > 0) {
        add("mapped->command", static_cast<double>(c.trace.utime_command - c.trace.utime_mapped));
        if (c.trace.utime_acquire > 0 && c.trace.device_seq >= 0 &&
            first_command_seen_.insert({c.trace.device_seq, c.trace.utime_acquire}).second)
          add_from_acquire("acquire->first command", c.trace, c.trace.utime_command, host);
      }
    }
  }
}

const LatencyReport& LatencyAnalyzer::report() {
  std::sort(e2e_.begin(), e2e_.end());
  report_.e2e_t_s.clear();
  report_.e2e_ms.clear();
  for (const auto& [t, ms] : e2e_) {
    report_.e2e_t_s.push_back(to_seconds(t - e2e_.front().first));
    report_.e2e_ms.push_back(ms);
  }
  return report_;
}

nlohmann::json LatencyReport::to_json() const {
  nlohmann::json j;
  j["files"] = files;
  j["events"] = events;
  j["undecodable"] = undecodable;
  for (const auto& [stage, segs] : stages)
    for (const auto& [seg, st] : segs)
      j["stages"][stage][seg] = {{"count", st.count()}, {"median_us", st.p50()}, {"p95_us", st.p95()},      {"p99_us", st.p99()},
                                 {"max_us", st.max()},  {"mean_us", st.mean()},  {"jitter_us", st.stddev()}};
  for (const auto& [stage, x] : cross_host)
    j["cross_host"][stage] = {{"hosts", x.hosts},
                              {"samples", x.uncertainty_us.count()},
                              {"unmeasured", x.unmeasured},
                              {"clock_uncertainty_median_us", x.uncertainty_us.p50()},
                              {"clock_uncertainty_max_us", x.uncertainty_us.max()}};
  for (const auto& [name, r] : channels)
    j["channels"][name] = {{"events", r.events},
                           {"rate_hz", r.rate_hz()},
                           {"receive_jitter_us", r.intervals_us.stddev()},
                           {"max_gap_us", r.intervals_us.max()},
                           {"seq_missing", r.seq_missing()}};
  return j;
}

std::string LatencyReport::to_text() const {
  std::ostringstream o;
  char b[256];
  o << files << " file(s), " << events << " events, " << undecodable << " undecodable\n\n";
  std::snprintf(b, sizeof b, "%-22s %-10s %8s %9s %9s %9s %9s %9s\n", "stage", "segment", "count", "median", "p95", "p99", "max",
                "jitter");
  o << b;
  for (const auto& [stage, segs] : stages)
    for (const char* seg : {"all", "stationary", "moving"}) {
      auto it = segs.find(seg);
      if (it == segs.end()) continue;
      const auto& s = it->second;
      std::snprintf(b, sizeof b, "%-22s %-10s %8llu %7.2fms %7.2fms %7.2fms %7.2fms %7.2fms\n", stage.c_str(), seg,
                    static_cast<unsigned long long>(s.count()), s.p50() / 1e3, s.p95() / 1e3, s.p99() / 1e3, s.max() / 1e3,
                    s.stddev() / 1e3);
      o << b;
    }
  if (!cross_host.empty()) {
    o << "\nacross hosts (from the raw stamp through the recorded clock offset; each stage known to +- the offset's "
         "uncertainty):\n";
    for (const auto& [stage, x] : cross_host) {
      std::snprintf(b, sizeof b, "%-22s %-16s +-%.2fms median, +-%.2fms max; %llu sample(s) on an unmeasured clock left out\n",
                    stage.c_str(), x.hosts.c_str(), x.uncertainty_us.p50() / 1e3, x.uncertainty_us.max() / 1e3,
                    static_cast<unsigned long long>(x.unmeasured));
      o << b;
    }
  }
  o << "\n";
  std::snprintf(b, sizeof b, "%-22s %8s %9s %11s %11s %8s\n", "channel", "events", "rate", "rx jitter", "max gap", "missing");
  o << b;
  for (const auto& [name, r] : channels) {
    std::snprintf(b, sizeof b, "%-22s %8llu %7.1fHz %9.2fms %9.1fms %8llu\n", name.c_str(),
                  static_cast<unsigned long long>(r.events), r.rate_hz(), r.intervals_us.stddev() / 1e3,
                  r.intervals_us.max() / 1e3, static_cast<unsigned long long>(r.seq_missing()));
    o << b;
  }
  return o.str();
}

}  // namespace tether

#include "tools/latency/latency.hpp"

#include <lcm/lcm-cpp.hpp>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <sstream>
#include <stdexcept>

#include "common/channels.hpp"
#include "common/clock.hpp"
#include "common/decode.hpp"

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
    if (n >= 16 && find_channel(e->channel)) r.seq.observe(wire_fingerprint(d + 8));
    if (e->channel == channel::kState) {
      if (decode_only(d, n, s)) {
        ++report_.undecodable;
        continue;
      }
      double vmax = 0;
      for (double v : s.velocity) vmax = std::max(vmax, std::abs(v));
      moving_ = vmax > kMovingJointSpeed;
      if (s.mode != follower_state_t::MODE_FOLLOWING) continue;
      if (s.trace.utime_command > 0) add("command->state", static_cast<double>(s.trace.utime_state - s.trace.utime_command));
      if (s.trace.utime_acquire > 0) {
        const double us = static_cast<double>(s.trace.utime_state - s.trace.utime_acquire);
        add("acquire->state", us);
        if (s.trace.device_seq >= 0 && first_state_seen_.insert({s.trace.device_seq, s.trace.utime_acquire}).second)
          add("acquire->first state", us);
        if (states_++ % 10 == 0) {
          e2e_.emplace_back(s.trace.utime_state, us * 1e-3);  // sorted in report(): files need not come in time order
        }
      }
    } else if (e->channel == channel::kTarget) {
      if (decode_only(d, n, t)) {
        ++report_.undecodable;
        continue;
      }
      if (t.clutch_engaged && t.trace.utime_acquire > 0 && t.trace.utime_mapped > 0)
        add("acquire->mapped", static_cast<double>(t.trace.utime_mapped - t.trace.utime_acquire));
    } else if (e->channel == channel::kCommand) {
      if (decode_only(d, n, c)) {
        ++report_.undecodable;
        continue;
      }
      if (c.mode == joint_command_t::MODE_POSITION && c.trace.utime_mapped > 0) {
        add("mapped->command", static_cast<double>(c.trace.utime_command - c.trace.utime_mapped));
        if (c.trace.utime_acquire > 0 && c.trace.device_seq >= 0 &&
            first_command_seen_.insert({c.trace.device_seq, c.trace.utime_acquire}).second)
          add("acquire->first command", static_cast<double>(c.trace.utime_command - c.trace.utime_acquire));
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
  for (const auto& [name, r] : channels)
    j["channels"][name] = {{"events", r.events},
                           {"rate_hz", r.rate_hz()},
                           {"receive_jitter_us", r.intervals_us.stddev()},
                           {"max_gap_us", r.intervals_us.max()},
                           {"seq_missing", r.seq.missing()},
                           {"seq_gap_events", r.seq.gap_events()}};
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
  o << "\n";
  std::snprintf(b, sizeof b, "%-22s %8s %9s %11s %11s %8s\n", "channel", "events", "rate", "rx jitter", "max gap", "missing");
  o << b;
  for (const auto& [name, r] : channels) {
    std::snprintf(b, sizeof b, "%-22s %8llu %7.1fHz %9.2fms %9.1fms %8llu\n", name.c_str(),
                  static_cast<unsigned long long>(r.events), r.rate_hz(), r.intervals_us.stddev() / 1e3,
                  r.intervals_us.max() / 1e3, static_cast<unsigned long long>(r.seq.missing()));
    o << b;
  }
  return o.str();
}

}  // namespace tether

#include "services/logger/episode_log.hpp"

#include <nlohmann/json.hpp>

#include <filesystem>

#include "common/channels.hpp"
#include "common/decode.hpp"
#include "common/fingerprint_lock.hpp"

namespace tether {

EpisodeLog::EpisodeLog(std::string kind, std::string id, std::string session_id, std::string file)
    : kind_(std::move(kind)), id_(std::move(id)), session_id_(std::move(session_id)), file_(std::move(file)) {}

void EpisodeLog::add(const std::string& channel, const uint8_t* wire, size_t wire_size, int64_t utime) {
  // The manifest describes the inner messages (their schema and seq); the bytes are the wire's.
  const auto [data, size] = inner_message(wire, wire_size);
  ChannelLog& c = channels_[channel];
  if (c.events == 0) c.first_utime = utime;
  c.last_utime = utime;
  ++c.events;
  c.bytes += wire_size;
  ++events_;
  if (size >= 16) {
    const uint64_t fp = static_cast<uint64_t>(wire_fingerprint(data));
    ++c.fingerprints[fp];
    if (find_channel(channel)) c.seq.observe(wire_fingerprint(data + 8));  // seq: the int64 after the fingerprint
  }
}

void EpisodeLog::note_label(int64_t utime, const std::string& source, const std::string& label) {
  labels_.push_back({utime, source, label});
}

void EpisodeLog::note_intervention(int64_t utime, bool start, const std::string& source) {
  interventions_.push_back({utime, start, source});
}

void EpisodeLog::finish(const std::string& outcome, const std::string& failure_reason, int64_t onset) {
  outcome_ = outcome;
  failure_reason_ = failure_reason;
  failure_onset_ = onset;
}

nlohmann::json EpisodeLog::manifest(const std::string& software_version, uint64_t dropped,
                                    const std::string& writer_error) const {
  nlohmann::json m;
  m["kind"] = kind_;
  m["episode_id"] = id_;
  m["session_id"] = session_id_;
  m["file"] = std::filesystem::path(file_).filename().string();
  m["software_version"] = software_version;
  m["robot"] = robot_;
  m["device"] = device_;
  m["calibration_epochs"] = calibration_epochs_;
  m["outcome"] = outcome_;
  m["failure_reason"] = failure_reason_;
  m["failure_onset_utime"] = failure_onset_;
  m["labels"] = nlohmann::json::array();
  for (const auto& l : labels_) m["labels"].push_back({{"utime", l.utime}, {"source", l.source}, {"label", l.label}});
  m["interventions"] = nlohmann::json::array();
  for (const auto& i : interventions_)
    m["interventions"].push_back({{"utime", i.utime}, {"kind", i.start ? "start" : "end"}, {"source", i.source}});
  m["events"] = events_;
  m["dropped_by_logger"] = dropped;
  m["writer_error"] = writer_error;
  std::map<uint64_t, std::string> known;
  for (const auto& t : generated_fingerprints()) known[t.fingerprint] = t.type;
  nlohmann::json ch = nlohmann::json::object();
  for (const auto& [name, c] : channels_) {
    nlohmann::json fps = nlohmann::json::object();
    for (const auto& [fp, n] : c.fingerprints)
      fps[hex_fingerprint(fp)] = {{"type", known.count(fp) ? known[fp] : "unknown"}, {"events", n}};
    ch[name] = {{"events", c.events},
                {"bytes", c.bytes},
                {"first_utime", c.first_utime},
                {"last_utime", c.last_utime},
                {"fingerprints", fps},
                {"seq_gap_events", c.seq.gap_events()},
                {"seq_missing", c.seq.missing()},
                {"seq_repeats", c.seq.repeats()},
                {"seq_backwards", c.seq.backwards()}};
  }
  m["channels"] = ch;
  // Which clocks the episode's stamps are on: this host's, and every other host a message came
  // from, with how its offset was known (tether-audit holds an episode to a clock budget).
  nlohmann::json hosts = nlohmann::json::array();
  std::string reference;
  for (const auto& [host, c] : clocks_) {
    if (!c.reference_host.empty()) reference = c.reference_host;
    hosts.push_back({{"host", host},
                     {"method", c.method},
                     {"messages", c.messages},
                     {"unmeasured_messages", c.unmeasured},
                     {"worst_uncertainty_us", c.worst_uncertainty_us},
                     {"offset_us", c.offset_us},
                     {"steps", c.steps_first < 0 ? 0 : c.steps_last - c.steps_first}});
  }
  m["clocks"] = {{"host", own_host_}, {"reference_host", reference}, {"remote_hosts", hosts}};
  return m;
}

std::string free_log_name(const std::string& dir, const std::string& name) {
  for (int k = 0;; ++k) {
    const std::string stem = k == 0 ? name : name + "." + std::to_string(k);
    const std::string p = (std::filesystem::path(dir) / (stem + ".lcmlog")).string();
    std::error_code ec;
    if (!std::filesystem::exists(p, ec) && !std::filesystem::exists(dir + "/" + stem + ".manifest.json", ec)) return p;
  }
}

void EpisodeLog::note_clock(const ClockNote& n) {
  HostClock& c = clocks_[n.host];
  ++c.messages;
  if (!n.measured) {
    ++c.unmeasured;
  } else {
    c.worst_uncertainty_us = std::max(c.worst_uncertainty_us, n.uncertainty_us);
    c.offset_us = n.offset_us;
  }
  if (!n.method.empty()) c.method = n.method;
  if (!n.reference_host.empty()) c.reference_host = n.reference_host;
  if (c.steps_first < 0) c.steps_first = n.steps;
  c.steps_last = n.steps;
}

}  // namespace tether

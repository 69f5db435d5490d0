#include "tools/audit/audit.hpp"

#include <lcm/lcm-cpp.hpp>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "common/channels.hpp"
#include "common/decode.hpp"
#include "common/host_clocks.hpp"
#include "common/seal.hpp"
#include "common/stats.hpp"
#include "tools/plot/plot.hpp"

namespace tether {
namespace fs = std::filesystem;

namespace {

// One sender host's events on a channel: their own stamps are on that host's clock, so gaps are
// only measured among them (two hosts' heartbeats share a channel, not a clock).
struct HostStream {
  uint64_t events = 0;
  int64_t first = 0, last = 0;
};

// One sender instance's stream: its sequence numbers and its stamps' order. Two processes'
// messages reach the logger in the order they were sent, not stamped (one stamps, is preempted,
// another stamps and sends first): order is a property of one sender.
struct SenderStream {
  SeqTracker seq;
  int64_t last_stamp = -1;
};

struct ChannelScan {
  uint64_t events = 0, missing = 0;
  std::map<std::string, SenderStream, std::less<>> senders;
  std::map<std::string, HostStream, std::less<>> hosts;
  int64_t first = 0, last = 0, max_gap = 0;  // first and last: of the first host heard (the robot's, for state)
  std::string first_host;
  std::set<uint64_t> fingerprints;
  bool backwards = false;
};

// A channel's own stamp (host clock: real time in processes, simulated time in lockstep), or -1:
// what gaps, durations and ordering are measured on. LCM's receive time (wall clock) is only
// used for event channels, whose gaps do not matter.
int64_t own_stamp(const std::string& channel, const uint8_t* d, size_t n) {
  if (channel == channel::kDevice) {
    device_sample_t s;
    return decode_only(d, n, s) ? -1 : s.trace.utime_acquire;
  }
  if (channel == channel::kTarget) {
    target_t s;
    return decode_only(d, n, s) ? -1 : s.trace.utime_mapped;
  }
  if (channel == channel::kCommand) {
    joint_command_t s;
    return decode_only(d, n, s) ? -1 : s.trace.utime_command;
  }
  if (channel == channel::kState) {
    follower_state_t s;
    return decode_only(d, n, s) ? -1 : s.trace.utime_state;
  }
  if (channel == channel::kTask) {
    task_state_t s;
    return decode_only(d, n, s) ? -1 : s.trace.utime_state;
  }
  if (channel == channel::kAuthority) {
    authority_t s;
    return decode_only(d, n, s) ? -1 : s.utime;
  }
  if (channel == channel::kCalibration) {
    calibration_t s;
    return decode_only(d, n, s) ? -1 : s.utime;
  }
  if (channel == channel::kHeartbeat) {
    heartbeat_t s;
    return decode_only(d, n, s) ? -1 : s.utime;
  }
  if (channel.rfind(channel::kCameraPrefix, 0) == 0) {
    image_t s;
    return decode_only(d, n, s) ? -1 : s.trace.utime_state;
  }
  return -1;  // event channels (no rate to keep): receive time
}

// What one pass over an episode's log gathers: per channel, and the few cross-channel counts.
struct EpisodeScan {
  std::map<std::string, ChannelScan> ch;
  StreamingStats latency_us;  // acquire -> state while following
  int64_t relabelled = 0, engaged_targets = 0, saturated_targets = 0, motion_commands = 0;
  // Planned motion (tether-planner leads; TETHER_PLAN): the mapper yields, so device samples then
  // have no target, by design.
  bool planner_leading = false;
  int64_t device_while_planned = 0, planned_segments = 0;
  bool has(const std::string& channel) const { return ch.count(channel) > 0; }
  uint64_t events(const std::string& channel) const { return has(channel) ? ch.at(channel).events : 0; }
};

// Stamps, gaps, fingerprints and sequence gaps of one event on its channel, from sender (the
// seal's instance, "" unsealed).
void scan_timing(ChannelScan& c, const std::string& channel, std::string_view sender, const uint8_t* d, size_t n,
                 int64_t receive_time) {
  const int64_t own = own_stamp(channel, d, n);
  const int64_t t = own > 0 ? own : receive_time;
  const std::string_view host = host_of_instance(sender);
  auto h = c.hosts.find(host);
  if (h == c.hosts.end()) h = c.hosts.emplace(std::string(host), HostStream{}).first;
  HostStream& s = h->second;
  auto q = c.senders.find(sender);
  if (q == c.senders.end()) q = c.senders.emplace(std::string(sender), SenderStream{}).first;
  if (own > 0 && own < q->second.last_stamp) c.backwards = true;
  if (own > 0) q->second.last_stamp = own;
  if (s.events++ == 0)
    s.first = t;
  else
    c.max_gap = std::max(c.max_gap, t - s.last);
  s.last = std::max(s.last, t);
  if (c.events++ == 0) {
    c.first = t;
    c.first_host = host;
  }
  if (host == c.first_host) c.last = std::max(c.last, t);
  if (n >= 8) c.fingerprints.insert(static_cast<uint64_t>(wire_fingerprint(d)));
  if (n >= 16 && find_channel(channel)) {
    const uint64_t before = q->second.seq.missing();
    q->second.seq.observe(wire_fingerprint(d + 8));
    c.missing += q->second.seq.missing() - before;
  }
}

// What the message says, for the checks that read contents.
void scan_contents(const std::string& channel, const uint8_t* d, size_t n, EpisodeScan& scan, EpisodeAudit& a) {
  if (channel == channel::kCommand) {
    // The command records the authority its servo acted under: motion under HOLD/REVOKED
    // means clutch periods (or faults) were turned into actions.
    joint_command_t m;
    if (!decode_only(d, n, m) && m.mode == joint_command_t::MODE_POSITION) {
      if (m.authority_state == authority_t::STATE_HOLD || m.authority_state == authority_t::STATE_REVOKED) ++scan.relabelled;
      if (scan.motion_commands++ % 10 == 0) {
        double v2 = 0;
        for (double v : m.velocity) v2 += v * v;
        a.action_speed.push_back(std::sqrt(v2));
      }
    }
  } else if (channel == channel::kState) {
    follower_state_t m;
    if (!decode_only(d, n, m) && m.mode == follower_state_t::MODE_FOLLOWING && m.trace.utime_acquire > 0)
      scan.latency_us.add(static_cast<double>(m.trace.utime_state - m.trace.utime_acquire));
  } else if (channel == channel::kCalibration) {
    calibration_t m;
    if (!decode_only(d, n, m)) a.calibration_epochs.insert(m.epoch);
  } else if (channel == channel::kTarget) {
    target_t m;
    if (!decode_only(d, n, m) && m.clutch_engaged) {
      a.calibration_epochs.insert(m.calibration_epoch);
      ++scan.engaged_targets;
      scan.saturated_targets += m.saturated;
    }
  } else if (channel == channel::kPlan) {
    plan_status_t m;
    if (!decode_only(d, n, m)) {
      const bool leading = m.state == plan_status_t::STATE_PLANNING || m.state == plan_status_t::STATE_EXECUTING ||
                           m.state == plan_status_t::STATE_PAUSED;
      scan.planned_segments += leading && !scan.planner_leading;
      scan.planner_leading = leading;
    }
  } else if (channel == channel::kDevice) {
    scan.device_while_planned += scan.planner_leading;
  } else if (channel == channel::kTask && a.seed < 0) {
    task_state_t m;
    if (!decode_only(d, n, m) && !m.episode_id.empty()) a.seed = m.seed;
  } else if (channel == channel::kWatchdog) {
    ++a.watchdog_events;
  }
}

// false when the log cannot be opened. A truncated log is scanned up to where it ends.
bool scan_log(const std::string& path, EpisodeScan& scan, EpisodeAudit& a) {
  lcm::LogFile log(path, "r");
  if (!log.good()) return false;
  while (const lcm::LogEvent* e = log.readNextEvent()) {
    const auto [d, n] = inner_message(e->data, static_cast<size_t>(e->datalen));  // a sealed log's inner messages
    SealedView v;
    const std::string_view sender =
        parse_sealed(static_cast<const uint8_t*>(e->data), static_cast<size_t>(e->datalen), v) ? std::string_view() : v.sender;
    scan_timing(scan.ch[e->channel], e->channel, sender, d, n, e->timestamp);
    scan_contents(e->channel, d, n, scan, a);
  }
  return true;
}

// Duration on one clock: the follower state's own stamps (host clock), else the receive times.
double episode_duration_s(const EpisodeScan& scan) {
  if (scan.has(channel::kState)) {
    const ChannelScan& s = scan.ch.at(channel::kState);
    return (s.last - s.first) * 1e-6;
  }
  int64_t t0 = 0, t1 = 0;
  for (const auto& [name, c] : scan.ch) {
    if (t0 == 0 || c.first < t0) t0 = c.first;
    t1 = std::max(t1, c.last);
  }
  return (t1 - t0) * 1e-6;
}

// The manifest beside the log: present, readable, and counting the events the log holds.
// The clocks the episode's stamps were on (tether-logger's "clocks"; a manifest without them is
// from one host). A host never measured blocks; one measured only part of the time, too loosely,
// or across a step excludes.
void check_clocks(const nlohmann::json& m, const AuditRules& rules, EpisodeAudit& a) {
  if (!m.contains("clocks")) return;
  for (const auto& h : m["clocks"].value("remote_hosts", nlohmann::json::array())) {
    const std::string host = h.value("host", "?");
    const int64_t messages = h.value("messages", int64_t{0}), unmeasured = h.value("unmeasured_messages", int64_t{0});
    if (messages <= 0) continue;
    a.remote_hosts.push_back(host);
    const double unc_ms = h.value("worst_uncertainty_us", 0.0) * 1e-3;
    a.clock_uncertainty_ms = std::max(a.clock_uncertainty_ms, unc_ms);
    char b[160];
    if (unmeasured == messages) {
      a.blockers.push_back("clock_unmeasured:" + host);
      continue;
    }
    if (unmeasured > 0) {
      std::snprintf(b, sizeof b, "clock of %s unmeasured for %lld of %lld messages", host.c_str(),
                    static_cast<long long>(unmeasured), static_cast<long long>(messages));
      a.exclusions.push_back(b);
    }
    if (unc_ms > rules.max_clock_uncertainty_s * 1e3) {
      std::snprintf(b, sizeof b, "clock of %s known to +-%.1f ms > %.0f ms", host.c_str(), unc_ms,
                    rules.max_clock_uncertainty_s * 1e3);
      a.exclusions.push_back(b);
    }
    if (h.value("steps", int64_t{0}) > 0) a.exclusions.push_back("clock step on " + host + " during the episode");
  }
}

void check_manifest(const std::string& path, const EpisodeScan& scan, const AuditRules& rules, EpisodeAudit& a) {
  const std::string manifest_path = path.substr(0, path.size() - 7) + ".manifest.json";
  std::ifstream in(manifest_path);
  const auto m = in ? nlohmann::json::parse(in, nullptr, false) : nlohmann::json(nlohmann::json::value_t::discarded);
  if (m.is_discarded()) {
    a.blockers.push_back("missing_manifest");
    return;
  }
  a.outcome = m.value("outcome", "unknown");
  a.failure_reason = m.value("failure_reason", "");
  for (const auto& l : m.value("labels", nlohmann::json::array())) a.labels.push_back(l.value("label", ""));
  a.interventions = static_cast<int>(m.value("interventions", nlohmann::json::array()).size());
  bool agrees = m["channels"].size() == scan.ch.size();
  for (const auto& [name, c] : scan.ch)
    if (!m["channels"].contains(name) || m["channels"][name].value("events", 0ull) != c.events) agrees = false;
  if (!agrees) a.blockers.push_back("manifest_mismatch");
  check_clocks(m, rules, a);
}

// Per channel: required streams, schema, stamp order, gaps against the channel's max age, seq gaps.
void check_streams(const EpisodeScan& scan, const AuditRules& rules, EpisodeAudit& a) {
  for (const auto& req : rules.required_channels)
    if (scan.events(req) == 0) a.blockers.push_back("missing_stream:" + req);
  double worst_ratio = 0;
  for (const auto& [name, c] : scan.ch) {
    const ChannelSpec* spec = find_channel(name);
    if (!spec) continue;
    for (uint64_t fp : c.fingerprints)
      if (fp != static_cast<uint64_t>(spec->fingerprint())) {
        a.blockers.push_back("schema_mismatch:" + name);
        break;
      }
    if (c.backwards) a.blockers.push_back("non_monotonic_stamps:" + name);
    const double gap_s = c.max_gap * 1e-6;
    // The gap that came closest to its channel's max age (a 1 s gap in a 1 Hz record is fine,
    // 0.5 s of missing state is not).
    if (spec->max_age_s > 0 && gap_s / spec->max_age_s > worst_ratio) {
      worst_ratio = gap_s / spec->max_age_s;
      a.max_gap_s = gap_s;
      a.max_gap_channel = name;
    }
    if (spec->max_age_s > 0 && c.events > 1 && gap_s > spec->max_age_s * 2) {
      a.blockers.push_back("gap:" + name);  // twice its max age: the stream was dead
    } else if (spec->max_age_s > 0 && c.events > 1 && gap_s > spec->max_age_s) {
      char b[128];
      std::snprintf(b, sizeof b, "gap %s %.3f s > max age %.3f s", name.c_str(), gap_s, spec->max_age_s);
      a.exclusions.push_back(b);  // the acceptance rule: kept, excluded
    }
    if (c.missing > 0) a.warnings.push_back(std::to_string(c.missing) + " " + name + " samples missing (seq gaps)");
  }
}

// Raw, mapped and sent tell one story: one target per device sample with a pose, commands
// whenever there are targets, one calibration epoch, and no clutch period turned into motion.
void check_consistency(const EpisodeScan& scan, EpisodeAudit& a) {
  if (a.calibration_epochs.size() > 1) a.blockers.push_back("mixed_calibration_epochs");
  if (scan.has(channel::kDevice) && scan.has(channel::kTarget)) {
    const double dev = static_cast<double>(scan.events(channel::kDevice) - static_cast<uint64_t>(scan.device_while_planned)),
                 tgt = static_cast<double>(scan.events(channel::kTarget));
    if (std::abs(dev - tgt) > 0.05 * dev + 5) a.blockers.push_back("raw_mapped_inconsistent");
  }
  if (scan.events(channel::kTarget) > 0 && scan.events(channel::kCommand) == 0) a.blockers.push_back("mapped_without_commands");
  a.saturated_fraction =
      scan.engaged_targets ? static_cast<double>(scan.saturated_targets) / static_cast<double>(scan.engaged_targets) : 0;
  if (scan.relabelled > 0) a.blockers.push_back("clutch_relabelled");
}

// The acceptance rules: an episode that breaks one is kept and excluded, not blocked.
void check_acceptance(const EpisodeScan& scan, const AuditRules& rules, EpisodeAudit& a) {
  if (scan.has(channel::kCommand)) {
    const auto& c = scan.ch.at(channel::kCommand);
    a.command_rate_hz = c.last > c.first ? (c.events - 1) * 1e6 / static_cast<double>(c.last - c.first) : 0;
    const double nominal = find_channel(channel::kCommand)->nominal_rate_hz;
    if (a.command_rate_hz < rules.min_command_rate_fraction * nominal) {
      char b[96];
      std::snprintf(b, sizeof b, "command_rate %.1f Hz < %.0f%% of %.0f Hz", a.command_rate_hz,
                    100 * rules.min_command_rate_fraction, nominal);
      a.exclusions.push_back(b);
    }
  }
  a.p99_latency_ms = scan.latency_us.p99() * 1e-3;
  if (scan.latency_us.count() > 0 && a.p99_latency_ms > rules.max_p99_latency_s * 1e3) {
    char b[96];
    std::snprintf(b, sizeof b, "p99 acquire->state %.1f ms > %.0f ms", a.p99_latency_ms, rules.max_p99_latency_s * 1e3);
    a.exclusions.push_back(b);
  }
}

// What a reviewer should know that blocks nothing: the outcome, labels, interventions.
void add_outcome_warnings(EpisodeAudit& a) {
  if (a.outcome != "success" && !a.outcome.empty())
    a.warnings.push_back("outcome " + a.outcome + (a.failure_reason.empty() ? "" : " (" + a.failure_reason + ")"));
  for (const auto& l : a.labels) a.warnings.push_back("label " + l);
  if (a.interventions) a.warnings.push_back(std::to_string(a.interventions) + " interventions");
  if (a.planned_segments)
    a.warnings.push_back(std::to_string(a.planned_segments) +
                         " planned motion segment(s) (tether-planner, labelled on TETHER_PLAN: not teleoperation)");
}

EpisodeAudit audit_episode(const std::string& path, const AuditRules& rules) {
  EpisodeAudit a;
  a.file = path;
  a.id = fs::path(path).stem().string();
  EpisodeScan scan;
  if (!scan_log(path, scan, a)) {
    a.blockers.push_back("unreadable_log");
    return a;
  }
  a.duration_s = episode_duration_s(scan);
  check_manifest(path, scan, rules, a);
  check_streams(scan, rules, a);
  a.planned_segments = scan.planned_segments;
  check_consistency(scan, a);
  check_acceptance(scan, rules, a);
  add_outcome_warnings(a);
  return a;
}

}  // namespace

bool AuditResult::has_blockers() const {
  if (!dataset_blockers.empty()) return true;
  for (const auto& e : episodes)
    if (!e.blockers.empty()) return true;
  return false;
}

AuditResult audit_folder(const std::string& folder, const std::string& split_path, const AuditRules& rules) {
  std::error_code ec;
  if (!fs::is_directory(folder, ec)) throw std::runtime_error(folder + ": not a folder");
  std::vector<std::string> files;
  for (const auto& e : fs::recursive_directory_iterator(folder))
    if (e.path().extension() == ".lcmlog" && e.path().filename().string().rfind("ep", 0) == 0) files.push_back(e.path().string());
  std::sort(files.begin(), files.end());
  if (files.empty()) throw std::runtime_error(folder + ": no episode files (ep*.lcmlog)");
  AuditResult r;
  for (const auto& f : files) r.episodes.push_back(audit_episode(f, rules));

  if (!split_path.empty()) {
    std::ifstream in(split_path);
    if (!in) throw std::runtime_error(split_path + ": cannot read the split file");
    const auto split = nlohmann::json::parse(in, nullptr, false);
    if (split.is_discarded() || !split.is_object())
      throw std::runtime_error(split_path + ": not a JSON object of split -> [episode ids]");
    std::map<std::string, std::set<std::string>> where;  // episode -> splits
    std::map<int64_t, std::set<std::string>> seed_where;
    std::map<std::string, int64_t> seed_of;
    for (const auto& e : r.episodes) seed_of[e.id] = e.seed;
    for (const auto& [name, ids] : split.items())
      for (const auto& id : ids) {
        where[id.get<std::string>()].insert(name);
        auto s = seed_of.find(id.get<std::string>());
        if (s != seed_of.end() && s->second >= 0) seed_where[s->second].insert(name);
      }
    for (const auto& [id, splits] : where)
      if (splits.size() > 1) r.dataset_blockers.push_back("split_leakage:" + id);
    for (const auto& [seed, splits] : seed_where)
      if (splits.size() > 1) r.dataset_blockers.push_back("near_duplicate_leakage:seed_" + std::to_string(seed));
  }
  return r;
}

nlohmann::json AuditResult::to_json() const {
  nlohmann::json j;
  j["dataset_blockers"] = dataset_blockers;
  int retained = 0, successes = 0;
  for (const auto& e : episodes) {
    retained += !e.excluded();
    successes += e.outcome == "success";
    j["episodes"].push_back({{"id", e.id},
                             {"file", e.file},
                             {"seed", e.seed},
                             {"outcome", e.outcome},
                             {"failure_reason", e.failure_reason},
                             {"duration_s", e.duration_s},
                             {"command_rate_hz", e.command_rate_hz},
                             {"p99_acquire_to_state_ms", e.p99_latency_ms},
                             {"remote_hosts", e.remote_hosts},
                             {"clock_uncertainty_ms", e.clock_uncertainty_ms},
                             {"max_gap_s", e.max_gap_s},
                             {"max_gap_channel", e.max_gap_channel},
                             {"calibration_epochs", e.calibration_epochs},
                             {"watchdog_events", e.watchdog_events},
                             {"blockers", e.blockers},
                             {"warnings", e.warnings},
                             {"exclusions", e.exclusions},
                             {"excluded", e.excluded()}});
  }
  j["attempted"] = episodes.size();
  j["retained"] = retained;
  j["successes"] = successes;
  j["has_blockers"] = has_blockers();
  return j;
}

std::string AuditResult::to_text() const {
  std::ostringstream o;
  int retained = 0;
  for (const auto& e : episodes) {
    retained += !e.excluded();
    o << e.id << " (" << (e.outcome.empty() ? "?" : e.outcome) << ", " << e.duration_s << " s, seed " << e.seed
      << "): " << (e.excluded() ? "EXCLUDED" : "ok") << "\n";
    for (const auto& b : e.blockers) o << "  BLOCKER " << b << "\n";
    for (const auto& x : e.exclusions) o << "  excluded: " << x << "\n";
    for (const auto& w : e.warnings) o << "  warning: " << w << "\n";
  }
  for (const auto& b : dataset_blockers) o << "BLOCKER " << b << "\n";
  o << episodes.size() << " attempted, " << retained << " retained, " << (has_blockers() ? "BLOCKERS found" : "no blockers")
    << "\n";
  return o.str();
}

}  // namespace tether

namespace tether {

void write_collection_report(const AuditResult& r, const std::string& dir) {
  fs::create_directories(dir);
  int retained = 0, successes = 0, interventions = 0, watchdog = 0;
  double max_gap = 0;
  std::string max_gap_where;
  std::set<int64_t> epochs;
  std::map<std::string, int> exclusion_reasons, missing_streams;
  plot::Series ok{"success", {}, {}}, failed{"failure", {}, {}}, actions{"retained episodes", {}, {}};
  for (const auto& e : r.episodes) {
    retained += !e.excluded();
    successes += e.outcome == "success";
    interventions += e.interventions;
    watchdog += e.watchdog_events;
    epochs.insert(e.calibration_epochs.begin(), e.calibration_epochs.end());
    if (e.max_gap_s > max_gap) {
      max_gap = e.max_gap_s;
      max_gap_where = e.id + " " + e.max_gap_channel;
    }
    for (const auto& b : e.blockers) {
      ++exclusion_reasons[b.substr(0, b.find(':'))];
      if (b.rfind("missing_stream:", 0) == 0) ++missing_streams[b.substr(15)];
    }
    for (const auto& x : e.exclusions) ++exclusion_reasons[x.substr(0, x.find(' '))];
    (e.outcome == "success" ? ok : failed).y.push_back(e.duration_s);
    if (!e.excluded()) actions.y.insert(actions.y.end(), e.action_speed.begin(), e.action_speed.end());
  }
  plot::histogram_png(dir + "/durations.png", "Episode durations", "duration [s]", {ok, failed}, 30);
  plot::histogram_png(dir + "/actions.png", "Commanded joint speed (every 10th motion command)", "|qdot| [rad/s]", {actions}, 40);

  std::ofstream md(dir + "/collection_report.md");
  md << "# Collection report\n\n";
  md << "| | |\n|---|---|\n";
  md << "| episodes attempted | " << r.episodes.size() << " |\n| retained | " << retained << " |\n| successes | " << successes
     << " |\n| interventions | " << interventions << " |\n| watchdog events | " << watchdog << " |\n";
  md << "| calibration epochs | ";
  for (auto ep : epochs) md << ep << " ";
  md << "|\n| largest gap (relative to its channel's max age) | " << max_gap << " s (" << max_gap_where << ") |\n";
  md << "| dataset blockers | " << (r.dataset_blockers.empty() ? "none" : "");
  for (const auto& b : r.dataset_blockers) md << b << " ";
  md << "|\n\n";
  md << "## Exclusion reasons\n\n";
  if (exclusion_reasons.empty()) md << "none\n";
  for (const auto& [why, n] : exclusion_reasons) md << "- " << why << ": " << n << "\n";
  md << "\n## Missing streams\n\n";
  if (missing_streams.empty()) md << "none\n";
  for (const auto& [ch, n] : missing_streams) md << "- " << ch << ": " << n << " episodes\n";
  md << "\n## Episodes\n\n| episode | seed | outcome | duration [s] | command rate [Hz] | p99 latency [ms] | saturated | status "
        "|\n"
        "|---|---|---|---|---|---|---|---|\n";
  char b[256];
  for (const auto& e : r.episodes) {
    std::snprintf(b, sizeof b, "| %s | %lld | %s | %.1f | %.1f | %.1f | %.0f%% | %s |\n", e.id.c_str(),
                  static_cast<long long>(e.seed), e.outcome.c_str(), e.duration_s, e.command_rate_hz, e.p99_latency_ms,
                  100 * e.saturated_fraction, e.excluded() ? "excluded" : "retained");
    md << b;
  }
  md << "\n![durations](durations.png)\n\n![actions](actions.png)\n";
  if (!md) throw std::runtime_error("cannot write " + dir + "/collection_report.md");
}

}  // namespace tether

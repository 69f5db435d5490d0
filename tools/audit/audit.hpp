#pragma once
// Read-only audit of an episodes folder (what tether-logger wrote). The logs are authoritative;
// manifests are checked against them. Per episode:
//   blockers (the episode must not be trained on, or the folder is broken):
//     missing_manifest, manifest_mismatch, missing_stream:<CH>, schema_mismatch:<CH>,
//     mixed_calibration_epochs, gap:<CH> (longer than the channel's max age while the stream
//     runs), non_monotonic_stamps:<CH>, clutch_relabelled (motion commands while authority was
//     HOLD/REVOKED: clutch periods must stay states, not become zero actions),
//     raw_mapped_inconsistent (targets are not one per device sample), mapped_without_commands
//     clock_unmeasured:<host> (a host whose messages are in the episode and whose clock was never
//     measured against this one),
//   acceptance rules (kept, marked excluded with the reason): command rate under 84% of nominal
//   (ALOHA's 42-of-50 Hz), p99 acquire->state latency over budget, a gap over the channel's max
//   age (over twice it is a blocker)
//   warnings: failure outcome, labels, interventions, samples missing (seq gaps)
// Across episodes, with a split file: split_leakage:<id> (an episode in two splits) and
// near_duplicate_leakage:<seed> (the same scene seed in two splits).
#include <map>
#include <nlohmann/json.hpp>
#include <set>
#include <string>
#include <vector>

namespace tether {

struct AuditRules {
  double min_command_rate_fraction = 0.84;  // of the channel table's nominal rate
  double max_p99_latency_s = 0.05;          // [s] acquire->state
  // [s] a remote host's clock (the manifest's "clocks", tether-clock's estimate) known no better
  // than this in the episode: excluded. Never measured: a blocker (its stamps are not evidence).
  double max_clock_uncertainty_s = 0.01;
  std::vector<std::string> required_channels = {"TETHER_DEVICE", "TETHER_TARGET", "TETHER_COMMAND",
                                                "TETHER_STATE",  "TETHER_TASK",   "TETHER_AUTHORITY"};
};

struct EpisodeAudit {
  std::string id, file, outcome, failure_reason;
  int64_t seed = -1;
  double duration_s = 0, command_rate_hz = 0, p99_latency_ms = 0;
  double clock_uncertainty_ms = 0;  // the worst of any remote host's clock in the episode (0: one host)
  std::vector<std::string> remote_hosts;
  double max_gap_s = 0;         // the gap closest to its channel's max age ...
  std::string max_gap_channel;  // ... and its channel
  std::set<int64_t> calibration_epochs;
  int watchdog_events = 0, interventions = 0;
  int64_t planned_segments = 0;      // stretches tether-planner led (TETHER_PLAN), labelled, not teleoperation
  double saturated_fraction = 0;     // targets flagged saturated / targets while engaged
  std::vector<double> action_speed;  // |commanded joint velocity| [rad/s], every 10th motion command
  std::vector<std::string> labels, blockers, warnings, exclusions;
  bool excluded() const { return !blockers.empty() || !exclusions.empty(); }
};

struct AuditResult {
  std::vector<EpisodeAudit> episodes;
  std::vector<std::string> dataset_blockers;  // split leakage
  bool has_blockers() const;
  nlohmann::json to_json() const;
  std::string to_text() const;
};

// Audits every episode file (epNNNNNN*.lcmlog) under folder; split_path may be "" (JSON:
// {"train": [ids], "valid": [ids], ...}). Throws std::runtime_error for a folder without episodes.
AuditResult audit_folder(const std::string& folder, const std::string& split_path, const AuditRules& rules);

// The one-page collection report: DIR/collection_report.md with durations.png and actions.png.
void write_collection_report(const AuditResult& r, const std::string& dir);

}  // namespace tether

#pragma once
// Process replay: what a live tether-mapper and tether-servo produce from recorded inputs,
// compared field by field with what the recording says they produced.
//   targets  (TETHER_TARGET):  matched by trace.device_seq
//   commands (TETHER_COMMAND): matched by trace.device_seq, the last command per sample
// with the tolerances below (tools/replay/README.md says why each is what it is).
#include <map>
#include <string>
#include <vector>

#include <tether/all_types.hpp>

namespace tether {

struct ReplayTolerances {
  double target_position_m = 1e-6;  // the mapper is a function of its inputs (device-clock filter)
  double target_rotation_rad = 1e-6;
  double command_position_rad = 0.02;  // the servo integrates on its own 500 Hz clock: replay jitter
  double command_gripper = 0.02;
  double min_matched_fraction = 0.95;        // of recorded samples that must be matched in the replay
  double max_mode_mismatch_fraction = 0.02;  // commands whose mode differs (a grant or revoke lands a tick earlier or later)
};

struct ReplayOutputs {
  std::map<int64_t, target_t> targets;          // by device_seq (last wins)
  std::map<int64_t, joint_command_t> commands;  // by device_seq (last wins)
  void add(const std::string& channel, const void* data, size_t size);
  static ReplayOutputs from_log(const std::string& path);  // throws
};

struct ReplayField {
  std::string field;
  size_t compared = 0, over = 0;
  double worst = 0, tolerance = 0;
  bool pass = true;
  std::string note;
};

struct ReplayComparison {
  std::vector<ReplayField> fields;
  bool pass() const;
  std::string table() const;
};

// What a log says, independent of when it was written: SHA-256 over every event's channel and
// payload in order, skipping channels that match `skip` (by default the heartbeats, which carry
// CPU times and wall stamps) and ignoring the log's receive stamps. Two lockstep runs of the same
// seeds give the same digest; so must a refactoring that keeps behaviour (tether-replay digest).
struct LogDigest {
  std::string sha256;  // hex
  int64_t events = 0, skipped = 0;
};
LogDigest digest_log(const std::string& path, const std::string& skip = "TETHER_HEARTBEAT");  // throws

ReplayComparison compare_replay(const ReplayOutputs& recorded, const ReplayOutputs& replayed, const ReplayTolerances& tol = {});

}  // namespace tether

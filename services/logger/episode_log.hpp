#pragma once
// The logger's bookkeeping, with no threads and no clock: which file an event belongs to, and
// what the manifest of each episode says (per-channel counts, sequence gaps, first/last
// stamps, fingerprints, calibration epochs, labels, interventions, outcome). The node feeds it
// events in arrival order and does the I/O.
#include <cstdint>
#include <map>
#include <set>
#include <string>
#include <vector>

#include <nlohmann/json_fwd.hpp>

#include "common/clock.hpp"
#include "common/stats.hpp"

namespace tether {

struct ChannelLog {
  uint64_t events = 0;
  uint64_t bytes = 0;
  int64_t first_utime = 0, last_utime = 0;    // LCM receive time [us, wall clock]
  std::map<uint64_t, uint64_t> fingerprints;  // wire fingerprint -> count
  SeqTracker seq;                             // Tether types carry seq right after the fingerprint
};

// What the logger knew of the sending host's clock when a message from another host arrived
// (common/host_clocks.hpp): the manifest's "clocks" say, per episode and host, how it was
// measured, the worst uncertainty, and how many messages came while it was not measured.
struct ClockNote {
  std::string host;            // "" = this host
  bool measured = false;       // a valid, fresh estimate related it to this host's clock
  double uncertainty_us = 0;   // of that estimate, when measured
  double offset_us = 0;        // host - reference
  std::string method;          // "exchange", "chrony", "ptp"; "" when never measured
  std::string reference_host;  // the host offsets are measured against
  int64_t steps = 0;           // clock steps the reference has seen on it
};

class EpisodeLog {
 public:
  EpisodeLog(std::string kind, std::string id, std::string session_id, std::string file);

  void add(const std::string& channel, const uint8_t* data, size_t size, int64_t utime);
  // Per-message facts the manifest needs (decoded by the node for the channels that carry them).
  void note_calibration_epoch(int64_t epoch) { calibration_epochs_.insert(epoch); }
  void note_robot(const std::string& robot) {
    if (!robot.empty()) robot_ = robot;
  }
  void note_device(const std::string& device) {
    if (!device.empty()) device_ = device;
  }
  bool knows_robot() const { return !robot_.empty(); }
  bool knows_device() const { return !device_.empty(); }
  // A message from another host, and how well its clock was known when it arrived.
  void note_clock(const ClockNote& c);
  void set_hosts(std::string own_host) { own_host_ = std::move(own_host); }
  void note_label(int64_t utime, const std::string& source, const std::string& label);
  void note_intervention(int64_t utime, bool start, const std::string& source);
  void finish(const std::string& outcome, const std::string& failure_reason, int64_t failure_onset_utime);

  nlohmann::json manifest(const std::string& software_version, uint64_t dropped_by_logger, const std::string& writer_error) const;
  const std::string& file() const { return file_; }
  const std::string& id() const { return id_; }
  uint64_t events() const { return events_; }

 private:
  struct HostClock {
    int64_t messages = 0, unmeasured = 0, steps_first = -1, steps_last = 0;
    double worst_uncertainty_us = 0, offset_us = 0;
    std::string method, reference_host;
  };
  std::string own_host_;
  std::map<std::string, HostClock> clocks_;
  std::string kind_, id_, session_id_, file_;
  std::map<std::string, ChannelLog> channels_;
  std::set<int64_t> calibration_epochs_;
  std::string robot_, device_;
  struct Label {
    int64_t utime;
    std::string source, label;
  };
  struct Intervention {
    int64_t utime;
    bool start;
    std::string source;
  };
  std::vector<Label> labels_;
  std::vector<Intervention> interventions_;
  std::string outcome_ = "unknown", failure_reason_;
  int64_t failure_onset_ = 0;
  uint64_t events_ = 0;
};

// "DIR/NAME.lcmlog", or "DIR/NAME.1.lcmlog", ... : the first name not already taken, so a
// restart never overwrites anything.
std::string free_log_name(const std::string& dir, const std::string& name);

}  // namespace tether

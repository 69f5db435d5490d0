#pragma once
// Per-stage latency from recorded logs, reconstructed from the trace stamps every message
// carries (never from LCM's receive time): acquire->mapped (TETHER_TARGET), mapped->command
// (TETHER_COMMAND while moving under authority), command->state and acquire->state (TETHER_STATE
// while following). Those are ages: every command and state counts, so a command the servo's
// timer sends between two device samples carries the older sample's trace, and at a 90 Hz device
// the age runs up to a sample period. acquire->first command and acquire->first state count
// each device sample once, at the first command or state that carries it: how long new input
// takes to reach the arm (the pipeline's latency, not the device's sample-and-hold). Each for all samples and split into
// stationary and moving segments (arm joint speed over 0.05 rad/s), plus per-channel effective rates, receive jitter and seq
// gaps.
//
// Across hosts (issue 23): a sample from the operator's host reaches the robot's processes with its
// stamps already read onto the robot's clock, each made older by the offset's uncertainty (the
// loop's conservative age). Here a stage that starts at such a sample's acquire stamp is measured
// instead from the raw stamp (TETHER_DEVICE) through the recorded offset (TETHER_CLOCK): the best
// estimate, with the offset's uncertainty reported beside it; a sample whose host's clock was not
// measured is not timing evidence and is counted, not measured.
#include <map>
#include <optional>
#include <set>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "common/host_clocks.hpp"
#include "common/stats.hpp"

namespace tether {

// Rates and receive jitter are computed within each file (files are separate spans of time).
struct ChannelRate {
  uint64_t events = 0;
  StreamingStats intervals_us;  // receive intervals within a file
  double active_s = 0;          // sum over files of the channel's span
  int64_t file_first = 0, file_last = 0;
  bool in_file = false;
  std::map<std::string, SeqTracker, std::less<>> seq;  // per sender instance: each counts its own
  uint64_t seq_missing() const;
  double rate_hz() const { return active_s > 0 ? static_cast<double>(intervals_us.count()) / active_s : 0.0; }
};

// A stage whose two stamps were taken on different hosts.
struct CrossHostStage {
  std::string hosts;              // "operator->robot"
  StreamingStats uncertainty_us;  // the offset's, per sample: the stage is known to +- this
  uint64_t unmeasured = 0;        // samples from a host whose clock was not measured (left out)
};

struct LatencyReport {
  // stage -> segment ("all", "stationary", "moving") -> microseconds
  std::map<std::string, std::map<std::string, StreamingStats>> stages;
  std::map<std::string, ChannelRate> channels;
  std::map<std::string, CrossHostStage> cross_host;  // stage -> its hosts and clock uncertainty
  std::vector<double> e2e_t_s, e2e_ms;               // acquire->state over time (every 10th state)
  uint64_t files = 0, events = 0, undecodable = 0;

  nlohmann::json to_json() const;
  std::string to_text() const;
};

class LatencyAnalyzer {
 public:
  static constexpr double kMovingJointSpeed = 0.05;  // [rad/s]
  // Throws std::runtime_error("<path>: ...") when a file cannot be read as an LCM log.
  void add_log(const std::string& path);
  // Every *.lcmlog under a folder (sorted), or the file itself.
  void add_path(const std::string& path);
  const LatencyReport& report();
  // The raw samples of a stage in ms (for histograms; at most kMaxSamples per stage kept).
  std::vector<double> samples_ms(const std::string& stage) const;
  static constexpr size_t kMaxSamples = 2'000'000;

 private:
  void add(const std::string& stage, double us);
  // A stage from a sample's acquire stamp to end_us (a stamp of msg_host's clock): from the raw
  // stamp through the recorded offset when the sample came from another host. The value [us], or
  // nullopt: left out (that host's clock was not measured).
  std::optional<double> add_from_acquire(const std::string& stage, const trace_t& trace, int64_t end_us,
                                         std::string_view msg_host);
  std::optional<HostClocks> clocks_;  // the reference's view, from the log's TETHER_CLOCK
  struct RemoteSample {
    std::string host;
    int64_t utime_acquire;  // on that host's clock, as sent
  };
  // device_seq -> the raw sample and the host that took it, in two generations so memory stays bounded
  // over hours of logs: the newest kSampleGeneration samples at least are always found (a trace
  // names a sample a few periods old, perhaps in the previous episode's file).
  std::map<int64_t, RemoteSample> remote_samples_, older_remote_samples_;
  static constexpr size_t kSampleGeneration = 65536;
  void remember_remote_sample(int64_t device_seq, std::string_view host, int64_t utime_acquire);
  const RemoteSample* remote_sample(int64_t device_seq) const;
  LatencyReport report_;
  std::map<std::string, std::vector<double>> samples_ms_;
  bool moving_ = false;
  std::vector<std::pair<int64_t, double>> e2e_;
  uint64_t states_ = 0;
  // (device_seq, utime_acquire) of the samples already counted: the pair is unique across files.
  std::set<std::pair<int64_t, int64_t>> first_command_seen_, first_state_seen_;
};

}  // namespace tether

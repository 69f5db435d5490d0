#pragma once
// tether-logger: records every channel (include/exclude regexes) into LCM event-log files that
// lcm-logplayer and lcm::LogFile read. One file per episode (TETHER_EPISODE start .. stop/abort)
// and session files for the time between, each with a JSON manifest beside it. The bus thread
// only copies events into a bounded queue; a writer thread writes and flushes. Drops are
// counted (heartbeat and manifest), never silent; a write failure (full disk, unwritable
// folder) stops recording cleanly, reports ERROR and asks the authority to revoke.
#include <atomic>
#include <condition_variable>
#include <deque>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "common/config.hpp"
#include "common/node.hpp"
#include "services/logger/episode_log.hpp"

namespace lcm {
class LogFile;
}

namespace tether {

struct LoggerOptions {
  std::string out_dir = "tether-logs";  // sessions go to <out_dir>/<session_id>/
  std::string session_id;               // default: UTC date-time and pid
  std::string include = ".*";           // channels to record (LCM regex)
  std::string exclude;                  // channels not to record (regex), e.g. "TETHER_CAMERA_.*"
  double flush_interval_s = 0.2;        // [s] data older than this is on disk
  int64_t recv_buf_bytes =
      4 << 20;  // [bytes] socket receive buffer asked of LCM (kernel caps it at net.core.rmem_max); 0 = LCM's default
  int64_t queue_events = 50000;  // bounded queue between the bus and the writer
  static LoggerOptions from(Config& cfg);
};

class LoggerNode final : public Node {
 public:
  explicit LoggerNode(LoggerOptions options);
  ~LoggerNode() override;
  std::string service_name() const override { return "logger"; }
  void setup(NodeContext& ctx) override;
  void on_shutdown(NodeContext& ctx) override;
  Health health() const override;
  const std::string& session_dir() const { return session_dir_; }
  // Blocks until everything queued so far is written and flushed (tests, shutdown).
  void sync();

 private:
  struct Item {
    std::string channel;
    std::vector<uint8_t> data;
    int64_t utime;
    ClockNote clock;  // a message from another host: its clock as this host knew it (host "" otherwise)
  };
  void on_event(const lcm::ReceiveBuffer* rb, const std::string& channel);
  void writer();
  void write_item(const Item& item);
  void open(const std::string& kind, const std::string& id);
  void close(const std::string& outcome, const std::string& reason, int64_t onset);
  void fail(const std::string& what);

  LoggerOptions options_;
  struct ExcludeFilter;  // the compiled exclude regex (<regex> stays in the .cpp)
  std::unique_ptr<ExcludeFilter> exclude_;
  std::string session_dir_;
  tether::BusSubscription* sub_ = nullptr;
  NodeContext* ctx_ = nullptr;  // the seal is checked on the runtime's thread, before queueing

  // Shared between the bus thread and the writer.
  mutable std::mutex mutex_;
  std::condition_variable wake_, idle_;
  static constexpr size_t kWakeBatch = 64;  // queued messages that wake the writer before its 20 ms timeout
  std::deque<Item> queue_;
  bool stop_ = false, busy_ = false;
  std::atomic<uint64_t> dropped_{0}, written_{0}, max_queue_{0};
  std::atomic<bool> failed_{false}, revoke_sent_{false};
  std::string error_;

  // Writer-thread only.
  std::thread thread_;
  std::unique_ptr<lcm::LogFile> file_;
  std::unique_ptr<EpisodeLog> log_;
  int64_t event_number_ = 0;
  int session_segment_ = 0;
  std::chrono::steady_clock::time_point last_flush_;
};

}  // namespace tether

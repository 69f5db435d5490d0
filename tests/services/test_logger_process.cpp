// tether-logger as a process: the same traffic as lcm-logger records, lcm-logplayer replays its
// files, kill -9 at full rate loses at most the unflushed tail, and a full disk stops recording
// cleanly with a REVOKE request while what was written stays readable.
#include <gtest/gtest.h>
#include <lcm/lcm-cpp.hpp>
#include <sys/mount.h>

#include <cerrno>
#include <cstring>
#include <functional>
#include <unistd.h>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <map>
#include <thread>

#include "common/channels.hpp"
#include "common/decode.hpp"
#include "common/runtime.hpp"
#include "tests/runtime/recorder.hpp"
#include "tests/support/process.hpp"
#include "tests/support/test_bus.hpp"

using namespace tether;
using namespace tether::testing;
namespace fs = std::filesystem;
using Steady = std::chrono::steady_clock;

namespace {

std::map<std::string, int> count_dir(const std::string& dir, std::vector<int64_t>* device_seqs = nullptr) {
  std::map<std::string, int> n;
  if (!fs::exists(dir)) return n;
  for (const auto& session : fs::recursive_directory_iterator(dir)) {
    if (session.path().extension() != ".lcmlog" && session.path().extension() != ".log") continue;
    lcm::LogFile log(session.path().string(), "r");
    while (const lcm::LogEvent* e = log.readNextEvent()) {
      ++n[e->channel];
      if (device_seqs && e->channel == channel::kDevice) {
        device_sample_t s;
        if (!decode_only(e->data, static_cast<size_t>(e->datalen), s)) device_seqs->push_back(s.seq);
      }
    }
  }
  return n;
}

// Sealed with the suite's key (TETHER_BUS_KEY), as tether-logger's own check demands.
struct Publisher {
  explicit Publisher(lcm::LCM& l)
      : lcm(l), bus(l, clock, load_bus_keys(bus_key_path_from_env()), process_instance_name("test", 1)) {}
  void device() {
    device_sample_t s{};
    s.seq = seq++;
    s.device_id = "blaster";
    s.pose.orientation[0] = 1;
    s.pose_valid = true;
    s.confidence = 1;
    bus.publish(channel::kDevice, s);
  }
  void episode(int8_t kind) {
    episode_event_t e{};
    e.kind = kind;
    e.episode_id = "ep000000";
    e.outcome = kind == episode_event_t::KIND_STOP ? episode_event_t::OUTCOME_SUCCESS : 0;
    bus.publish(channel::kEpisode, e);
  }
  // n device samples at `rate` Hz (paced in bursts so the loop stays cheap).
  void devices(int n, double rate, const std::function<bool()>& keep_going = {}) {
    const auto start = Steady::now();
    for (int i = 0; i < n && (!keep_going || keep_going()); ++i) {
      device();
      if (i % 20 == 19)
        std::this_thread::sleep_until(start + std::chrono::microseconds(static_cast<int64_t>((i + 1) * 1e6 / rate)));
    }
  }
  lcm::LCM& lcm;
  SystemClock clock;
  BusClient bus;
  int64_t seq = 0;
};

bool wait_heartbeat(lcm::LCM& lcm, BusRecorder& rec, const std::string& service, int ms) {
  const auto end = Steady::now() + std::chrono::milliseconds(ms);
  while (Steady::now() < end) {
    for (const auto& h : rec.decoded<heartbeat_t>(channel::kHeartbeat))
      if (h.service == service) return true;
    lcm.handleTimeout(20);
  }
  return false;
}

std::string tmp(const std::string& name) {
  const std::string d = "/tmp/tether_lp_" + name + "_" + std::to_string(getpid());
  fs::remove_all(d);
  fs::create_directories(d);
  return d;
}

}  // namespace

TEST(LoggerProcess, RecordsWhatLcmLoggerRecordsAndLcmLogplayerReplaysIt) {
  const std::string url = unique_test_lcm_url(), dir = tmp("side"), ref = dir + "/lcm-logger.log";
  auto lcm = open_lcm(url);
  BusRecorder rec(*lcm, channel::kHeartbeat);
  const pid_t ours = spawn({TETHER_LOGGER_BIN, "--lcm-url", url, "--out", dir + "/tether"});
  const pid_t theirs = spawn({"/usr/bin/lcm-logger", "--lcm-url=" + url, ref});
  ASSERT_TRUE(wait_heartbeat(*lcm, rec, "logger", 5000));
  std::this_thread::sleep_for(std::chrono::milliseconds(500));  // lcm-logger has no readiness signal
  Publisher pub(*lcm);
  pub.episode(episode_event_t::KIND_START);
  pub.devices(2000, 2000);
  pub.episode(episode_event_t::KIND_STOP);
  std::this_thread::sleep_for(std::chrono::milliseconds(1000));  // lcm-logger drops its queue on SIGINT: let it drain
  kill(theirs, SIGINT);
  kill(ours, SIGTERM);
  EXPECT_EQ(wait_exit(ours, 5000), 0);
  wait_exit(theirs, 5000);

  const auto a = count_dir(dir + "/tether");
  std::map<std::string, int> b;
  {
    lcm::LogFile log(ref, "r");
    ASSERT_TRUE(log.good());
    while (const lcm::LogEvent* e = log.readNextEvent()) ++b[e->channel];
  }
  EXPECT_EQ(a.at("TETHER_DEVICE"), 2000);
  EXPECT_EQ(b.at("TETHER_DEVICE"), 2000);
  EXPECT_EQ(a.at("TETHER_EPISODE"), b.at("TETHER_EPISODE"));
  std::printf("side by side: tether-logger %d / lcm-logger %d device events\n", a.at("TETHER_DEVICE"), b.at("TETHER_DEVICE"));

  // lcm-logplayer replays Tether's episode file onto another bus.
  std::string episode_file;
  for (const auto& f : fs::recursive_directory_iterator(dir + "/tether"))
    if (f.path().filename() == "ep000000.lcmlog") episode_file = f.path().string();
  ASSERT_FALSE(episode_file.empty());
  const std::string url2 = unique_test_lcm_url();
  auto lcm2 = open_lcm(url2);
  BusRecorder replayed(*lcm2, channel::kDevice);
  // Recorded speed (2 kHz): at -s 4 the 8 kHz burst can overflow the socket when the other core
  // is busy (seen once under ctest -j2).
  const pid_t player = spawn({"/usr/bin/lcm-logplayer", "-s", "1", "-l", url2, episode_file});
  const auto end = Steady::now() + std::chrono::seconds(10);
  while (replayed.messages().size() < 2000 && Steady::now() < end) lcm2->handleTimeout(20);
  wait_exit(player, 5000);
  EXPECT_EQ(replayed.messages().size(), 2000u);
}

TEST(LoggerProcess, KillNineMidEpisodeLosesAtMostTheUnflushedTail) {
  const std::string url = unique_test_lcm_url(), dir = tmp("kill9");
  std::ofstream(dir + "/logger.toml") << "[logger]\nflush_interval_s = 0.1\n";
  auto lcm = open_lcm(url);
  BusRecorder rec(*lcm, channel::kHeartbeat);
  const pid_t logger = spawn({TETHER_LOGGER_BIN, "--lcm-url", url, "--out", dir + "/out", "--config", dir + "/logger.toml"});
  ASSERT_TRUE(wait_heartbeat(*lcm, rec, "logger", 5000));
  Publisher pub(*lcm);
  pub.episode(episode_event_t::KIND_START);
  const auto kill_at = Steady::now() + std::chrono::milliseconds(1500);
  pub.devices(1'000'000, 2000, [&] { return Steady::now() < kill_at; });
  kill(logger, SIGKILL);
  const int64_t sent = pub.seq;
  EXPECT_EQ(wait_exit(logger, 3000), -SIGKILL);

  std::vector<int64_t> seqs;
  const auto n = count_dir(dir + "/out", &seqs);
  ASSERT_GT(n.at("TETHER_DEVICE"), 1000);
  for (size_t i = 0; i < seqs.size(); ++i) ASSERT_EQ(seqs[i], static_cast<int64_t>(i)) << "a gap before the tail";
  const int64_t lost = sent - static_cast<int64_t>(seqs.size());
  std::printf("kill -9 at 2 kHz with 0.1 s flushes: %lld of %lld events lost (the unflushed tail)\n",
              static_cast<long long>(lost), static_cast<long long>(sent));
  EXPECT_LE(lost, 2000 * 0.1 * 2 + 100) << "lost more than two flush intervals";
}

TEST(LoggerProcess, AFullDiskStopsRecordingCleanlyAndRequestsARevoke) {
  if (getuid() != 0) GTEST_SKIP() << "needs root to mount a 256 KiB tmpfs (deploy/run-tests runs as root)";
  const std::string dir = tmp("full");
  ASSERT_EQ(mount("tmpfs", dir.c_str(), "tmpfs", 0, "size=256k"), 0) << std::strerror(errno);
  struct Unmount {
    std::string d;
    ~Unmount() { umount2(d.c_str(), MNT_DETACH); }
  } unmount{dir};  // also when an assertion returns early
  const std::string url = unique_test_lcm_url();
  auto lcm = open_lcm(url);
  BusRecorder rec(*lcm, "TETHER_(HEARTBEAT|OPERATOR)");
  const pid_t logger = spawn({TETHER_LOGGER_BIN, "--lcm-url", url, "--out", dir});
  ASSERT_TRUE(wait_heartbeat(*lcm, rec, "logger", 5000));
  Publisher pub(*lcm);
  pub.episode(episode_event_t::KIND_START);
  pub.devices(6000, 3000);  // ~1.2 MB into 256 KiB
  const auto end = Steady::now() + std::chrono::seconds(3);
  bool stop_seen = false, error_seen = false;
  while (Steady::now() < end && !(stop_seen && error_seen)) {
    lcm->handleTimeout(20);
    for (const auto& e : rec.decoded<operator_event_t>(channel::kOperator))
      stop_seen = stop_seen || (e.kind == operator_event_t::KIND_STOP && e.source == "logger" &&
                                e.label.find("recording failed") != std::string::npos);
    for (const auto& h : rec.decoded<heartbeat_t>(channel::kHeartbeat))
      error_seen = error_seen || (h.service == "logger" && h.status == heartbeat_t::STATUS_ERROR);
  }
  EXPECT_TRUE(stop_seen) << "no REVOKE request (TETHER_OPERATOR stop from the logger)";
  EXPECT_TRUE(error_seen) << "the logger's heartbeat did not report ERROR";
  EXPECT_EQ(waitpid(logger, nullptr, WNOHANG), 0) << "the logger crashed";
  kill(logger, SIGTERM);
  EXPECT_EQ(wait_exit(logger, 5000), 0);
  std::vector<int64_t> seqs;
  const auto n = count_dir(dir, &seqs);
  std::printf("full disk: %zu of %lld events recorded and readable before the disk filled\n", seqs.size(),
              static_cast<long long>(pub.seq));
  EXPECT_GT(seqs.size(), 100u);
  EXPECT_LT(static_cast<int64_t>(seqs.size()), pub.seq);
  for (size_t i = 0; i < seqs.size(); ++i) ASSERT_EQ(seqs[i], static_cast<int64_t>(i));
}

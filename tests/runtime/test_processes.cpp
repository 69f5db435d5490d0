// The same ping/pong nodes as separate processes over UDP multicast (own port, ttl=0): the
// exchanged sequence equals the lockstep one, and real-time stamps are consistent across processes.
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>

#include <arpa/inet.h>
#include <fcntl.h>
#include <netinet/in.h>
#include <sys/socket.h>

#include <chrono>
#include <cstdio>
#include <fstream>
#include <thread>

#include "common/channels.hpp"
#include "common/process_spawn.hpp"
#include "common/runtime.hpp"
#include "common/transport/udpm_bus.hpp"
#include "tests/runtime/recorder.hpp"
#include "tests/support/pingpong.hpp"
#include "tests/support/process.hpp"
#include "tests/support/test_bus.hpp"

using namespace tether;
using namespace tether::testing;

namespace {

// Pumps the LCM instance until pred() holds or timeout.
template <class Pred>
bool pump_until(lcm::LCM& lcm, Pred pred, int timeout_ms) {
  const auto end = std::chrono::steady_clock::now() + std::chrono::milliseconds(timeout_ms);
  while (!pred()) {
    if (std::chrono::steady_clock::now() > end) return false;
    lcm.handleTimeout(10);
  }
  return true;
}

bool has_heartbeat_from(const BusRecorder& rec, const std::string& service) {
  for (const auto& h : rec.decoded<heartbeat_t>(channel::kHeartbeat))
    if (h.service == service) return true;
  return false;
}

// A pong process (it answers nothing: --count 0) on a test bus of its own, up and subscribed (its
// first heartbeat seen), with a recorder on the same bus.
struct PongProcess {
  std::string url = unique_test_lcm_url();
  std::unique_ptr<lcm::LCM> lcm = open_lcm(url);
  BusRecorder rec{*lcm};
  pid_t pid = spawn({TETHER_PINGPONG_BIN, "--role", "pong", "--lcm-url", url, "--count", "0"});
  bool up() {
    return pump_until(
        *lcm, [&] { return has_heartbeat_from(rec, "pong"); }, 5000);
  }
};

}  // namespace

// The exchange between two processes on the transport TETHER_TRANSPORT names (unset: direct).
static void ping_pong_matches_lockstep() {
  constexpr int64_t kPings = 100;
  constexpr uint64_t kSeed = 42;

  // Reference: the same nodes in lockstep.
  const auto expected = decode_channel<target_t>(lockstep_pingpong(kSeed, kPings), kPongChannel);
  ASSERT_EQ(expected.size(), static_cast<size_t>(kPings));

  const std::string url = unique_test_lcm_url();
  auto lcm = open_lcm(url);
  BusRecorder rec(*lcm);
  const pid_t pong = spawn({TETHER_PINGPONG_BIN, "--role", "pong", "--lcm-url", url, "--count", std::to_string(kPings)});
  ASSERT_GT(pong, 0);
  // The pong's first heartbeat means it has subscribed: only then start the ping.
  ASSERT_TRUE(pump_until(
      *lcm, [&] { return has_heartbeat_from(rec, "pong"); }, 5000))
      << "no heartbeat from pong on " << url << " (multicast not routed? run deploy/bus-check)";
  const pid_t ping = spawn({TETHER_PINGPONG_BIN, "--role", "ping", "--lcm-url", url, "--seed", std::to_string(kSeed), "--count",
                            std::to_string(kPings), "--period-us", "5000"});
  ASSERT_GT(ping, 0);
  const bool all = pump_until(
      *lcm, [&] { return rec.decoded<target_t>(kPongChannel).size() >= kPings; }, 10000);
  EXPECT_EQ(wait_exit(pong, 5000), 0);
  EXPECT_EQ(wait_exit(ping, 5000), 0);
  ASSERT_TRUE(all) << "received " << rec.decoded<target_t>(kPongChannel).size() << " of " << kPings;

  const auto got = rec.decoded<target_t>(kPongChannel);
  for (size_t i = 0; i < got.size(); ++i) {
    EXPECT_EQ(got[i].seq, expected[i].seq);
    EXPECT_EQ(got[i].trace.device_seq, expected[i].trace.device_seq);
    for (int k = 0; k < 3; ++k) EXPECT_EQ(got[i].tcp_target.position[k], expected[i].tcp_target.position[k]);
    for (int k = 0; k < 4; ++k) EXPECT_EQ(got[i].tcp_target.orientation[k], expected[i].tcp_target.orientation[k]);
    EXPECT_EQ(got[i].gripper_opening, expected[i].gripper_opening);
    // Host-clock stamps from two processes: mapped after acquired, within a generous second.
    const int64_t hop = got[i].trace.utime_mapped - got[i].trace.utime_acquire;
    EXPECT_GE(hop, 0) << i;
    EXPECT_LT(hop, kMicrosPerSecond) << i;
  }
  // Both processes said goodbye with a STOPPING heartbeat naming why.
  const auto stopping = [&] {
    int n = 0;
    for (const auto& h : rec.decoded<heartbeat_t>(channel::kHeartbeat)) n += h.status == heartbeat_t::STATUS_STOPPING;
    return n;
  };
  pump_until(
      *lcm, [&] { return stopping() >= 2; }, 2000);
  EXPECT_EQ(stopping(), 2);
}

TEST(Processes, PingPongOverUdpExchangesTheLockstepSequence) {
  ping_pong_matches_lockstep();
}

// The same through LCM's own receive thread (TETHER_TRANSPORT=lcm): the fallback transport works
// between processes, and the two transports are the same wire (the recorder here is lcm::LCM).
TEST(Processes, PingPongOverLcmsReceiveThreadExchangesTheSameSequence) {
  setenv("TETHER_TRANSPORT", "lcm", 1);
  ping_pong_matches_lockstep();
  unsetenv("TETHER_TRANSPORT");
}

// Datagrams the transport refuses (here LC03 fragments with impossible headers, which the
// kernel filter lets through) are counted in the node's heartbeat as bus.dropped.bad_header,
// and the node keeps running.
TEST(Processes, MalformedPacketsAreCountedInTheHeartbeatAndTheNodeRunsOn) {
  PongProcess p;
  ASSERT_TRUE(p.up());
  auto& lcm = p.lcm;
  auto& rec = p.rec;
  const pid_t pong = p.pid;
  const std::string& url = p.url;
  const int fd = socket(AF_INET, SOCK_DGRAM, 0);
  const unsigned char ttl = 0;
  setsockopt(fd, IPPROTO_IP, IP_MULTICAST_TTL, &ttl, sizeof ttl);
  const UdpmAddress a = parse_udpm_url(url);
  sockaddr_in to{};
  to.sin_family = AF_INET;
  to.sin_addr = a.group;
  to.sin_port = htons(a.port);
  // "LC03", seqno, msg_size 10, offset 0, fragment 5 of 2: impossible.
  const uint8_t bad[] = {0x4c, 0x43, 0x30, 0x33, 0, 0, 0, 1, 0, 0, 0, 10, 0, 0, 0, 0, 0, 5, 0, 2, 'X', 0, 1};
  for (int i = 0; i < 5; ++i) sendto(fd, bad, sizeof bad, 0, reinterpret_cast<sockaddr*>(&to), sizeof to);
  close(fd);
  auto dropped = [&] {
    int64_t n = 0;
    for (const auto& h : rec.decoded<heartbeat_t>(channel::kHeartbeat))
      for (size_t i = 0; i < h.counter_names.size(); ++i)
        if (h.service == "pong" && h.counter_names[i] == "bus.dropped.bad_header") n = h.counter_values[i];
    return n;
  };
  EXPECT_TRUE(pump_until(
      *lcm, [&] { return dropped() == 5; }, 3000))
      << "bus.dropped.bad_header = " << dropped();
  kill(pong, SIGTERM);
  EXPECT_EQ(wait_exit(pong, 3000), 0);
}

TEST(Processes, SigtermStopsANodeCleanlyWithAStoppingHeartbeat) {
  PongProcess p;
  ASSERT_TRUE(p.up());
  auto& lcm = p.lcm;
  auto& rec = p.rec;
  const pid_t pong = p.pid;
  kill(pong, SIGTERM);
  EXPECT_EQ(wait_exit(pong, 3000), 0);
  ASSERT_TRUE(pump_until(
      *lcm,
      [&] {
        for (const auto& h : rec.decoded<heartbeat_t>(channel::kHeartbeat))
          if (h.status == heartbeat_t::STATUS_STOPPING) return true;
        return false;
      },
      2000));
  const auto hbs = rec.decoded<heartbeat_t>(channel::kHeartbeat);
  EXPECT_NE(hbs.back().status_text.find("Terminated"), std::string::npos) << hbs.back().status_text;
  EXPECT_EQ(hbs.back().pid, pong);
}

TEST(Processes, BadFlagsExitNonZeroWithOneLine) {
  const pid_t p = spawn({TETHER_PINGPONG_BIN, "--role", "pong", "--lcm-url", "udpm://not-an-address:1"});
  EXPECT_EQ(wait_exit(p, 3000), 2);
}

// The one spawner (common/process_spawn.hpp) the supervisor, the benchmarks and these tests share.
TEST(Spawn, AChildGetsItsLogAndEnvironmentAndNoDescriptorOfItsParent) {
  const std::string dir = ::testing::TempDir();
  const std::string log = dir + "/spawn.log";
  std::remove(log.c_str());
  const int held = ::open("/dev/null", O_RDONLY);  // without CLOEXEC, as LCM opens its sockets
  ASSERT_GE(held, 3);
  tether::SpawnOptions o;
  o.log_path = log;
  o.environment = std::vector<std::string>{"ONLY=this", "PATH=/usr/bin:/bin"};
  const std::string script = "echo env=$ONLY home=${HOME:-unset}; [ -e /proc/self/fd/" + std::to_string(held) +
                             " ] && echo inherited || echo clean; echo oops >&2; exit 7";
  const pid_t pid = tether::spawn_process({"/bin/sh", "-c", script}, o);
  EXPECT_EQ(tether::wait_exit(pid, 5000), 7);
  ::close(held);
  std::ifstream in(log);
  const std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  EXPECT_NE(text.find("env=this home=unset"), std::string::npos) << text;
  EXPECT_NE(text.find("clean"), std::string::npos) << text;
  EXPECT_NE(text.find("oops"), std::string::npos) << "stderr goes to the log too: " << text;
}

TEST(Spawn, AMissingBinaryIsRefusedWithItsNameAndAHungOneIsKilledAtTheTimeout) {
  try {
    tether::spawn_process({"/nonexistent/tether-nothing"});
    FAIL() << "a missing binary started";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("/nonexistent/tether-nothing"), std::string::npos) << e.what();
  }
  const pid_t sleeper = tether::spawn_process({"/bin/sleep", "30"});
  EXPECT_EQ(tether::wait_exit(sleeper, 100), tether::kTimedOut);
  EXPECT_EQ(::kill(sleeper, 0), -1) << "killed and reaped";
  const pid_t stubborn = tether::spawn_process({"/bin/sh", "-c", "trap '' INT; exec sleep 30"});
  std::this_thread::sleep_for(std::chrono::milliseconds(100));
  EXPECT_EQ(tether::stop_process(stubborn, 200, SIGINT), -SIGKILL);
}

// Replay tests (the acceptance ladder's first rungs), with lcm-logplayer and live processes:
//   1. device replay, no follower: the recorded device stream into tether-authority and
//      tether-mapper: stamps and validity intact, the same authority transitions, no target;
//   2. process replay: the recorded inputs into live tether-mapper and tether-servo; their
//      outputs equal the recorded ones field by field within the stated tolerances.
// The reference log: tests/fixtures/replay (regenerate with the command in its README).
// The services run on the log's clock: ages are measured from stamps (now - utime_acquire), so a
// replay is only a replay if the replayed processes' CLOCK_MONOTONIC reads what the recording's
// did. Each service starts in its own time namespace (unshare --time), offset so that its clock
// reads the log's first stamp at the moment lcm-logplayer starts (openpilot's process replay
// runs its processes on the log's time in the same way).
#include <gtest/gtest.h>
#include <lcm/lcm-cpp.hpp>

#include <unistd.h>

#include <chrono>
#include <cmath>
#include <iostream>
#include <set>

#include "common/channels.hpp"
#include "common/decode.hpp"
#include "common/runtime.hpp"
#include "tests/support/process.hpp"
#include "tests/support/test_bus.hpp"
#include "tools/replay/replay_compare.hpp"

using namespace tether;
using Steady = std::chrono::steady_clock;

namespace {

const std::string kFixtureDir = std::string(TETHER_SOURCE_DIR) + "/tests/fixtures/replay";
const std::string kFixture = kFixtureDir + "/replay-arm7.lcmlog";
const std::string kConfig = kFixtureDir + "/replay.toml";

// The fixture was recorded in lockstep and sealed with lockstep's fixed key: the replayed
// services hold that key to open it (under any other key the same log is a forgery).
void use_fixture_key() {
  static const std::string path = [] {
    const std::string p = "/tmp/tether-replay-key-" + std::to_string(getpid());
    std::remove(p.c_str());
    write_keyring(p, Keyring::lockstep()->keys());
    return p;
  }();
  setenv(kBusKeyEnv, path.c_str(), 1);
}

struct Recorded {
  std::vector<std::pair<std::string, std::vector<uint8_t>>> events;
  std::vector<Micros> stamps;  // the log's, per event
};
Recorded read_log(const std::string& path, const std::set<std::string>& channels) {
  Recorded r;
  lcm::LogFile log(path, "r");
  while (const lcm::LogEvent* e = log.readNextEvent())
    if (channels.count(e->channel)) {
      const auto* d = static_cast<const uint8_t*>(e->data);
      r.events.emplace_back(e->channel, std::vector<uint8_t>(d, d + e->datalen));
      r.stamps.push_back(e->timestamp);
    }
  return r;
}

// The largest gap between two consecutive stamps of one channel.
Micros largest_gap(const std::vector<std::pair<std::string, std::vector<uint8_t>>>& events, const std::vector<Micros>& stamps,
                   const std::string& channel) {
  Micros gap = 0, last = -1;
  for (size_t i = 0; i < events.size(); ++i) {
    if (events[i].first != channel) continue;
    if (last >= 0) gap = std::max(gap, stamps[i] - last);
    last = stamps[i];
  }
  return gap;
}

struct TestBus {
  explicit TestBus(const std::string& url) : lcm(open_lcm(url)) {
    lcm->subscribe(".*", &TestBus::on, this)->setQueueCapacity(1000000);
  }
  void on(const lcm::ReceiveBuffer* rb, const std::string& channel) {
    const auto* d = static_cast<const uint8_t*>(rb->data);
    events.emplace_back(channel, std::vector<uint8_t>(d, d + rb->data_size));
    arrivals.push_back(SystemClock().now_us());
    if (channel == channel::kHeartbeat) {
      heartbeat_t h;
      if (!decode_only(rb->data, rb->data_size, h)) heartbeats[h.service] = h;
    }
  }
  void pump_until(const std::function<bool()>& done, double timeout_s) {
    const auto end = Steady::now() + std::chrono::duration<double>(timeout_s);
    while (Steady::now() < end && !done()) lcm->handleTimeout(20);
  }
  std::unique_ptr<lcm::LCM> lcm;
  void clear() {
    events.clear();
    arrivals.clear();
  }
  std::vector<std::pair<std::string, std::vector<uint8_t>>> events;
  std::vector<Micros> arrivals;  // this process's clock, per event
  std::map<std::string, heartbeat_t> heartbeats;
};

// The log's clock for the services: an integer-second CLOCK_MONOTONIC offset (what unshare
// takes) and the moment, on this process's clock, at which the services' clocks read the log's
// first stamp: lcm-logplayer starts then.
struct LogClock {
  int64_t offset_s;
  Micros play_at_us;  // on this process's CLOCK_MONOTONIC
  static LogClock plan(double lead_s) {
    lcm::LogFile log(kFixture, "r");
    const lcm::LogEvent* first = log.readNextEvent();
    const Micros log0 = first ? first->timestamp : 0;  // the fixture's events carry the lockstep clock
    const Micros now = SystemClock().now_us();
    LogClock c;
    c.offset_s = static_cast<int64_t>(std::floor((static_cast<double>(log0 - now) / 1e6) - lead_s));
    c.play_at_us = log0 - c.offset_s * kMicrosPerSecond;
    return c;
  }
  // argv run in a time namespace whose monotonic clock is ours + offset: the recording's clock.
  // The recording was sealed by "<service>@lockstep" instances, so the services say they are on
  // that host (TETHER_HOST): its stamps are theirs, which the time namespace makes true.
  std::vector<std::string> wrap(std::vector<std::string> argv) const {
    std::vector<std::string> w = {"/usr/bin/unshare"};
    if (geteuid() != 0) w.insert(w.end(), {"--user", "--map-root-user"});
    w.insert(w.end(), {"--time", "--monotonic=" + std::to_string(offset_s), "--", "/usr/bin/env", "TETHER_HOST=lockstep"});
    w.insert(w.end(), argv.begin(), argv.end());
    return w;
  }
};

// Runs lcm-logplayer to completion while the bus is pumped, starting it when the services'
// clocks read the log's first stamp (10 ms early: the player takes a few ms to start, and a
// stamp slightly ahead of now is no fault, one behind by the soft budget would be).
void play(TestBus& bus, const std::string& url, const std::string& regex, const LogClock& clock) {
  SystemClock now;
  bus.pump_until([&] { return now.now_us() >= clock.play_at_us - 10'000; }, 30);
  ASSERT_GE(now.now_us(), clock.play_at_us - 10'000) << "the services were not up before the log's start";
  const pid_t p = tether::testing::spawn({"/usr/bin/lcm-logplayer", "--lcm-url=" + url, "--regexp=" + regex, kFixture});
  ASSERT_GT(p, 0);
  int status = 0;
  bus.pump_until([&] { return waitpid(p, &status, WNOHANG) == p; }, 60);
  bus.pump_until([] { return false; }, 0.5);  // the last outputs
}

int64_t counter(const heartbeat_t& h, const std::string& name) {
  for (int i = 0; i < h.num_counters; ++i)
    if (h.counter_names[i] == name) return h.counter_values[i];
  return 0;
}

struct Service {
  pid_t pid;
  ~Service() {
    kill(pid, SIGINT);
    tether::testing::wait_exit(pid, 5000);
  }
};

}  // namespace

// The authority's decisions depend on when samples arrive (a sample 33 ms late is DEGRADED, as
// it must be). On this shared host lcm-logplayer or the test itself is sometimes descheduled for
// longer than that, and then the replay's input is not the recording's. The test measures that:
// a replay whose device samples arrived with a gap 25 ms over the recording's largest is not
// compared but run once more with fresh services; two such replays in a row fail the test.
struct ReplayStalled {};
void replay_device_into_authority_and_mapper(bool last_attempt) {
  use_fixture_key();
  const std::string url = tether::testing::unique_test_lcm_url();
  TestBus bus(url);
  const LogClock clock = LogClock::plan(5.0);
  Service authority{tether::testing::spawn(clock.wrap({TETHER_AUTHORITY_BIN, "--lcm-url", url, "--config", kConfig}))};
  Service mapper{tether::testing::spawn(clock.wrap({TETHER_MAPPER_BIN, "--lcm-url", url, "--config", kConfig}))};
  bus.pump_until([&] { return bus.heartbeats.count("authority") && bus.heartbeats.count("mapper"); }, 10);
  ASSERT_TRUE(bus.heartbeats.count("authority") && bus.heartbeats.count("mapper"));
  bus.pump_until([&] { return SystemClock().now_us() >= clock.play_at_us - 200'000; }, 30);
  bus.clear();
  play(bus, url, "^TETHER_(DEVICE|OPERATOR|EPISODE)$", clock);

  const Recorded rec = read_log(kFixture, {channel::kDevice, channel::kWatchdog});
  const Micros recorded_gap = largest_gap(rec.events, rec.stamps, channel::kDevice);
  const Micros replayed_gap = largest_gap(bus.events, bus.arrivals, channel::kDevice);
  if (replayed_gap > recorded_gap + 25'000) {
    ASSERT_FALSE(last_attempt) << "twice in a row the replay's device samples arrived with a gap of " << replayed_gap / 1000
                               << " ms (the recording's largest: " << recorded_gap / 1000
                               << " ms): the host stalls the player; the authority's decisions cannot be compared";
    std::fprintf(stderr, "replay stalled (a %lld ms gap against %lld ms recorded): once more\n",
                 static_cast<long long>(replayed_gap / 1000), static_cast<long long>(recorded_gap / 1000));
    throw ReplayStalled{};
  }

  // Stamps intact: the replayed device samples are the recorded ones, byte for byte, in order.
  std::vector<std::vector<uint8_t>> rec_dev, rep_dev;
  for (const auto& [c, b] : rec.events)
    if (c == channel::kDevice) rec_dev.push_back(b);
  for (const auto& [c, b] : bus.events)
    if (c == channel::kDevice) rep_dev.push_back(b);
  ASSERT_GT(rec_dev.size(), 200u);
  ASSERT_EQ(rep_dev.size(), rec_dev.size());
  EXPECT_TRUE(rep_dev == rec_dev);
  // Validity: every sample decoded and validated in both services, none rejected.
  bus.pump_until([] { return false; }, 0.4);  // a heartbeat after the last sample
  for (const char* svc : {"authority", "mapper"}) {
    const heartbeat_t& h = bus.heartbeats.at(svc);
    EXPECT_EQ(counter(h, "rx.TETHER_DEVICE.ok"), static_cast<int64_t>(rec_dev.size())) << svc;
    for (int i = 0; i < h.num_counters; ++i)
      if (h.counter_names[i].rfind("rx.TETHER_DEVICE.", 0) == 0) {
        EXPECT_EQ(h.counter_names[i], "rx.TETHER_DEVICE.ok") << svc;
      }
  }
  // The authority makes the recorded decisions: the same transitions (state and reason), in order.
  auto transitions = [](const std::vector<std::pair<std::string, std::vector<uint8_t>>>& ev) {
    std::vector<std::string> t;
    for (const auto& [c, b] : ev)
      if (c == channel::kWatchdog) {
        watchdog_event_t e;
        if (!decode_only(b.data(), b.size(), e))
          t.push_back(std::to_string(e.from_state) + ">" + std::to_string(e.to_state) + ":" + std::to_string(e.reason));
      }
    return t;
  };
  const auto rec_t = transitions(rec.events), rep_t = transitions(bus.events);
  ASSERT_GE(rec_t.size(), 2u) << "the fixture should arm and engage";
  ASSERT_GE(rep_t.size(), rec_t.size());
  EXPECT_EQ(std::vector<std::string>(rep_t.begin(), rep_t.begin() + static_cast<long>(rec_t.size())), rec_t);
  // Then the log ends: the stream goes stale and the authority revokes on age, as it must.
  ASSERT_GT(rep_t.size(), rec_t.size());
  EXPECT_EQ(rep_t.back(), "3>0:" + std::to_string(watchdog_event_t::REASON_AGE_HARD))
      << "DEGRADED -> REVOKED on age after the last sample";
  // No follower, no state: the mapper has nothing to map onto and publishes no target.
  int targets = 0;
  for (const auto& [c, b] : bus.events) targets += c == channel::kTarget;
  EXPECT_EQ(targets, 0);
}

TEST(Replay, DeviceReplayIntoTheAuthorityAndMapperKeepsStampsAndValidity) {
  try {
    replay_device_into_authority_and_mapper(false);
  } catch (const ReplayStalled&) {  // the first replay's input was not the recording's (measured)
    replay_device_into_authority_and_mapper(true);
  }
}

TEST(Replay, LiveMapperAndServoReproduceTheRecordedOutputsFieldByField) {
  use_fixture_key();
  const std::string url = tether::testing::unique_test_lcm_url();
  TestBus bus(url);
  const LogClock clock = LogClock::plan(5.0);
  Service mapper{tether::testing::spawn(clock.wrap({TETHER_MAPPER_BIN, "--lcm-url", url, "--config", kConfig}))};
  Service servo{tether::testing::spawn(clock.wrap({TETHER_SERVO_BIN, "--lcm-url", url, "--config", kConfig}))};
  bus.pump_until([&] { return bus.heartbeats.count("servo") && bus.heartbeats.count("mapper"); }, 10);
  ASSERT_TRUE(bus.heartbeats.count("servo") && bus.heartbeats.count("mapper"));
  bus.pump_until([&] { return SystemClock().now_us() >= clock.play_at_us - 200'000; }, 30);
  bus.clear();
  play(bus, url, "^TETHER_(DEVICE|OPERATOR|STATE|AUTHORITY|CALIBRATION|EPISODE)$", clock);
  ReplayOutputs replayed;
  for (const auto& [c, b] : bus.events) replayed.add(c, b.data(), b.size());
  const ReplayOutputs recorded = ReplayOutputs::from_log(kFixture);
  const ReplayComparison cmp = compare_replay(recorded, replayed);
  std::cout << cmp.table();
  EXPECT_TRUE(cmp.pass()) << cmp.table();
}

TEST(Replay, TheComparisonCatchesAChangedOutput) {
  const ReplayOutputs recorded = ReplayOutputs::from_log(kFixture);
  EXPECT_TRUE(compare_replay(recorded, recorded).pass());
  ReplayOutputs moved = recorded;
  auto it = std::next(moved.targets.begin(), static_cast<long>(moved.targets.size() / 2));
  it->second.tcp_target.position[2] += 0.001;  // one target 1 mm off
  EXPECT_FALSE(compare_replay(recorded, moved).pass());
  ReplayOutputs lost = recorded;
  for (auto c = lost.commands.begin(); c != lost.commands.end();)
    c = lost.commands.size() > recorded.commands.size() / 2 ? lost.commands.erase(c) : std::next(c);
  EXPECT_FALSE(compare_replay(recorded, lost).pass()) << "half the commands missing";
}

// tether-replay digest: what the before/after hashes of a refactoring rest on.
TEST(LogDigest, IgnoresStampsAndSkippedChannelsAndCatchesOneChangedByte) {
  const std::string dir = ::testing::TempDir();
  auto write = [&](const std::string& name, int64_t stamp0, const std::vector<std::pair<std::string, std::string>>& events) {
    const std::string path = dir + "/" + name;
    lcm::LogFile log(path, "w");
    int64_t n = 0;
    for (const auto& [channel, payload] : events) {
      lcm::LogEvent e{};
      e.eventnum = n;
      e.timestamp = stamp0 + 1000 * n++;
      e.channel = channel;
      e.datalen = static_cast<int32_t>(payload.size());
      e.data = const_cast<char*>(payload.data());
      log.writeEvent(&e);
    }
    return path;
  };
  const auto a =
      digest_log(write("a.lcmlog", 1, {{"TETHER_COMMAND", "abc"}, {"TETHER_HEARTBEAT", "cpu 1"}, {"TETHER_STATE", "xyz"}}));
  const auto later = digest_log(
      write("b.lcmlog", 9'000'000, {{"TETHER_COMMAND", "abc"}, {"TETHER_HEARTBEAT", "cpu 2"}, {"TETHER_STATE", "xyz"}}));
  EXPECT_EQ(a.sha256, later.sha256) << "receive stamps and heartbeats are not behaviour";
  EXPECT_EQ(a.events, 2);
  EXPECT_EQ(a.skipped, 1);
  EXPECT_EQ(a.sha256.size(), 64u);
  const auto changed = digest_log(write("c.lcmlog", 1, {{"TETHER_COMMAND", "abd"}, {"TETHER_STATE", "xyz"}}));
  EXPECT_NE(a.sha256, changed.sha256);
  // The boundary between channel and payload is part of the hash: "AB"+"C" is not "A"+"BC".
  const auto moved = digest_log(write("d.lcmlog", 1, {{"TETHER_COMMANDa", "bc"}, {"TETHER_STATE", "xyz"}}));
  EXPECT_NE(a.sha256, moved.sha256);
  const auto reordered = digest_log(write("e.lcmlog", 1, {{"TETHER_STATE", "xyz"}, {"TETHER_COMMAND", "abc"}}));
  EXPECT_NE(a.sha256, reordered.sha256);
  EXPECT_NE(digest_log(dir + "/a.lcmlog", "").sha256, a.sha256) << "an empty skip keeps the heartbeats";
  EXPECT_THROW(digest_log(dir + "/none.lcmlog"), std::runtime_error);
}

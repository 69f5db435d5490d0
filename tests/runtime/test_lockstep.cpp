// Lockstep: deterministic, deadline-ordered, drained between ticks.
#include <gtest/gtest.h>

#include "common/channels.hpp"
#include "common/runtime.hpp"
#include "tests/runtime/recorder.hpp"
#include "tests/support/pingpong.hpp"
#include "tests/support/test_bus.hpp"

using namespace tether;
using namespace tether::testing;

TEST(Lockstep, SameSeedGivesByteIdenticalStreams) {
  const auto a = lockstep_pingpong(42, 300);
  const auto b = lockstep_pingpong(42, 300);
  ASSERT_EQ(a.size(), b.size());
  for (size_t i = 0; i < a.size(); ++i) ASSERT_EQ(a[i], b[i]) << "message " << i << " on " << a[i].channel;
  const auto c = lockstep_pingpong(43, 300);
  ASSERT_EQ(a.size(), c.size());
  EXPECT_NE(a, c) << "the seed must change the payload";

  size_t pings = 0, pongs = 0, heartbeats = 0;
  for (const auto& m : a) {
    pings += m.channel == kPingChannel;
    pongs += m.channel == kPongChannel;
    heartbeats += m.channel == channel::kHeartbeat;
  }
  EXPECT_EQ(pings, 300u);
  EXPECT_EQ(pongs, 300u);
  EXPECT_GT(heartbeats, 20u);  // 3 s at 5 Hz, two nodes
}

TEST(Lockstep, PingStopsTheRunAtItsCount) {
  Lockstep ls;
  PingNode ping(1, 5, 10'000);
  ls.add(ping);
  EXPECT_FALSE(ls.run_for(60 * kMicrosPerSecond));
  ASSERT_NE(ls.stopped_by(), nullptr);
  EXPECT_EQ(ls.stopped_by()->service(), "ping");
  EXPECT_EQ(ls.stopped_by()->stop_reason(), "sent 5 pings");
  EXPECT_EQ(ls.now_us(), 1'050'000);  // the clock stops at the tick that asked to stop
}

TEST(Lockstep, EveryPingIsAnsweredInItsOwnTickWithTheTraceCarried) {
  const auto messages = lockstep_pingpong(7, 50);
  const auto pings = decode_channel<device_sample_t>(messages, kPingChannel);
  const auto pongs = decode_channel<target_t>(messages, kPongChannel);
  ASSERT_EQ(pings.size(), 50u);
  ASSERT_EQ(pongs.size(), 50u);
  for (size_t i = 0; i < pongs.size(); ++i) {
    EXPECT_EQ(pongs[i].trace.device_seq, static_cast<int64_t>(i));
    EXPECT_EQ(pongs[i].trace.utime_acquire, pings[i].trace.utime_acquire);
    EXPECT_EQ(pongs[i].trace.utime_mapped, pings[i].trace.utime_acquire);  // drained in the same tick
    EXPECT_EQ(pings[i].trace.utime_acquire, 1'000'000 + static_cast<int64_t>(i) * 10'000);
  }
}

TEST(Lockstep, TiesFireInNodeOrderSoSummariesCountExactly) {
  // Pong (added first) has a 30 ms summary timer; ping fires every 10 ms from the same start.
  // At t = k * 30 ms both are due: pong's summary fires first, so it has seen exactly 3k pings.
  Lockstep ls;
  PongNode pong(0, 30'000);
  PingNode ping(1, 1000, 10'000);
  ls.add(pong);
  ls.add(ping);
  BusRecorder rec(ls.bus());
  ls.run_for(900'000);
  const auto summaries = rec.decoded<heartbeat_t>(kPongSummaryChannel);
  ASSERT_EQ(summaries.size(), 31u);  // t = 0, 30, ..., 900 ms
  for (size_t k = 0; k < summaries.size(); ++k) {
    EXPECT_EQ(summaries[k].utime, 1'000'000 + static_cast<int64_t>(k) * 30'000);
    EXPECT_EQ(summaries[k].counter_values[0], static_cast<int64_t>(3 * k)) << "summary " << k;
  }
  EXPECT_EQ(ls.now_us(), 1'900'000);
}

TEST(Lockstep, ClockStopsAtTheRequestedTimeAndNeverGoesBack) {
  Lockstep ls;
  PingNode ping(1, 1000, 10'000);
  ls.add(ping);
  ls.run_until(1'055'000);
  EXPECT_EQ(ls.now_us(), 1'055'000);
  EXPECT_EQ(ping.sent(), 6);  // 1.000 .. 1.050 s
  EXPECT_THROW(ls.clock().set_us(1'000'000), std::logic_error);
  EXPECT_THROW(ls.add(ping), std::logic_error);
}

TEST(Lockstep, EchoingNodesAreStoppedWithAClearError) {
  struct Echo final : Node {
    std::string service_name() const override { return "echo"; }
    void setup(NodeContext& ctx) override {
      ctx.subscribe<heartbeat_t>(channel::kHeartbeat, [&ctx](const heartbeat_t& h, const ReceiveInfo&) {
        heartbeat_t again = h;
        again.seq = h.seq + 1;
        ctx.publish(channel::kHeartbeat, again);
      });
    }
  } echo;
  LockstepOptions opt;
  opt.max_messages_per_drain = 1000;
  Lockstep ls(opt);
  ls.add(echo);
  EXPECT_THROW(ls.run_for(1), std::runtime_error);
}

namespace {
// A node whose handler throws on the first message it hears on "T_THROW", published by its own
// timer; it records whether its on_shutdown ran.
class ThrowingNode final : public Node {
 public:
  std::string service_name() const override { return "thrower"; }
  void setup(NodeContext& ctx) override {
    ctx.subscribe<heartbeat_t>("T_THROW",
                               [](const heartbeat_t&, const ReceiveInfo&) { throw std::runtime_error("boom in a handler"); });
    ctx.add_timer("send", 10'000, [&ctx](Micros now) {
      heartbeat_t hb{};
      hb.utime = now;
      hb.service = "thrower";
      hb.instance = "x";
      hb.status_text = "t";
      ctx.publish("T_THROW", hb);
    });
  }
  void on_shutdown(NodeContext&) override { shutdown_ran = true; }
  bool shutdown_ran = false;
};
}  // namespace

// A throwing handler never unwinds through LCM's C dispatch: it is counted and rethrown by the
// runtime once dispatch has returned.
TEST(Runtime, AHandlerThatThrowsIsCountedAndRethrownAfterDispatchInLockstep) {
  Lockstep ls;
  ThrowingNode n;
  NodeContext& ctx = ls.add(n);
  EXPECT_THROW(ls.run_for(50'000), std::runtime_error);
  EXPECT_EQ(ctx.counters().get("rx.T_THROW.handler_error"), 1);
}

// Real time: the loop stops, on_shutdown still runs (the servo's HOLD), and the failure comes out
// as a NodeFailure (exit code 3 in run_main, not the 2 of a bad config).
TEST(Runtime, RunRealtimeRunsOnShutdownWhenAHandlerThrowsAndReportsANodeFailure) {
  ThrowingNode n;
  RealtimeOptions o;
  o.lcm_url = unique_test_lcm_url();
  try {
    run_realtime(n, o);
    FAIL() << "run_realtime returned normally";
  } catch (const NodeFailure& e) {
    EXPECT_NE(std::string(e.what()).find("boom in a handler"), std::string::npos) << e.what();
  }
  EXPECT_TRUE(n.shutdown_ran);
}

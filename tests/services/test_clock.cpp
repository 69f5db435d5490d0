// tether-clock across two lockstep hosts whose clocks disagree by a known amount, and the
// authority refusing a device on a host whose clock is not measured (issue 23).
#include <gtest/gtest.h>

#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <functional>

#include <nlohmann/json.hpp>

#include "common/runtime.hpp"
#include "services/authority/authority_node.hpp"
#include "services/clock/clock_node.hpp"
#include "services/logger/logger_node.hpp"

using namespace tether;
using A = authority_t;
using W = watchdog_event_t;

namespace {

constexpr Micros kOffset_us = 1'000'372'500;  // the operator's clock minus the robot's
constexpr Micros kDevicePeriod_us = 11'111;   // 90 Hz

// A tracked controller on the operator's host: ACK from 0.3 s to 0.4 s, clutch from 0.6 s on.
class ScriptedDevice final : public Node {
 public:
  std::string service_name() const override { return "device-sim"; }
  void setup(NodeContext& ctx) override {
    start_ = ctx.now_us();
    ctx.add_timer("sample", kDevicePeriod_us, [this, &ctx](Micros now) {
      const double t = to_seconds(now - start_);
      device_sample_t s{};
      s.seq = seq_++;
      s.trace.utime_device = now;
      s.trace.utime_acquire = now;  // this host's clock
      s.trace.device_seq = s.seq;
      s.device_id = "vr_right";
      s.device_kind = device_sample_t::KIND_TRACKED_CONTROLLER;
      s.pose.orientation[0] = 1;
      s.pose_valid = true;
      s.confidence = 1;
      s.tracking = device_sample_t::TRACKING_OK;
      if ((t > 0.3 && t < 0.4) || (ack_at_ > 0 && t > ack_at_ && t < ack_at_ + 0.1)) s.buttons |= device_sample_t::BUTTON_ACK;
      if (t > 0.6 && (release_at_ < 0 || t < release_at_ || t > release_at_ + 0.3)) s.buttons |= device_sample_t::BUTTON_CLUTCH;
      ctx.publish(channel::kDevice, s);
    });
  }
  double ack_at_ = -1, release_at_ = -1;  // [s] a second ACK, and a clutch release of 0.3 s

 private:
  Micros start_ = 0;
  int64_t seq_ = 0;
};

AuthorityConfig authority_config() {
  AuthorityConfig c;
  c.required_services = {};
  return c;
}

ClockServiceConfig role(const char* r) {
  ClockServiceConfig c;
  c.role = r;
  return c;
}

struct TwoHosts {
  explicit TwoHosts(bool with_clock, Micros operator_offset_us = kOffset_us)
      : authority(authority_config()), reference(role("reference")), responder(role("responder")) {
    step.add(authority, LockstepHost{"robot", 0});
    if (with_clock) {
      step.add(reference, LockstepHost{"robot", 0});
      step.add(responder, LockstepHost{"operator", operator_offset_us});
    }
    step.add(device, LockstepHost{"operator", operator_offset_us});
    collect(channel::kWatchdog, events);
    collect(channel::kClock, estimates);
  }
  // Every message on channel that opens and validates, in order.
  template <class Msg>
  void collect(const char* name, std::vector<Msg>& into) {
    step.bus().subscribe(
        name,
        [this, &into](const lcm::ReceiveBuffer* rb, const std::string& ch) {
          Msg m;
          if (!client.receive(ch, rb->data, rb->data_size, m)) into.push_back(m);
        },
        1000);
  }
  Lockstep step;
  BusClient client{step.bus(), step.clock(), step.keys(), "test@robot:1:1"};
  AuthorityNode authority;
  ClockNode reference, responder;
  ScriptedDevice device;
  std::vector<watchdog_event_t> events;
  std::vector<clock_offset_t> estimates;
};

}  // namespace

TEST(ClockReference, OnlyRepliesToItsOwnRecentRequestsCountAndEachOnce) {
  ClockReference ref(role("reference"), "clock@robot:1:1", "robot");
  const clock_exchange_t q = ref.request(1'000'000);
  std::string why;
  clock_exchange_t r = clock_reply(q, "operator", 1'000'000 + kOffset_us + 3'000, 1'000'000 + kOffset_us + 3'100);
  clock_exchange_t forged = r;
  forged.t1 = 999'999;
  EXPECT_FALSE(ref.on_reply(forged, 1'006'000, &why));
  EXPECT_NE(why.find("was not sent"), std::string::npos) << why;
  EXPECT_TRUE(ref.on_reply(r, 1'006'000, &why)) << why;
  EXPECT_FALSE(ref.on_reply(r, 1'006'100, &why)) << "a duplicate counted twice";
  clock_exchange_t mine = clock_reply(ref.request(1'020'000), "robot", 1'020'100, 1'020'200);
  EXPECT_FALSE(ref.on_reply(mine, 1'020'300, &why)) << "a responder on the reference's own host";
  clock_exchange_t late = clock_reply(ref.request(1'040'000), "operator", 1'040'000 + kOffset_us, 1'040'000 + kOffset_us);
  EXPECT_FALSE(ref.on_reply(late, 1'040'000 + 2'100'000, &why)) << "older than the request timeout";
  // One exchange is not an estimate yet (min 4).
  const auto e = ref.estimates(1'050'000);
  ASSERT_EQ(e.size(), 1u);
  EXPECT_FALSE(e[0].valid);
  EXPECT_NE(e[0].status_text.find("measuring"), std::string::npos) << e[0].status_text;
}

TEST(ClockService, TwoLockstepHostsMeasureTheirKnownOffsetExactly) {
  TwoHosts h(/*with_clock=*/true);
  h.step.run_for(from_seconds(2));
  ASSERT_FALSE(h.estimates.empty());
  const clock_offset_t& e = h.estimates.back();
  EXPECT_TRUE(e.valid) << e.status_text;
  EXPECT_EQ(e.reference_host, "robot");
  EXPECT_EQ(e.remote_host, "operator");
  // The in-process bus has no delay: every exchange bounds the offset to exactly itself.
  EXPECT_NEAR(e.offset_us, static_cast<double>(kOffset_us), 1e-3);
  EXPECT_LT(e.uncertainty_us, 5.0);
  EXPECT_GE(e.exchanges, 90);
}

TEST(ClockService, AnOperatorHostWhoseClockIsNotMeasuredNeverGetsMotion) {
  // 25 ms ahead: close enough that raw comparisons pass it (the seal's 1 s, the authority's 100 ms).
  TwoHosts h(/*with_clock=*/false, /*operator_offset_us=*/25'000);
  h.step.run_for(from_seconds(2));
  EXPECT_EQ(h.authority.core().state(), +A::STATE_REVOKED);
  for (const auto& e : h.events) EXPECT_NE(e.to_state, +A::STATE_ACTIVE) << "motion on samples whose clock nobody measured";
  // REVOKED from the start: the reason is the authority's current one.
  const authority_t a = h.authority.core().message(h.step.now_us());
  EXPECT_EQ(a.reason, +W::REASON_CLOCK_UNMEASURED) << a.reason_text;
  EXPECT_NE(a.reason_text.find("operator"), std::string::npos) << a.reason_text;
}

TEST(ClockService, AMeasuredOperatorHostArmsAndItsSamplesAgeOnTheRobotsClock) {
  TwoHosts h(/*with_clock=*/true);
  h.step.run_for(from_seconds(2));
  EXPECT_EQ(h.authority.core().state(), +A::STATE_ACTIVE) << h.authority.core().message(h.step.now_us()).reason_text;
  // The samples are taken the instant they are sent: their age on the robot's clock is ~0, not
  // the 1000 s a raw comparison would see.
  EXPECT_LT(h.authority.core().sample_age_s(h.step.now_us()), 0.012);
}

TEST(ClockService, AClockStepOnTheOperatorHostRevokesNamedAndNeedsAnAckAfterIt) {
  TwoHosts h(/*with_clock=*/true);
  h.device.release_at_ = 100;  // never
  h.step.run_for(from_seconds(2));
  ASSERT_EQ(h.authority.core().state(), +A::STATE_ACTIVE);
  h.events.clear();
  h.step.step_host_clock("operator", 40'000);  // 40 ms forward: inside every raw bound
  h.step.run_for(from_seconds(1));
  ASSERT_FALSE(h.events.empty());
  EXPECT_EQ(h.events.front().to_state, +A::STATE_REVOKED);
  EXPECT_EQ(h.events.front().reason, +W::REASON_CLOCK_STEP) << h.events.front().reason_text;
  EXPECT_NE(h.events.front().reason_text.find("operator"), std::string::npos);
  EXPECT_EQ(h.authority.core().state(), +A::STATE_REVOKED) << "re-armed without an ACK after the step";
  // The clock is measured again, and an ACK after it (with the clutch cycled) re-arms.
  h.device.ack_at_ = to_seconds(h.step.now_us() - 1'000'000) + 0.1;
  h.device.release_at_ = h.device.ack_at_ - 0.2;
  h.step.run_for(from_seconds(1.5));
  EXPECT_EQ(h.authority.core().state(), +A::STATE_ACTIVE);
}

TEST(ClockService, AnOperatorHostThatStopsAnsweringTheClockLosesMotion) {
  TwoHosts h(/*with_clock=*/true);
  h.device.release_at_ = 100;
  h.step.run_for(from_seconds(2));
  ASSERT_EQ(h.authority.core().state(), +A::STATE_ACTIVE);
  h.events.clear();
  h.step.suspend(h.responder);
  h.step.run_for(from_seconds(1.5));
  EXPECT_EQ(h.authority.core().state(), +A::STATE_REVOKED);
  ASSERT_FALSE(h.events.empty());
  EXPECT_EQ(h.events.front().reason, +W::REASON_CLOCK_UNMEASURED) << h.events.front().reason_text;
  // Revoked once the estimate went invalid: max_silence_s (1 s) and the next publish (0.1 s).
  EXPECT_GT(h.events.front().utime, h.step.now_us() - from_seconds(1.5) + from_seconds(0.9));
  EXPECT_LT(h.events.front().utime, h.step.now_us() - from_seconds(1.5) + from_seconds(1.2));
  const authority_t a = h.authority.core().message(h.step.now_us());
  EXPECT_EQ(a.reason, +W::REASON_CLOCK_UNMEASURED) << a.reason_text;
  EXPECT_NE(a.reason_text.find("answered no clock request"), std::string::npos) << a.reason_text;
}

TEST(ClockService, TheLoggersManifestSaysHowEachRemoteHostsClockWasKnown) {
  LoggerOptions o;
  o.out_dir = "/tmp/tether_clock_logger_" + std::to_string(getpid());
  o.session_id = "s";
  std::filesystem::remove_all(o.out_dir);
  {
    Lockstep step;
    LoggerNode logger(o);
    ClockNode reference(role("reference")), responder(role("responder"));
    ScriptedDevice device;
    step.add(logger, LockstepHost{"robot", 0});
    step.add(reference, LockstepHost{"robot", 0});
    step.add(responder, LockstepHost{"operator", kOffset_us});
    step.add(device, LockstepHost{"operator", kOffset_us});
    step.run_for(from_seconds(2));
    step.shutdown();
    logger.sync();
  }
  std::ifstream in(o.out_dir + "/s/session.manifest.json");
  ASSERT_TRUE(in) << "no session manifest";
  const auto m = nlohmann::json::parse(in);
  const auto& c = m.at("clocks");
  EXPECT_EQ(c.at("host"), "robot");
  EXPECT_EQ(c.at("reference_host"), "robot");
  ASSERT_EQ(c.at("remote_hosts").size(), 1u);
  const auto& h = c.at("remote_hosts")[0];
  EXPECT_EQ(h.at("host"), "operator");
  EXPECT_EQ(h.at("method"), "exchange");
  EXPECT_GT(h.at("messages").get<int64_t>(), 180);  // 2 s of 90 Hz samples, heartbeats, replies
  // Before the first estimate (4 exchanges and the next publish, ~0.1 s) nothing related the clocks.
  EXPECT_GE(h.at("unmeasured_messages").get<int64_t>(), 1);
  EXPECT_LE(h.at("unmeasured_messages").get<int64_t>(), 30);
  EXPECT_LT(h.at("worst_uncertainty_us").get<double>(), 20.0);  // no delay: the 100 ppm drift prior over ~0.1 s
  EXPECT_NEAR(h.at("offset_us").get<double>(), static_cast<double>(kOffset_us), 1e-3);
  std::filesystem::remove_all(o.out_dir);
}

// Stamps from another host are read through the measured clock offset, or not at all
// (common/host_clocks.hpp), and the seal holds a remote sender to its freshness bound on this
// host's clock (common/seal.hpp).
#include <gtest/gtest.h>

#include "common/channels.hpp"
#include "common/decode.hpp"
#include "common/host_clocks.hpp"
#include "common/seal.hpp"

using namespace tether;

namespace {

constexpr double kOffset_us = 1'000'372'500.0;  // the operator's clock minus the robot's: 1000.3725 s

clock_offset_t estimate_of(const std::string& remote, Micros at_ref_us, double offset_us, double uncertainty_us,
                           bool valid = true) {
  clock_offset_t m{};
  m.utime = at_ref_us;
  m.reference_host = "robot";
  m.remote_host = remote;
  m.method = "exchange";
  m.valid = valid;
  m.offset_us = offset_us;
  m.uncertainty_us = uncertainty_us;
  m.drift_ppm = 0;
  m.drift_error_ppm = 1;
  m.exchanges = 50;
  m.utime_remote_newest = at_ref_us + static_cast<Micros>(offset_us);
  return m;
}

}  // namespace

TEST(HostClocks, AnInstanceNameSaysItsHost) {
  EXPECT_EQ(host_of_instance("servo@robot:123:456"), "robot");
  EXPECT_EQ(host_of_instance("servo@lockstep"), "lockstep");
  EXPECT_EQ(host_of_instance("servo@lockstep+1"), "lockstep");
  EXPECT_EQ(host_of_instance("servo@operator#2"), "operator");
  EXPECT_EQ(host_of_instance("no-at-sign"), "");
}

TEST(HostClocks, AStampFromAHostNobodyMeasuredIsNotEvidenceAndSaysWhy) {
  HostClocks robot("robot");
  std::string why;
  EXPECT_FALSE(robot.to_local(5'000'000, "operator", 5'000'000, &why));
  EXPECT_NE(why.find("operator"), std::string::npos) << why;
  EXPECT_NE(why.find("not measured"), std::string::npos) << why;
  // The same host, and an unsealed channel (no sender), are exact.
  auto same = robot.to_local(5'000'000, "robot", 6'000'000);
  ASSERT_TRUE(same);
  EXPECT_EQ(same->us, 5'000'000);
  EXPECT_EQ(same->uncertainty_us, 0);
  EXPECT_TRUE(robot.to_local(5'000'000, "", 6'000'000));
}

TEST(HostClocks, EveryHostReadsEveryOtherThroughTheReferencesEstimates) {
  const Micros now_robot = 50'000'000;
  HostClocks robot("robot"), op("operator"), headset("headset");
  const clock_offset_t of_op = estimate_of("operator", now_robot, kOffset_us, 2'900);
  const clock_offset_t of_headset = estimate_of("headset", now_robot, -250'000.0, 1'100);
  // Each host checks the message's freshness on its own clock.
  for (HostClocks* h : {&robot, &op, &headset}) {
    const Micros mine = h == &op ? now_robot + static_cast<Micros>(kOffset_us) : h == &headset ? now_robot - 250'000 : now_robot;
    std::string why;
    // A third host checks another host's estimate through its own: the headset needs its own first.
    if (h == &headset) {
      EXPECT_FALSE(h->on_offset(of_op, mine, &why));
    } else {
      ASSERT_TRUE(h->on_offset(of_op, mine, &why)) << why;
    }
    ASSERT_TRUE(h->on_offset(of_headset, mine, &why)) << why;
    if (h == &headset) {
      ASSERT_TRUE(h->on_offset(of_op, mine, &why)) << why;
    }
  }
  // The robot reads an operator stamp: stamp - offset.
  const Micros op_stamp = now_robot - 10'000 + static_cast<Micros>(kOffset_us);
  auto r = robot.to_local(op_stamp, "operator", now_robot);
  ASSERT_TRUE(r);
  EXPECT_EQ(r->us, now_robot - 10'000);
  EXPECT_NEAR(r->uncertainty_us, 2'900, 1);
  // The operator reads a robot stamp: stamp + offset.
  auto o = op.to_local(now_robot - 10'000, "robot", now_robot + static_cast<Micros>(kOffset_us));
  ASSERT_TRUE(o);
  EXPECT_EQ(o->us, op_stamp);
  // The headset reads an operator stamp through both estimates, their uncertainties added.
  auto hs = headset.to_local(op_stamp, "operator", now_robot - 250'000);
  ASSERT_TRUE(hs);
  EXPECT_EQ(hs->us, now_robot - 10'000 - 250'000);
  EXPECT_NEAR(hs->uncertainty_us, 2'900 + 1'100, 1);
  // How well each knows the other now: the uncertainty a stamp taken now would get.
  EXPECT_NEAR(*robot.uncertainty_now("operator", now_robot), 2'900, 1);
  EXPECT_NEAR(*headset.uncertainty_now("operator", now_robot - 250'000), 2'900 + 1'100, 1);
  EXPECT_EQ(*robot.uncertainty_now("robot", now_robot), 0);
  EXPECT_FALSE(HostClocks("robot").uncertainty_now("operator", now_robot));
  // A trace is read stamp by stamp; the device's own clock and unknown stamps are left alone.
  trace_t t{};
  t.utime_device = 77;
  t.utime_acquire = op_stamp;
  EXPECT_TRUE(robot.localize(t, "operator", now_robot));
  EXPECT_EQ(t.utime_device, 77);
  EXPECT_NEAR(t.utime_acquire, now_robot - 10'000 - 2'900, 1) << "made older by the uncertainty";
  EXPECT_EQ(t.utime_mapped, 0);
}

TEST(HostClocks, AnInvalidStaleOrReplayedEstimateDoesNotCount) {
  const Micros now = 50'000'000;
  HostClocks robot("robot");
  ASSERT_TRUE(robot.on_offset(estimate_of("operator", now, kOffset_us, 3'000), now));
  ASSERT_TRUE(robot.to_local(now + static_cast<Micros>(kOffset_us), "operator", now));
  // Not renewed for over 2 s: a step in the silence would go unseen.
  std::string why;
  EXPECT_FALSE(robot.to_local(now + static_cast<Micros>(kOffset_us), "operator", now + 2'100'000, &why));
  EXPECT_NE(why.find("old"), std::string::npos) << why;
  // The reference says it is not valid (a step): the reason travels.
  clock_offset_t stepped = estimate_of("operator", now + 3'000'000, kOffset_us, 3'000, /*valid=*/false);
  stepped.steps = 1;
  stepped.status_text = std::string(kClockStepText) + "operator: 40 ms outside the bounds";
  ASSERT_TRUE(robot.on_offset(stepped, now + 3'000'000));
  EXPECT_FALSE(robot.to_local(now, "operator", now + 3'000'000, &why));
  EXPECT_NE(why.find(kClockStepText), std::string::npos) << why;
  EXPECT_EQ(robot.steps("operator"), 1);
  // On the operator's host, an estimate whose newest exchange is old on its own clock is a replay.
  HostClocks op("operator");
  const clock_offset_t old = estimate_of("operator", now, kOffset_us, 3'000);
  EXPECT_FALSE(op.on_offset(old, now + static_cast<Micros>(kOffset_us) + 5'000'000, &why));
  EXPECT_NE(why.find("not fresh"), std::string::npos) << why;
  // A second reference is refused: one host is the reference.
  clock_offset_t other = estimate_of("operator", now + 3'000'000, kOffset_us, 3'000);
  other.reference_host = "elsewhere";
  EXPECT_FALSE(robot.on_offset(other, now + 3'000'000, &why));
}

TEST(HostClocks, TheSealHoldsARemoteSenderToItsBoundOnThisHostsClock) {
  auto keys = Keyring::from_keys({BusKey{1, {}}});
  const Micros now = 50'000'000;
  device_sample_t s{};
  s.device_id = "vr";
  s.pose.orientation[0] = 1;
  std::vector<uint8_t> inner;
  encode_into(s, inner);
  // The operator's clock runs 25 ms ahead of the robot's: close enough that a raw comparison
  // passes it, and every age computed from it would be 25 ms wrong.
  auto sealed_on_operator = [&](Micros operator_now, const char* channel = channel::kDevice) {
    static int64_t epoch = 1;  // a new sender epoch each time: the replay window is not under test
    Sealer fresh(keys, "device-sim@operator:7:1", ++epoch);
    std::vector<uint8_t> wire;
    fresh.seal(channel, inner.data(), inner.size(), operator_now, wire);
    return wire;
  };
  const Micros ahead = 25'000;
  {
    Verifier raw(keys);  // no clock table: what a process without one does
    SealedView v;
    auto wire = sealed_on_operator(now + ahead);
    EXPECT_FALSE(raw.open(channel::kDevice, wire.data(), wire.size(), now, v)) << "a raw comparison passes it";
  }
  HostClocks clocks("robot");
  Verifier verifier(keys);
  verifier.set_clocks(&clocks);
  SealedView v;
  auto wire = sealed_on_operator(now + ahead);
  auto r = verifier.open(channel::kDevice, wire.data(), wire.size(), now, v);
  ASSERT_TRUE(r) << "a sender on an unmeasured host passed the seal";
  EXPECT_EQ(r->code, "clock_unmeasured");
  EXPECT_FALSE(is_seal_failure(r->code)) << "authentic: not counted as a forgery";
  // Measured 1000.3725 s apart: a fresh message passes, one sealed 1.5 s ago (its clock) is stale.
  ASSERT_TRUE(clocks.on_offset(estimate_of("operator", now, kOffset_us, 3'000), now));
  wire = sealed_on_operator(now + static_cast<Micros>(kOffset_us) - 5'000);
  EXPECT_FALSE(verifier.open(channel::kDevice, wire.data(), wire.size(), now, v));
  wire = sealed_on_operator(now + static_cast<Micros>(kOffset_us) - 1'500'000);
  r = verifier.open(channel::kDevice, wire.data(), wire.size(), now, v);
  ASSERT_TRUE(r);
  EXPECT_EQ(r->code, "stale");
  // The clock channels carry their own freshness: an exchange crosses before any offset is known.
  HostClocks none("robot");
  Verifier before(keys);
  before.set_clocks(&none);
  wire = sealed_on_operator(now + 123'456'789, channel::kClockExchange);
  EXPECT_FALSE(before.open(channel::kClockExchange, wire.data(), wire.size(), now, v, /*check_freshness=*/false));
}

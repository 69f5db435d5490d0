// Every row of the docs/design.md §5 authority table, driven and asserted: state, reason, transition.
#include <gtest/gtest.h>

#include "services/authority/authority.hpp"

using namespace tether;
using A = authority_t;
using W = watchdog_event_t;

namespace {

constexpr Micros kPeriod = 11'111;  // 90 Hz

class Driver {
 public:
  explicit Driver(AuthorityConfig cfg = {}) : mon(cfg, 0) {}
  // One device sample at the next 90 Hz tick (and an evaluate at that time).
  void sample(int32_t buttons = 0, float confidence = 1.0f, int8_t tracking = device_sample_t::TRACKING_OK) {
    now += kPeriod;
    device_sample_t s{};
    s.seq = seq++;
    s.trace.utime_device = device_clock += kPeriod;
    s.trace.utime_acquire = now;
    s.device_kind = device_sample_t::KIND_TRACKED_CONTROLLER;
    s.pose_valid = true;
    s.pose.orientation[0] = 1;
    s.buttons = buttons;
    s.confidence = confidence;
    s.tracking = tracking;
    last = s;
    mon.on_device(s, now);
    mon.evaluate(now);
  }
  void samples(int n, int32_t buttons = 0) {
    for (int i = 0; i < n; ++i) sample(buttons);
  }
  void ack() {
    operator_event_t e{};
    e.kind = operator_event_t::KIND_ACK;
    e.source = "test";
    mon.on_operator(e, now);
  }
  // Start-up to ACTIVE: samples, ACK, clutch.
  void activate() {
    samples(12);
    ack();
    sample();
    ASSERT_EQ(mon.state(), +A::STATE_HOLD);
    sample(device_sample_t::BUTTON_CLUTCH);
    ASSERT_EQ(mon.state(), +A::STATE_ACTIVE);
  }
  AuthorityTransition last_transition() {
    auto t = mon.take_transitions();
    EXPECT_FALSE(t.empty());
    return t.empty() ? AuthorityTransition{} : t.back();
  }
  AuthorityMonitor mon;
  Micros now = 0, device_clock = 5'000'000;
  int64_t seq = 0;
  device_sample_t last{};
};

}  // namespace

TEST(Authority, StartsRevoked) {
  Driver d;
  EXPECT_EQ(d.mon.state(), +A::STATE_REVOKED);
  EXPECT_EQ(d.mon.message(0).reason, +W::REASON_STARTUP);
  EXPECT_EQ(d.mon.scale(), 0.0);
}

TEST(Authority, RevokedToHoldNeedsFreshSamplesClutchReleasedAndAck) {
  Driver d;
  d.samples(20);
  EXPECT_EQ(d.mon.state(), +A::STATE_REVOKED) << "no ACK yet";
  d.ack();
  d.sample(device_sample_t::BUTTON_CLUTCH);
  EXPECT_EQ(d.mon.state(), +A::STATE_REVOKED) << "clutch is held";
  d.sample();
  EXPECT_EQ(d.mon.state(), +A::STATE_HOLD);
  const auto t = d.last_transition();
  EXPECT_EQ(t.from, +A::STATE_REVOKED);
  EXPECT_EQ(t.reason, +W::REASON_ARMED);

  Driver few;  // ACK first, but fewer than K fresh samples
  few.samples(3);
  few.ack();
  few.samples(5);
  EXPECT_EQ(few.mon.state(), +A::STATE_REVOKED);
  few.samples(3);
  EXPECT_EQ(few.mon.state(), +A::STATE_HOLD);
}

TEST(Authority, AnAckFromBeforeTheFaultDoesNotCount) {
  Driver d;
  d.activate();
  d.sample(device_sample_t::BUTTON_CLUTCH, 1.0f, device_sample_t::TRACKING_LOST);
  ASSERT_EQ(d.mon.state(), +A::STATE_REVOKED);
  d.samples(20);  // clutch released, fresh samples, but no new ACK
  EXPECT_EQ(d.mon.state(), +A::STATE_REVOKED);
  d.ack();
  d.sample();
  EXPECT_EQ(d.mon.state(), +A::STATE_HOLD);
}

TEST(Authority, HoldToActiveOnClutchAndBackOnRelease) {
  Driver d;
  d.activate();
  EXPECT_EQ(d.mon.scale(), 1.0);
  EXPECT_EQ(d.mon.message(d.now).grant_epoch, 1);
  d.sample(0);
  EXPECT_EQ(d.mon.state(), +A::STATE_HOLD);
  EXPECT_EQ(d.last_transition().reason, +W::REASON_CLUTCH_RELEASED);
  d.sample(device_sample_t::BUTTON_CLUTCH);
  EXPECT_EQ(d.mon.state(), +A::STATE_ACTIVE);
  EXPECT_EQ(d.mon.message(d.now).grant_epoch, 2) << "every grant is a new epoch: consumers ramp in";
}

TEST(Authority, ActiveToDegradedOnSoftAgeAndBackAfterNGoodSamples) {
  Driver d;
  d.activate();
  d.now += 4 * kPeriod;  // 44 ms without a sample: over the 33 ms soft budget, under the 100 ms hard one
  d.mon.evaluate(d.now);
  EXPECT_EQ(d.mon.state(), +A::STATE_DEGRADED);
  const auto t = d.last_transition();
  EXPECT_EQ(t.reason, +W::REASON_AGE_SOFT);
  EXPECT_GT(t.sample_age_s, 0.033);
  EXPECT_DOUBLE_EQ(d.mon.scale(), 0.5);
  d.samples(9, device_sample_t::BUTTON_CLUTCH);
  EXPECT_EQ(d.mon.state(), +A::STATE_DEGRADED);
  d.sample(device_sample_t::BUTTON_CLUTCH);
  EXPECT_EQ(d.mon.state(), +A::STATE_ACTIVE);
  EXPECT_EQ(d.last_transition().reason, +W::REASON_RECOVERED);
}

TEST(Authority, ActiveToDegradedOnLowConfidenceAndOnMissedSamples) {
  Driver d;
  d.activate();
  d.sample(device_sample_t::BUTTON_CLUTCH, 0.5f);
  EXPECT_EQ(d.mon.state(), +A::STATE_DEGRADED);
  EXPECT_EQ(d.last_transition().reason, +W::REASON_CONFIDENCE_SOFT);

  Driver m;
  m.activate();
  m.seq += 3;  // three samples lost on the way
  m.sample(device_sample_t::BUTTON_CLUTCH);
  EXPECT_EQ(m.mon.state(), +A::STATE_DEGRADED);
  const auto t = m.last_transition();
  EXPECT_EQ(t.reason, +W::REASON_MISSED_SAMPLES);
  EXPECT_EQ(t.missed, 3);
}

TEST(Authority, DegradedToHoldOnClutchRelease) {
  Driver d;
  d.activate();
  d.sample(device_sample_t::BUTTON_CLUTCH, 0.5f);
  ASSERT_EQ(d.mon.state(), +A::STATE_DEGRADED);
  d.sample(0);
  EXPECT_EQ(d.mon.state(), +A::STATE_HOLD);
}

// Every hard fault, from ACTIVE, revokes with its own reason.
struct HardFault {
  const char* name;
  int16_t reason;
  std::function<void(Driver&)> inject;
};

class AuthorityHardFaults : public ::testing::TestWithParam<HardFault> {};

TEST_P(AuthorityHardFaults, RevokeFromActiveWithTheirReason) {
  Driver d;
  d.activate();
  GetParam().inject(d);
  EXPECT_EQ(d.mon.state(), +A::STATE_REVOKED) << GetParam().name;
  const auto t = d.last_transition();
  EXPECT_EQ(t.from, +A::STATE_ACTIVE);
  EXPECT_EQ(t.to, +A::STATE_REVOKED);
  EXPECT_EQ(t.reason, GetParam().reason) << GetParam().name << ": " << t.text;
  EXPECT_EQ(d.mon.scale(), 0.0);
}

INSTANTIATE_TEST_SUITE_P(
    DesignTable, AuthorityHardFaults,
    ::testing::Values(
        HardFault{"age_over_hard_budget", +W::REASON_AGE_HARD,
                  [](Driver& d) {
                    d.now += 12 * kPeriod;  // 133 ms
                    d.mon.evaluate(d.now);
                  }},
        HardFault{"frozen_device_stamp", +W::REASON_FROZEN_DEVICE_STAMP,
                  [](Driver& d) {
                    for (int i = 0; i < 3; ++i) {
                      d.device_clock -= kPeriod;  // the device clock stops advancing
                      d.sample(device_sample_t::BUTTON_CLUTCH);
                    }
                  }},
        HardFault{"repeated_seq", +W::REASON_SEQ_REPEATED,
                  [](Driver& d) {
                    d.seq -= 1;
                    d.sample(device_sample_t::BUTTON_CLUTCH);
                  }},
        HardFault{"backwards_seq", +W::REASON_SEQ_BACKWARDS,
                  [](Driver& d) {
                    d.seq -= 5;
                    d.sample(device_sample_t::BUTTON_CLUTCH);
                  }},
        HardFault{"tracking_lost", +W::REASON_TRACKING_LOST,
                  [](Driver& d) { d.sample(device_sample_t::BUTTON_CLUTCH, 1.0f, device_sample_t::TRACKING_LOST); }},
        HardFault{"nan_pose", +W::REASON_NON_FINITE, [](Driver& d) { d.mon.on_invalid_device("non_finite", d.now); }},
        HardFault{"non_unit_quaternion", +W::REASON_INVALID_SAMPLE,
                  [](Driver& d) { d.mon.on_invalid_device("non_unit_quaternion", d.now); }},
        HardFault{"confidence_under_hard_floor", +W::REASON_CONFIDENCE_HARD,
                  [](Driver& d) { d.sample(device_sample_t::BUTTON_CLUTCH, 0.2f); }},
        HardFault{"operator_stop_event", +W::REASON_OPERATOR_STOP,
                  [](Driver& d) {
                    operator_event_t e{};
                    e.kind = operator_event_t::KIND_STOP;
                    d.mon.on_operator(e, d.now);
                  }},
        HardFault{"operator_stop_button", +W::REASON_OPERATOR_STOP,
                  [](Driver& d) { d.sample(int{device_sample_t::BUTTON_CLUTCH} | int{device_sample_t::BUTTON_STOP}); }}),
    [](const auto& info) { return std::string(info.param.name); });

TEST(Authority, RequiredHeartbeatLostRevokes) {
  AuthorityConfig cfg;
  cfg.required_services = {"servo"};
  Driver d(cfg);
  heartbeat_t hb{};
  hb.service = "servo";
  for (int i = 0; i < 12; ++i) {
    d.mon.on_heartbeat(hb, d.now);
    d.sample();
  }
  d.ack();
  d.mon.on_heartbeat(hb, d.now);
  d.sample();
  ASSERT_EQ(d.mon.state(), +A::STATE_HOLD);
  d.mon.on_heartbeat(hb, d.now);
  d.sample(device_sample_t::BUTTON_CLUTCH);
  ASSERT_EQ(d.mon.state(), +A::STATE_ACTIVE);
  for (int i = 0; i < 60; ++i) d.sample(device_sample_t::BUTTON_CLUTCH);  // 0.67 s, no heartbeat
  EXPECT_EQ(d.mon.state(), +A::STATE_REVOKED);
  EXPECT_EQ(d.mon.message(d.now).reason, +W::REASON_HEARTBEAT_LOST);
  EXPECT_NE(d.mon.message(d.now).reason_text.find("'servo'"), std::string::npos);
}

TEST(Authority, HardFaultsAlsoRevokeFromHoldAndDegraded) {
  Driver d;
  d.activate();
  d.sample(0);
  ASSERT_EQ(d.mon.state(), +A::STATE_HOLD);
  d.sample(0, 1.0f, device_sample_t::TRACKING_LOST);
  EXPECT_EQ(d.mon.state(), +A::STATE_REVOKED);
  Driver g;
  g.activate();
  g.sample(device_sample_t::BUTTON_CLUTCH, 0.5f);
  ASSERT_EQ(g.mon.state(), +A::STATE_DEGRADED);
  g.mon.on_invalid_device("non_finite", g.now);
  EXPECT_EQ(g.mon.state(), +A::STATE_REVOKED);
}

TEST(Authority, ConfigRejectsInconsistentBudgets) {
  Config c = Config::from_string("[authority]\nsoft_age_s = 0.2\nhard_age_s = 0.1\n", "a.toml");
  EXPECT_THROW(AuthorityConfig::from(c), ConfigError);
  Config f = Config::from_string("[authority]\nsoft_confidence = 0.2\nhard_confidence = 0.5\n", "a.toml");
  EXPECT_THROW(AuthorityConfig::from(f), ConfigError);
}

TEST(Authority, AnEpisodeResetRevokesSoEveryoneResyncs) {
  Driver d;
  d.activate();
  episode_event_t e{};
  e.kind = episode_event_t::KIND_RESET;
  e.episode_id = "ep1";
  d.mon.on_episode(e, d.now);
  EXPECT_EQ(d.mon.state(), +A::STATE_REVOKED);
  EXPECT_EQ(d.last_transition().reason, +W::REASON_REQUESTED);
}

TEST(Authority, AClutchHeldWhileSamplesRecoverGrantsOnceTheyAreGood) {
  Driver d;
  d.activate();
  d.sample(0);
  ASSERT_EQ(d.mon.state(), +A::STATE_HOLD);
  d.seq += 4;  // samples lost: soft-bad for the window
  d.sample(device_sample_t::BUTTON_CLUTCH);
  EXPECT_EQ(d.mon.state(), +A::STATE_HOLD) << "no grant on bad samples";
  for (int i = 0; i < 60 && d.mon.state() == A::STATE_HOLD; ++i) d.sample(device_sample_t::BUTTON_CLUTCH);
  EXPECT_EQ(d.mon.state(), +A::STATE_ACTIVE) << "the held clutch must grant once the window is clean";
}

TEST(Authority, DoesNotArmBeforeEveryRequiredServiceHasBeenHeard) {
  AuthorityConfig cfg;
  cfg.required_services = {"servo"};
  Driver d(cfg);
  d.samples(12);
  d.ack();
  d.samples(5);  // 0.2 s: inside the heartbeat timeout, but the servo was never heard
  EXPECT_EQ(d.mon.state(), +A::STATE_REVOKED);
  heartbeat_t hb{};
  hb.service = "servo";
  d.mon.on_heartbeat(hb, d.now);
  d.sample();
  EXPECT_EQ(d.mon.state(), +A::STATE_HOLD);
}

TEST(Authority, FaultEvidenceWhileRevokedUpdatesTheReasonAndVoidsEarlierAcks) {
  Driver d;
  d.samples(12);
  d.ack();                                       // acknowledged...
  d.mon.on_invalid_device("non_finite", d.now);  // ...then a new fault while still revoked
  EXPECT_EQ(d.mon.message(d.now).reason, +W::REASON_NON_FINITE);
  d.samples(12);
  EXPECT_EQ(d.mon.state(), +A::STATE_REVOKED) << "the ACK came before the fault";
  d.ack();
  d.sample();
  EXPECT_EQ(d.mon.state(), +A::STATE_HOLD);
}

namespace {
process_status_v2_t process(const std::string& service, int8_t state, bool required, const std::string& reason = "test") {
  process_status_v2_t p{};
  p.service = service;
  p.state = state;
  p.required_for_motion = required;
  p.reason = reason;
  return p;
}
}  // namespace

TEST(Authority, ARequiredProcessThatExitsRevokesAtOnceAndBlocksArmingUntilItRunsAgain) {
  Driver d;
  d.activate();
  d.mon.on_process(process("servo", process_status_t::STATE_RESTARTING, true, "exited (killed by SIGKILL)"), d.now);
  EXPECT_EQ(d.mon.state(), +A::STATE_REVOKED) << "no waiting for the heartbeat timeout";
  const auto t = d.last_transition();
  EXPECT_EQ(t.reason, +W::REASON_HEARTBEAT_LOST);
  EXPECT_NE(t.text.find("'servo' is RESTARTING (exited (killed by SIGKILL))"), std::string::npos) << t.text;
  // Samples, a released clutch and an ACK are not enough while it is down ...
  d.samples(15);
  d.ack();
  d.samples(3);
  EXPECT_EQ(d.mon.state(), +A::STATE_REVOKED);
  // ... it must run again (and be heard), then a new ACK arms.
  d.mon.on_process(process("servo", process_status_t::STATE_RUNNING, true), d.now);
  heartbeat_t hb{};
  hb.service = "servo";
  hb.instance = "servo@host:2:2";
  d.mon.on_heartbeat(hb, d.now);
  d.samples(3);
  EXPECT_EQ(d.mon.state(), +A::STATE_HOLD) << "the ACK came after the fault and the service is back";
}

TEST(Authority, ANonRequiredProcessDoesNotRevoke) {
  Driver d;
  d.activate();
  d.mon.on_process(process("feedback", process_status_t::STATE_RESTARTING, false), d.now);
  EXPECT_EQ(d.mon.state(), +A::STATE_ACTIVE);
}

TEST(Authority, ARequiredServiceRestartedWithinTheHeartbeatTimeoutStillRevokes) {
  AuthorityConfig cfg;
  cfg.required_services = {"servo"};
  Driver d(cfg);
  heartbeat_t hb{};
  hb.service = "servo";
  hb.instance = "servo@host:100:1";
  for (int i = 0; i < 12; ++i) {
    d.mon.on_heartbeat(hb, d.now);
    d.sample();
  }
  d.ack();
  d.mon.on_heartbeat(hb, d.now);
  d.sample();
  d.sample(device_sample_t::BUTTON_CLUTCH);
  ASSERT_EQ(d.mon.state(), +A::STATE_ACTIVE);
  d.mon.take_transitions();
  hb.instance = "servo@host:101:2";  // a new process, heard 11 ms later: faster than any timeout
  d.mon.on_heartbeat(hb, d.now);
  EXPECT_EQ(d.mon.state(), +A::STATE_REVOKED);
  EXPECT_NE(d.last_transition().text.find("restarted"), std::string::npos);
}

TEST(Authority, ARestartedDeviceStreamRevokesAndCanReArmAfterAnAck) {
  Driver d;
  d.activate();
  d.seq = 0;  // the leader process restarted: its numbering starts again
  d.sample(device_sample_t::BUTTON_CLUTCH);
  ASSERT_EQ(d.mon.state(), +A::STATE_REVOKED);
  EXPECT_EQ(d.last_transition().reason, +W::REASON_SEQ_BACKWARDS);
  d.samples(12);  // the new stream, clutch released
  EXPECT_EQ(d.mon.state(), +A::STATE_REVOKED) << "no ACK yet";
  d.ack();
  d.sample();
  EXPECT_EQ(d.mon.state(), +A::STATE_HOLD) << "the new stream is accepted once acknowledged";
}

// Ages come from stamps, not only arrival gaps: a relay that delivers every sample on time but
// 200 ms after it was acquired revokes at the first such sample, and keeps it revoked.
TEST(AuthorityStamps, SamplesDelayedByAConstantRevokeNotPassAsFresh) {
  Driver d;
  d.now = 10'000'000;
  d.activate();
  d.mon.take_transitions();
  for (int i = 0; i < 20; ++i) {  // arrival gaps stay 11 ms: only the stamp tells
    d.now += kPeriod;
    device_sample_t s = d.last;
    s.seq = d.seq++;
    s.trace.utime_device = d.device_clock += kPeriod;
    s.trace.utime_acquire = d.now - 200'000;
    s.buttons = device_sample_t::BUTTON_CLUTCH;
    d.mon.on_device(s, d.now);
    d.mon.evaluate(d.now);
    ASSERT_EQ(d.mon.state(), +A::STATE_REVOKED) << "sample " << i;
  }
  const auto t = d.mon.take_transitions();
  ASSERT_EQ(t.size(), 1u);
  EXPECT_EQ(t[0].reason, +W::REASON_AGE_HARD);
  EXPECT_GT(d.mon.message(d.now).sample_age_s, 0.19);  // the age it reports is the stamp's
  // Even acknowledged, the delayed stream cannot re-arm.
  d.ack();
  for (int i = 0; i < 15; ++i) {
    d.now += kPeriod;
    device_sample_t s = d.last;
    s.seq = d.seq++;
    s.trace.utime_device = d.device_clock += kPeriod;
    s.trace.utime_acquire = d.now - 200'000;
    s.buttons = 0;
    d.mon.on_device(s, d.now);
  }
  EXPECT_EQ(d.mon.state(), +A::STATE_REVOKED);
}

TEST(AuthorityStamps, ASampleAcquiredPastTheSoftBudgetDegrades) {
  Driver d;
  d.now = 10'000'000;
  d.activate();
  d.mon.take_transitions();
  d.now += kPeriod;
  device_sample_t s = d.last;
  s.seq = d.seq++;
  s.trace.utime_device = d.device_clock += kPeriod;
  s.trace.utime_acquire = d.now - 60'000;  // soft 33 ms < 60 ms < hard 100 ms
  d.mon.on_device(s, d.now);
  EXPECT_EQ(d.mon.state(), +A::STATE_DEGRADED);
  EXPECT_EQ(d.last_transition().reason, +W::REASON_AGE_SOFT);
}

TEST(AuthorityStamps, TrackingLimitedDegradesWithItsReasonAndAReducedScale) {
  Driver d;
  d.activate();
  d.mon.take_transitions();
  d.sample(device_sample_t::BUTTON_CLUTCH, 1.0f, device_sample_t::TRACKING_LIMITED);
  EXPECT_EQ(d.mon.state(), +A::STATE_DEGRADED);
  EXPECT_EQ(d.last_transition().reason, +W::REASON_TRACKING_LIMITED);
  EXPECT_LT(d.mon.scale(), 1.0);
  for (int i = 0; i < 12; ++i) d.sample(device_sample_t::BUTTON_CLUTCH);
  EXPECT_EQ(d.mon.state(), +A::STATE_ACTIVE);
}

namespace {
heartbeat_t hb_of(const std::string& service, const std::string& instance) {
  heartbeat_t hb{};
  hb.service = service;
  hb.instance = instance;
  return hb;
}
}  // namespace

// Two servos (or two authorities, two devices) on one bus fail closed with a named reason, and
// the lease names nobody while both are heard.
TEST(AuthorityInstances, TwoLiveServosRevokeWithTheirNamesAndTheLeaseNamesNobody) {
  Driver d;
  d.mon.on_heartbeat(hb_of("servo", "servo@h:1:1"), d.now);
  d.activate();
  EXPECT_EQ(d.mon.lease(d.now).holder, "servo@h:1:1");
  d.mon.take_transitions();
  d.mon.on_heartbeat(hb_of("servo", "servo@h:2:2"), d.now);  // a second one starts
  d.sample(device_sample_t::BUTTON_CLUTCH);
  EXPECT_EQ(d.mon.state(), +A::STATE_ACTIVE) << "one heartbeat of a newcomer may be a restart";
  d.mon.on_heartbeat(hb_of("servo", "servo@h:1:1"), d.now + 1);  // the first is still alive
  EXPECT_EQ(d.mon.state(), +A::STATE_REVOKED);
  const auto t = d.last_transition();
  EXPECT_EQ(t.reason, +W::REASON_DUPLICATE_SERVICE);
  EXPECT_NE(t.text.find("servo@h:1:1"), std::string::npos);
  EXPECT_NE(t.text.find("servo@h:2:2"), std::string::npos);
  EXPECT_EQ(d.mon.lease(d.now).holder, "");
  EXPECT_EQ(d.mon.lease(d.now).num_instances, 2);
  // The second goes away: after the heartbeat timeout one servo is left; an ACK re-arms.
  for (int i = 0; i < 80; ++i) {
    if (i % 18 == 0) d.mon.on_heartbeat(hb_of("servo", "servo@h:1:1"), d.now);
    d.sample();
  }
  EXPECT_EQ(d.mon.lease(d.now).holder, "servo@h:1:1");
  d.ack();
  d.mon.on_heartbeat(hb_of("servo", "servo@h:1:1"), d.now);
  d.sample();
  EXPECT_EQ(d.mon.state(), +A::STATE_HOLD);
}

TEST(AuthorityInstances, ARestartIsNotADuplicateAndTheLeaseMovesToTheNewInstance) {
  Driver d;
  d.mon.on_heartbeat(hb_of("servo", "servo@h:1:1"), d.now);
  d.samples(3);
  d.mon.on_heartbeat(hb_of("servo", "servo@h:2:2"), d.now);  // the old one never heard again
  d.samples(3);
  d.mon.on_heartbeat(hb_of("servo", "servo@h:2:2"), d.now);
  EXPECT_EQ(d.mon.lease(d.now).holder, "servo@h:2:2");
  for (const auto& t : d.mon.take_transitions()) EXPECT_NE(t.reason, +W::REASON_DUPLICATE_SERVICE);
}

TEST(AuthorityInstances, ASecondAuthorityOnTheBusRevokes) {
  Driver d;
  d.mon.on_heartbeat(hb_of("authority", "authority@h:1:1"), d.now);  // ourselves
  d.activate();
  d.mon.take_transitions();
  d.mon.on_heartbeat(hb_of("authority", "authority@h:9:9"), d.now);
  d.mon.on_heartbeat(hb_of("authority", "authority@h:1:1"), d.now + 1);
  EXPECT_EQ(d.mon.state(), +A::STATE_REVOKED);
  EXPECT_EQ(d.last_transition().reason, +W::REASON_DUPLICATE_SERVICE);
}

// An ACK is voided by every outage evaluation, not only by bad samples: a device that comes back
// after silence needs an ACK given after it is back.
TEST(AuthorityAck, AnAckDuringADeviceSilenceDoesNotReArmTheDeviceWhenItReturns) {
  Driver d;
  d.activate();
  d.mon.take_transitions();
  for (int i = 0; i < 30; ++i) {  // 300 ms of silence, evaluated at 100 Hz
    d.now += 10'000;
    if (i == 20) d.ack();  // the operator acknowledges while the device is still silent
    d.mon.evaluate(d.now);
  }
  ASSERT_EQ(d.mon.state(), +A::STATE_REVOKED);
  d.samples(15);
  EXPECT_EQ(d.mon.state(), +A::STATE_REVOKED) << "the ACK given during the silence re-armed";
  d.ack();
  d.sample();
  EXPECT_EQ(d.mon.state(), +A::STATE_HOLD);
}

TEST(AuthorityAck, AnAckWhileARequiredServiceIsStalledDoesNotCarryOver) {
  AuthorityConfig cfg;
  cfg.required_services = {"servo"};
  Driver d(cfg);
  heartbeat_t hb{};
  hb.service = "servo";
  hb.instance = "servo@h:1:1";
  for (int i = 0; i < 12; ++i) {
    d.mon.on_heartbeat(hb, d.now);
    d.sample();
  }
  d.ack();
  d.sample();
  ASSERT_EQ(d.mon.state(), +A::STATE_HOLD);
  for (int i = 0; i < 80; ++i) {  // the servo stalls (SIGSTOP): no heartbeat for 0.9 s
    if (i == 70) d.ack();
    d.sample();
  }
  ASSERT_EQ(d.mon.state(), +A::STATE_REVOKED);
  d.mon.on_heartbeat(hb, d.now);  // it resumes
  d.samples(12);
  EXPECT_EQ(d.mon.state(), +A::STATE_REVOKED) << "the ACK given during the stall re-armed";
  d.ack();
  d.mon.on_heartbeat(hb, d.now);
  d.sample();
  EXPECT_EQ(d.mon.state(), +A::STATE_HOLD);
}

// A replayed ACK (its own stamp seconds old) is not the operator acknowledging now.
TEST(AuthorityAck, AnAckStampedLongAgoIsIgnored) {
  Driver d;
  d.now = 10'000'000;
  d.samples(12);
  operator_event_t e{};
  e.kind = operator_event_t::KIND_ACK;
  e.source = "replayed";
  e.utime = d.now - 5'000'000;
  d.mon.on_operator(e, d.now);
  d.sample();
  EXPECT_EQ(d.mon.state(), +A::STATE_REVOKED);
  e.utime = d.now;
  d.mon.on_operator(e, d.now);
  d.sample();
  EXPECT_EQ(d.mon.state(), +A::STATE_HOLD);
}

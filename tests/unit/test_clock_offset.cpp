// The clock offset estimator (common/clock_offset.hpp) against simulated hosts whose offset is
// known: a remote clock 1000.3725 s ahead (and drifting, in one test), exchanges over a path
// that adds 5 ms +- 2 ms each way independently (the two-host rig's relay), as issue 23 asks.
// The stated uncertainty must contain the true error after every exchange and in between (it is
// about 3 ms: half the quickest round trip, which no estimate can beat without assuming the path
// symmetric), and the error must be under 100 us once the 30 s window has filled.
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "common/clock_offset.hpp"

using namespace tether;

namespace {

struct SimulatedLink {
  double offset0_us = 1000.3725e6;  // remote - reference at reference time 0
  double drift = 0;                 // remote rate - reference rate
  double step_us = 0;               // added to the remote clock from step_at_us on
  double step_at_us = 1e18;
  std::mt19937_64 rng{42};
  std::uniform_real_distribution<double> delay{3000, 7000};  // 5 ms +- 2 ms
  std::uniform_real_distribution<double> turnaround{20, 300};

  double offset_at(double ref_us) const { return offset0_us + drift * ref_us + (ref_us >= step_at_us ? step_us : 0); }
  ClockExchange exchange(double t1_ref) {
    const double t2_ref = t1_ref + delay(rng);
    const double t3_ref = t2_ref + turnaround(rng);
    const double t4_ref = t3_ref + delay(rng);
    ClockExchange x;
    x.t1 = std::llround(t1_ref);
    x.t2 = std::llround(t2_ref + offset_at(t2_ref));
    x.t3 = std::llround(t3_ref + offset_at(t3_ref));
    x.t4 = std::llround(t4_ref);
    return x;
  }
};

struct RunResult {
  int contained = 0, checked = 0;
  double worst_error_us = 0, worst_uncertainty_us = 0;
};

// Exchanges at 50 Hz (the rate the estimator is meant for: at 20 Hz the window holds too few
// quick exchanges, and the worst error over 30 seeds was 144 us) for n of them; checks after each
// and 15 ms later (between exchanges).
RunResult run(SimulatedLink& link, ClockOffsetEstimator& est, int n, int warm_up) {
  RunResult r;
  for (int k = 0; k < n; ++k) {
    const double t1 = 1e6 + k * 20'000.0;
    const ClockExchange x = link.exchange(t1);
    EXPECT_EQ(est.add(x), ClockOffsetEstimator::Verdict::kAccepted) << k;
    for (double later : {0.0, 15'000.0}) {
      const Micros now = x.t4 + static_cast<Micros>(later);
      const ClockOffset o = est.estimate(now);
      if (!o.valid) continue;
      const double error = o.offset_us - link.offset_at(static_cast<double>(now));
      ++r.checked;
      r.contained += std::abs(error) <= o.uncertainty_us;
      EXPECT_LE(std::abs(error), o.uncertainty_us) << "exchange " << k << (later > 0 ? ", between exchanges" : "");
      if (k >= warm_up) {
        r.worst_error_us = std::max(r.worst_error_us, std::abs(error));
        r.worst_uncertainty_us = std::max(r.worst_uncertainty_us, o.uncertainty_us);
      }
    }
  }
  return r;
}

}  // namespace

TEST(ClockOffset, WithinAHundredMicrosecondsOverAJitteryPathAndTheUncertaintyAlwaysHoldsIt) {
  SimulatedLink link;
  ClockOffsetEstimator est;
  // 150 s of exchanges (7500); the error is judged once the 30 s window is full (before that the drift
  // is not yet known well, and the uncertainty, which is checked throughout, covers it).
  const RunResult r = run(link, est, 7500, 1500);
  EXPECT_EQ(r.contained, r.checked);
  EXPECT_GE(r.checked, 14000);
  EXPECT_LE(r.worst_error_us, 100) << "the true offset is known";
  const ClockOffset o = est.estimate(est.estimate(0).newest_us);
  EXPECT_TRUE(o.valid);
  EXPECT_NEAR(o.drift_ppm, 0, 5);
  EXPECT_GE(o.min_round_trip_us, 6000);
  // Without assuming the path symmetric nothing is tighter than half the quickest round trip
  // (the path's fixed 3 ms each way); the window gets within a little of that.
  EXPECT_LE(r.worst_uncertainty_us, o.min_round_trip_us / 2 + 300);
}

TEST(ClockOffset, ADriftingClockIsFollowedAndStillContained) {
  SimulatedLink link;
  link.drift = 40e-6;  // two free-running crystals
  ClockOffsetEstimator est;
  const RunResult r = run(link, est, 7500, 1500);
  EXPECT_EQ(r.contained, r.checked);
  EXPECT_LE(r.worst_error_us, 100);
  const ClockOffset o = est.estimate(est.estimate(0).newest_us);
  EXPECT_NEAR(o.drift_ppm, 40, 5);
  // Left alone, the estimate keeps its promise as it ages, along the estimated drift: 300 s
  // without an exchange move the clocks 12 ms apart, four times the exchanges' own bound.
  double previous = o.uncertainty_us;
  for (int s : {10, 300}) {
    const Micros later = o.newest_us + s * kMicrosPerSecond;
    const ClockOffset aged = est.estimate(later);
    const double error = aged.offset_us - link.offset_at(static_cast<double>(later));
    EXPECT_LE(std::abs(error), aged.uncertainty_us) << s << " s after the last exchange";
    EXPECT_LE(std::abs(error), 1000) << s << " s: the drift was followed, not only bounded";
    EXPECT_GT(aged.uncertainty_us, previous);
    previous = aged.uncertainty_us;
  }
}

TEST(ClockOffset, AClockStepIsNamedAndTheEstimateStartsOver) {
  SimulatedLink link;
  link.step_us = 50'000;  // the remote clock jumps 50 ms forward
  link.step_at_us = 1e6 + 100 * 50'000.0 + 25'000;
  ClockOffsetEstimator est;
  int steps = 0;
  for (int k = 0; k < 200; ++k) {
    std::string why;
    const auto v = est.add(link.exchange(1e6 + k * 50'000.0), &why);
    if (v == ClockOffsetEstimator::Verdict::kStep) {
      ++steps;
      EXPECT_EQ(k, 101) << "the first exchange after the step";
      EXPECT_NE(why.find("stepped"), std::string::npos) << why;
      EXPECT_FALSE(est.estimate(0).valid) << "one exchange is not yet an estimate";
    }
  }
  EXPECT_EQ(steps, 1);
  EXPECT_EQ(est.steps(), 1);
  const ClockOffset o = est.estimate(est.estimate(0).newest_us);
  ASSERT_TRUE(o.valid);
  EXPECT_NEAR(o.offset_us, link.offset_at(static_cast<double>(o.newest_us)), o.uncertainty_us);
}

TEST(ClockOffset, ImpossibleExchangesAreRefusedWithTheirReason) {
  ClockOffsetEstimator est;
  std::string why;
  EXPECT_EQ(est.add({1000, 5000, 5100, 900}, &why), ClockOffsetEstimator::Verdict::kRefused);
  EXPECT_NE(why.find("t4 < t1"), std::string::npos) << why;
  EXPECT_EQ(est.add({1000, 5100, 5000, 2000}, &why), ClockOffsetEstimator::Verdict::kRefused);
  EXPECT_NE(why.find("t3 < t2"), std::string::npos) << why;
  EXPECT_EQ(est.add({1000, 5000, 9000, 2000}, &why), ClockOffsetEstimator::Verdict::kRefused);
  EXPECT_NE(why.find("turnaround"), std::string::npos) << why;
  EXPECT_EQ(est.refused(), 3);
  EXPECT_FALSE(est.estimate(0).valid);
  double u = 0;
  est.to_reference(123, 0, &u);
  EXPECT_TRUE(std::isinf(u)) << "a stamp with an unknown clock is not timing evidence";
}

// The two-host rig's link model (tools/two_host/link_impairment.hpp): each knob does what its
// name says to the departure schedule, and bad commands are refused with their reason.
#include <gtest/gtest.h>

#include <algorithm>

#include "tools/two_host/link_impairment.hpp"

using namespace tether;

TEST(LinkImpairment, JitterStaysInItsBandAndNeverReordersOnItsOwn) {
  LinkDirection d(7);
  d.set(parse_impairment("delay_ms=5 jitter_ms=2", {}));
  int64_t last = 0;
  double lo = 1e9, hi = 0;
  for (int i = 0; i < 5000; ++i) {
    const int64_t now = i * 20'000;  // 50 Hz, as the clock exchange
    const auto out = d.schedule(now, 120);
    ASSERT_EQ(out.size(), 1u);
    EXPECT_GE(out[0], last) << "jitter reordered datagram " << i;
    last = out[0];
    lo = std::min(lo, static_cast<double>(out[0] - now));
    hi = std::max(hi, static_cast<double>(out[0] - now));
  }
  EXPECT_GE(lo, 3'000);
  EXPECT_LE(hi, 7'000);
  EXPECT_LT(lo, 3'100) << "the band's low edge is reached";
  EXPECT_GT(hi, 6'900) << "the band's high edge is reached";
}

TEST(LinkImpairment, LossDuplicationAndPartitionAreCountedAsWhatTheyAre) {
  LinkDirection d(3);
  d.set(parse_impairment("loss=0.05 duplicate=0.02", {}));
  int sent = 0;
  for (int i = 0; i < 20000; ++i) sent += static_cast<int>(d.schedule(i * 1000, 100).size());
  EXPECT_NEAR(d.counts().lost / 20000.0, 0.05, 0.006);
  EXPECT_NEAR(d.counts().duplicated / 20000.0, 0.02 * 0.95, 0.004);
  EXPECT_EQ(sent, d.counts().out);
  d.set(parse_impairment("down", d.impairment()));
  EXPECT_TRUE(d.schedule(30'000'000, 100).empty());
  EXPECT_EQ(d.counts().partitioned, 1);
  d.set(parse_impairment("up", d.impairment()));
  EXPECT_EQ(d.impairment().loss, 0.05) << "up lifts the partition only";
}

TEST(LinkImpairment, AReorderedDatagramIsOvertakenByTheNext) {
  LinkDirection d(11);
  d.set(parse_impairment("delay_ms=1 reorder=0.5 reorder_gap_ms=10", {}));
  int overtaken = 0;
  int64_t held = -1;
  for (int i = 0; i < 200; ++i) {
    const int64_t before = d.counts().reordered;
    const auto out = d.schedule(i * 2'000, 100);
    ASSERT_EQ(out.size(), 1u);
    if (held >= 0 && out[0] < held) ++overtaken;
    if (d.counts().reordered > before) held = out[0];
  }
  EXPECT_GT(d.counts().reordered, 60);
  EXPECT_GT(overtaken, 50);
}

TEST(LinkImpairment, ABandwidthCapSerializesAndDropsWhatItsQueueCannotHold) {
  LinkDirection d(1);
  d.set(parse_impairment("rate_kbps=80 queue_bytes=5000", {}));  // 1000 bytes take 100 ms
  std::vector<int64_t> departures;
  for (int i = 0; i < 10; ++i) {
    const auto out = d.schedule(0, 1000);  // a burst of ten at once
    if (!out.empty()) departures.push_back(out[0]);
  }
  ASSERT_EQ(departures.size(), 5u) << "the 5000-byte queue holds five";
  EXPECT_EQ(d.counts().overflow, 5);
  for (size_t i = 0; i < departures.size(); ++i) EXPECT_EQ(departures[i], static_cast<int64_t>(i + 1) * 100'000);
}

TEST(LinkImpairment, ABadCommandIsRefusedWithItsReason) {
  auto reason = [](const std::string& spec) {
    try {
      parse_impairment(spec, {});
    } catch (const std::invalid_argument& e) {
      return std::string(e.what());
    }
    return std::string("accepted");
  };
  EXPECT_NE(reason("latency_ms=5").find("known keys"), std::string::npos);
  EXPECT_NE(reason("loss=1.5").find("loss must be in"), std::string::npos);
  EXPECT_NE(reason("delay_ms=abc").find("not a number"), std::string::npos);
  EXPECT_NE(reason("delay_ms=1 jitter_ms=2").find("jitter_ms"), std::string::npos);
  EXPECT_EQ(reason("delay_ms=20 jitter_ms=5 loss=0.05"), "accepted");
}

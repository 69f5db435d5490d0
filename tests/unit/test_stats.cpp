#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <vector>

#include "common/stats.hpp"

using namespace tether;

TEST(StreamingStats, QuantilesWithinRelativeError) {
  StreamingStats s;
  std::vector<double> v;
  uint64_t state = 12345;
  for (int i = 0; i < 20000; ++i) {
    state = state * 6364136223846793005ull + 1442695040888963407ull;
    const double x = 10.0 + static_cast<double>(state >> 40) / 1000.0;  // 10 .. 16.8k, skewed
    v.push_back(x);
    s.add(x);
  }
  std::sort(v.begin(), v.end());
  for (double q : {0.5, 0.9, 0.95, 0.99, 0.999}) {
    const double exact = v[static_cast<size_t>(std::ceil(q * v.size())) - 1];
    EXPECT_NEAR(s.quantile(q), exact, exact * StreamingStats::kRelativeError * 1.01) << "q=" << q;
  }
  EXPECT_DOUBLE_EQ(s.max(), v.back());
  EXPECT_DOUBLE_EQ(s.min(), v.front());
  EXPECT_DOUBLE_EQ(s.quantile(1.0), v.back());
  EXPECT_EQ(s.count(), 20000u);
}

TEST(StreamingStats, MeanStddevAndMerge) {
  StreamingStats a, b, all;
  for (int i = 1; i <= 100; ++i) {
    (i % 2 ? a : b).add(i);
    all.add(i);
  }
  a.merge(b);
  EXPECT_NEAR(a.mean(), 50.5, 1e-12);
  EXPECT_NEAR(a.stddev(), all.stddev(), 1e-9);
  EXPECT_NEAR(all.stddev(), 29.011491975882016, 1e-9);
  EXPECT_DOUBLE_EQ(a.p50(), all.p50());
  EXPECT_EQ(a.count(), 100u);
}

TEST(StreamingStats, EmptyAndNegative) {
  StreamingStats s;
  EXPECT_EQ(s.p99(), 0.0);
  s.add(-3.0);
  s.add(std::nan(""));  // ignored
  EXPECT_EQ(s.count(), 1u);
  EXPECT_EQ(s.negative_count(), 1u);
  EXPECT_EQ(s.min(), -3.0);
  EXPECT_EQ(s.p50(), 0.0);
}

TEST(IntervalStats, RateAndJitter) {
  IntervalStats s;
  for (int i = 0; i < 101; ++i) s.add_arrival_us(1'000'000 + i * 10'000 + (i % 2 ? 500 : 0));
  EXPECT_NEAR(s.rate_hz(), 100.0, 0.1);
  EXPECT_NEAR(s.intervals_us().mean(), 10'000, 10);
  EXPECT_NEAR(s.jitter_us(), 500, 5);  // intervals alternate 10.5 ms / 9.5 ms
}

TEST(SeqTracker, ClassifiesAndCounts) {
  SeqTracker t;
  EXPECT_EQ(t.observe(5), SeqTracker::Step::kFirst);
  EXPECT_EQ(t.observe(6), SeqTracker::Step::kNext);
  EXPECT_EQ(t.observe(6), SeqTracker::Step::kRepeat);
  EXPECT_EQ(t.observe(10), SeqTracker::Step::kGap);
  EXPECT_EQ(t.observe(8), SeqTracker::Step::kBackwards);
  EXPECT_EQ(t.observe(11), SeqTracker::Step::kNext);  // a late packet does not rewind
  EXPECT_EQ(t.missing(), 3u);
  EXPECT_EQ(t.gap_events(), 1u);
  EXPECT_EQ(t.repeats(), 1u);
  EXPECT_EQ(t.backwards(), 1u);
  EXPECT_EQ(t.received(), 6u);
}

#pragma once
// Streaming statistics for latency and rate figures: percentiles in bounded memory, inter-arrival
// jitter, and sequence-gap accounting. Used by nodes (live health) and tools (offline reports).
#include <cstdint>
#include <vector>

namespace tether {

// Count, mean, stddev, min, max (exact) and quantiles from a log-bucketed histogram whose
// relative error is at most kRelativeError for values >= 1 (absolute error <= 1 below that).
// Values below zero are clamped to zero for the quantiles (and counted) but not for min/mean.
class StreamingStats {
 public:
  static constexpr double kRelativeError = 0.01;

  void add(double value);
  uint64_t count() const { return count_; }
  uint64_t negative_count() const { return negative_; }
  double mean() const { return count_ ? mean_ : 0.0; }
  double stddev() const;
  double min() const { return count_ ? min_ : 0.0; }
  double max() const { return count_ ? max_ : 0.0; }
  // q in [0, 1]; 0 with no samples. quantile(1) == max(), quantile(0) == min() (clamped to >= 0).
  double quantile(double q) const;
  double p50() const { return quantile(0.50); }
  double p95() const { return quantile(0.95); }
  double p99() const { return quantile(0.99); }
  void merge(const StreamingStats& other);

 private:
  static int bucket_of(double v);
  static double bucket_value(int b);
  std::vector<uint64_t> buckets_;
  uint64_t count_ = 0, negative_ = 0;
  double mean_ = 0, m2_ = 0, min_ = 0, max_ = 0;
};

// Arrival times in microseconds -> interval statistics (jitter = stddev of intervals) and rate.
class IntervalStats {
 public:
  void add_arrival_us(int64_t t_us);
  const StreamingStats& intervals_us() const { return intervals_; }
  double jitter_us() const { return intervals_.stddev(); }
  // (n - 1) / (last - first); 0 with fewer than two arrivals.
  double rate_hz() const;
  uint64_t arrivals() const { return arrivals_; }

 private:
  StreamingStats intervals_;
  uint64_t arrivals_ = 0;
  int64_t first_us_ = 0, last_us_ = 0;
};

// Per-publisher sequence numbers (+1 per message): classifies each and counts what was lost.
class SeqTracker {
 public:
  enum class Step { kFirst, kNext, kGap, kRepeat, kBackwards };
  Step observe(int64_t seq);
  int64_t last() const { return last_; }
  uint64_t missing() const { return missing_; }  // messages skipped over by gaps
  uint64_t gap_events() const { return gaps_; }
  uint64_t repeats() const { return repeats_; }
  uint64_t backwards() const { return backwards_; }
  uint64_t received() const { return received_; }

 private:
  bool started_ = false;
  int64_t last_ = -1;
  uint64_t missing_ = 0, gaps_ = 0, repeats_ = 0, backwards_ = 0, received_ = 0;
};

const char* to_string(SeqTracker::Step s);

}  // namespace tether

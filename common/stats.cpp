#include "common/stats.hpp"

#include <algorithm>
#include <cmath>

namespace tether {
namespace {
// Bucket b >= 1 covers [g^(b-1), g^b) with g = 1 + 2e, so its geometric midpoint is within e.
const double kGrowth = 1.0 + 2.0 * StreamingStats::kRelativeError;
const double kLogGrowth = std::log(kGrowth);
}  // namespace

int StreamingStats::bucket_of(double v) {
  if (!(v >= 1.0)) return 0;  // [0, 1) and NaN-safe
  return 1 + static_cast<int>(std::floor(std::log(v) / kLogGrowth));
}

double StreamingStats::bucket_value(int b) {
  if (b == 0) return 0.5;
  return std::exp((b - 0.5) * kLogGrowth);
}

void StreamingStats::add(double v) {
  if (!std::isfinite(v)) return;
  ++count_;
  if (count_ == 1) {
    min_ = max_ = v;
  } else {
    min_ = std::min(min_, v);
    max_ = std::max(max_, v);
  }
  const double d = v - mean_;
  mean_ += d / static_cast<double>(count_);
  m2_ += d * (v - mean_);
  if (v < 0) ++negative_;
  const int b = bucket_of(std::max(v, 0.0));
  if (static_cast<size_t>(b) >= buckets_.size()) buckets_.resize(b + 1, 0);
  ++buckets_[b];
}

double StreamingStats::stddev() const {
  return count_ > 1 ? std::sqrt(m2_ / static_cast<double>(count_ - 1)) : 0.0;
}

double StreamingStats::quantile(double q) const {
  if (count_ == 0) return 0.0;
  q = std::clamp(q, 0.0, 1.0);
  const double lo = std::max(min_, 0.0), hi = std::max(max_, 0.0);
  if (q <= 0.0) return lo;
  if (q >= 1.0) return hi;
  // Nearest-rank: the smallest value with at least ceil(q * n) samples at or below it.
  const uint64_t rank = static_cast<uint64_t>(std::ceil(q * static_cast<double>(count_)));
  uint64_t seen = 0;
  for (size_t b = 0; b < buckets_.size(); ++b) {
    seen += buckets_[b];
    if (seen >= rank) return std::clamp(bucket_value(static_cast<int>(b)), lo, hi);
  }
  return hi;
}

void StreamingStats::merge(const StreamingStats& o) {
  if (o.count_ == 0) return;
  if (count_ == 0) {
    *this = o;
    return;
  }
  const double n1 = static_cast<double>(count_), n2 = static_cast<double>(o.count_);
  const double d = o.mean_ - mean_;
  mean_ += d * n2 / (n1 + n2);
  m2_ += o.m2_ + d * d * n1 * n2 / (n1 + n2);
  count_ += o.count_;
  negative_ += o.negative_;
  min_ = std::min(min_, o.min_);
  max_ = std::max(max_, o.max_);
  if (o.buckets_.size() > buckets_.size()) buckets_.resize(o.buckets_.size(), 0);
  for (size_t b = 0; b < o.buckets_.size(); ++b) buckets_[b] += o.buckets_[b];
}

void IntervalStats::add_arrival_us(int64_t t_us) {
  if (arrivals_ == 0)
    first_us_ = t_us;
  else
    intervals_.add(static_cast<double>(t_us - last_us_));
  last_us_ = t_us;
  ++arrivals_;
}

double IntervalStats::rate_hz() const {
  if (arrivals_ < 2 || last_us_ <= first_us_) return 0.0;
  return static_cast<double>(arrivals_ - 1) * 1e6 / static_cast<double>(last_us_ - first_us_);
}

SeqTracker::Step SeqTracker::observe(int64_t seq) {
  ++received_;
  if (!started_) {
    started_ = true;
    last_ = seq;
    return Step::kFirst;
  }
  if (seq == last_ + 1) {
    last_ = seq;
    return Step::kNext;
  }
  if (seq == last_) {
    ++repeats_;
    return Step::kRepeat;
  }
  if (seq < last_) {
    ++backwards_;
    return Step::kBackwards;  // last_ kept: a late packet does not rewind the stream
  }
  ++gaps_;
  missing_ += static_cast<uint64_t>(seq - last_ - 1);
  last_ = seq;
  return Step::kGap;
}

const char* to_string(SeqTracker::Step s) {
  switch (s) {
    case SeqTracker::Step::kFirst:
      return "first";
    case SeqTracker::Step::kNext:
      return "next";
    case SeqTracker::Step::kGap:
      return "gap";
    case SeqTracker::Step::kRepeat:
      return "repeat";
    case SeqTracker::Step::kBackwards:
      return "backwards";
  }
  return "?";
}

}  // namespace tether

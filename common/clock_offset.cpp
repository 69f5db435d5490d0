#include "common/clock_offset.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

namespace tether {

ClockOffsetEstimator::ClockOffsetEstimator(ClockOffsetConfig config) : cfg_(config) {}

ClockOffsetEstimator::Drift ClockOffsetEstimator::drift() const {
  Drift d{0, cfg_.drift_prior_ppm * 1e-6};
  if (window_.size() < 3 || window_.back().at_us - window_.front().at_us < cfg_.min_drift_span_s * 1e6) return d;
  // The slope of the bounds' envelope, not of every midpoint: the window is cut into kDriftBins
  // spans of time, and each span's tightest upper and lower bound give one midpoint. A tightest
  // bound is within the quickest delay's excess of the truth (tens of microseconds over a few
  // hundred exchanges), a single midpoint within half its round trip's asymmetry (milliseconds),
  // so the line through the spans' midpoints is ten times steadier than a fit of all midpoints.
  const double t0 = window_.front().at_us, span = window_.back().at_us - t0;
  struct Bin {
    double low = -std::numeric_limits<double>::infinity(), high = std::numeric_limits<double>::infinity();
    double t_low = 0, t_high = 0;
    int n = 0;
  };
  Bin bins[kDriftBins];
  for (const Sample& s : window_) {
    Bin& b = bins[std::min(kDriftBins - 1, static_cast<int>((s.at_us - t0) / span * kDriftBins))];
    ++b.n;
    if (s.low_us > b.low) b.low = s.low_us, b.t_low = s.at_us;
    if (s.high_us < b.high) b.high = s.high_us, b.t_high = s.at_us;
  }
  double t[kDriftBins], m[kDriftBins];
  int k = 0;
  for (const Bin& b : bins) {
    if (b.n < 3) continue;  // too few exchanges for a tight envelope
    t[k] = 0.5 * (b.t_low + b.t_high);
    m[k] = 0.5 * (b.low + b.high);
    ++k;
  }
  if (k < 4) return d;
  double tm = 0, mm = 0;
  for (int i = 0; i < k; ++i) tm += t[i] / k, mm += m[i] / k;
  double stt = 0, stm = 0;
  for (int i = 0; i < k; ++i) stt += (t[i] - tm) * (t[i] - tm), stm += (t[i] - tm) * (m[i] - mm);
  if (stt <= 0) return d;
  d.rate = stm / stt;
  double ss = 0;
  for (int i = 0; i < k; ++i) {
    const double r = m[i] - mm - d.rate * (t[i] - tm);
    ss += r * r;
  }
  // Few points: the standard error is itself uncertain, so the bound is four of them (Student's
  // t at 8 degrees of freedom puts 99.5 % inside 3.4).
  const double slope_se = std::sqrt(ss / (k - 2) / stt);
  d.error = std::max(cfg_.drift_floor_ppm * 1e-6, 4 * slope_se);
  return d;
}

bool ClockOffsetEstimator::intersect(double now_us, const Drift& drift, double* low, double* high) const {
  *low = -std::numeric_limits<double>::infinity();
  *high = std::numeric_limits<double>::infinity();
  for (const Sample& s : window_) {
    const double age = now_us - s.at_us;
    *low = std::max(*low, s.low_us + drift.rate * age - drift.error * std::abs(age));
    *high = std::min(*high, s.high_us + drift.rate * age + drift.error * std::abs(age));
  }
  return *low <= *high;
}

void ClockOffsetEstimator::trim(double newest_us) {
  while (window_.size() > 1 && window_.front().at_us < newest_us - cfg_.window_s * 1e6) window_.pop_front();
}

ClockOffsetEstimator::Verdict ClockOffsetEstimator::add(const ClockExchange& x, std::string* why) {
  const Micros round_trip = x.t4 - x.t1, turnaround = x.t3 - x.t2;
  const char* bad = round_trip < 0            ? "the answer came back before the request left (t4 < t1)"
                    : turnaround < 0          ? "the remote answered before it received (t3 < t2)"
                    : turnaround > round_trip ? "the remote's turnaround is longer than the round trip"
                                              : nullptr;
  if (bad) {
    ++refused_;
    if (why) *why = bad;
    return Verdict::kRefused;
  }
  // Widened by what the clocks may drift apart during the exchange itself.
  const double during = cfg_.drift_prior_ppm * 1e-6 * static_cast<double>(round_trip);
  const Sample s{0.5 * (static_cast<double>(x.t1) + static_cast<double>(x.t4)), static_cast<double>(x.t3 - x.t4) - during,
                 static_cast<double>(x.t2 - x.t1) + during};
  if (!window_.empty()) {
    double low = 0, high = 0;
    const bool consistent = intersect(s.at_us, drift(), &low, &high);
    if (!consistent || s.high_us < low - cfg_.step_margin_us || s.low_us > high + cfg_.step_margin_us) {
      ++steps_;
      window_.clear();
      window_.push_back(s);
      if (why) *why = "the offset moved outside what the last exchanges allow: a clock stepped";
      return Verdict::kStep;
    }
  }
  window_.push_back(s);
  trim(s.at_us);
  return Verdict::kAccepted;
}

ClockOffset ClockOffsetEstimator::estimate(Micros now_us) const {
  ClockOffset o;
  o.exchanges = static_cast<int>(window_.size());
  if (window_.empty()) return o;
  const double now = std::max(static_cast<double>(now_us), window_.back().at_us);
  const Drift d = drift();
  double low = 0, high = 0;
  if (!intersect(now, d, &low, &high)) return o;  // the drift bound was wrong: no estimate
  o.offset_us = 0.5 * (low + high);
  o.uncertainty_us = 0.5 * (high - low);
  o.drift_ppm = d.rate * 1e6;
  o.drift_error_ppm = d.error * 1e6;
  o.min_round_trip_us = std::numeric_limits<double>::infinity();
  for (const Sample& s : window_) o.min_round_trip_us = std::min(o.min_round_trip_us, s.high_us - s.low_us);
  o.newest_us = static_cast<Micros>(window_.back().at_us);
  o.valid = o.exchanges >= cfg_.min_exchanges;
  return o;
}

Micros ClockOffsetEstimator::to_reference(Micros remote_us, Micros now_us, double* uncertainty_us) const {
  const ClockOffset o = estimate(now_us);
  // + 0.5 us: the offset is rounded to a whole microsecond.
  if (uncertainty_us) *uncertainty_us = o.valid ? o.uncertainty_us + 0.5 : std::numeric_limits<double>::infinity();
  return remote_us - static_cast<Micros>(std::llround(o.offset_us));
}

}  // namespace tether

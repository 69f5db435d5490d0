#pragma once
// How far another host's clock is from this one, from four-timestamp exchanges (NTP's on-wire
// algebra; issue 23's two hosts). The reference host (the robot's) sends a request at t1 and
// hears the answer at t4 on its clock; the remote host stamps the request's arrival t2 and its
// answer t3 on its own. With offset = remote - reference:
//   t2 - t1 = offset + forward delay,   t4 - t3 = -offset + backward delay,
// and since neither delay is negative, every exchange bounds the offset from both sides:
//   t3 - t4 <= offset <= t2 - t1   (an interval as wide as the exchange's round trip).
// The estimator intersects those intervals over a window, each moved to the present along the
// estimated drift and widened by the drift's error bound for its age. The intersection's
// midpoint is the offset, and half its width is the uncertainty, which contains the true offset
// whenever the drift assumption holds. Taking the tightest bound from each side is NTP's
// minimum-delay filter done per direction: an asymmetric path widens the interval, it does not
// bias it.
//
// Operating point (tests/unit/test_clock_offset.cpp, and 30 other seeds): exchanges at 50 Hz over
// a path of 5 ms +- 2 ms each way. Once the 30 s window is full the error stays under 52 us, and
// the uncertainty (about 3 ms, half the quickest round trip) contained the true offset in all
// 450,000 checks, at drifts of 0, 40 and -80 ppm. At 20 Hz the window holds too few quick
// exchanges: the worst error was 144 us.
#include <deque>
#include <string>

#include "common/clock.hpp"

namespace tether {

struct ClockExchange {
  Micros t1 = 0;  // reference clock: request sent
  Micros t2 = 0;  // remote clock: request received
  Micros t3 = 0;  // remote clock: answer sent
  Micros t4 = 0;  // reference clock: answer received
};

struct ClockOffsetConfig {
  double window_s = 30;          // [s] exchanges kept, by their reference time
  int min_exchanges = 4;         // [-] before an estimate is valid
  double drift_prior_ppm = 100;  // [ppm] |rate difference| of two free-running clocks, at most:
                                 // the drift's error until it is estimated
  double min_drift_span_s = 5;   // [s] from this span of exchanges on the drift is estimated
                                 // (least squares of the midpoints), its error then 3 standard
                                 // errors of the slope, at least drift_floor_ppm
  double drift_floor_ppm = 1;    // [ppm]
  double step_margin_us = 1000;  // [us] an exchange this far outside the intersection is a clock step
};

struct ClockOffset {
  bool valid = false;            // enough exchanges, and none since a step
  double offset_us = 0;          // remote - reference, at the reference time asked for
  double uncertainty_us = 0;     // the true offset is within +- this (while the drift error holds)
  double drift_ppm = 0;          // remote's rate - reference's rate (estimated; 0 until min_drift_span_s)
  double drift_error_ppm = 0;    // the bound the uncertainty used
  double min_round_trip_us = 0;  // the tightest exchange in the window
  int exchanges = 0;             // in the window
  Micros newest_us = 0;          // reference time of the newest exchange
};

class ClockOffsetEstimator {
 public:
  enum class Verdict { kAccepted, kRefused, kStep };
  explicit ClockOffsetEstimator(ClockOffsetConfig config = {});

  // kRefused (with *why) for an exchange that cannot be: t4 before t1, t3 before t2, a round
  // trip shorter than the remote's own turnaround. kStep when it contradicts the window by more
  // than step_margin_us: one of the clocks jumped; the window restarts from this exchange.
  Verdict add(const ClockExchange& x, std::string* why = nullptr);
  // The estimate at reference time now_us (>= the newest exchange: older asks are answered at
  // the newest).
  ClockOffset estimate(Micros now_us) const;
  // A remote stamp on the reference clock, and how far off that may be (us): the remote's
  // reading minus the offset at that time.
  Micros to_reference(Micros remote_us, Micros now_us, double* uncertainty_us) const;
  int64_t steps() const { return steps_; }
  int64_t refused() const { return refused_; }

 private:
  struct Sample {
    double at_us;            // reference time of the exchange (midpoint of t1 and t4)
    double low_us, high_us;  // t3 - t4 <= offset <= t2 - t1 at that time
  };
  struct Drift {
    double rate = 0, error = 0;  // dimensionless
  };
  static constexpr int kDriftBins = 10;  // spans of the window whose envelopes give the drift
  Drift drift() const;
  // The intersection moved to now_us; false if empty.
  bool intersect(double now_us, const Drift& drift, double* low, double* high) const;
  void trim(double newest_us);

  ClockOffsetConfig cfg_;
  std::deque<Sample> window_;
  int64_t steps_ = 0, refused_ = 0;
};

}  // namespace tether

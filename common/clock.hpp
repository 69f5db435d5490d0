#pragma once
// Time for Tether. Nodes never read the clock directly: they are handed a Clock, so the same
// node code runs against the host clock in real time and a manual clock in lockstep.
#include <cstdint>
#include <string>

namespace tether {

// Microseconds on the Tether host clock (see lcmtypes/tether/trace_t.lcm for which clock).
using Micros = int64_t;

constexpr Micros kMicrosPerSecond = 1'000'000;
constexpr double to_seconds(Micros us) {
  return static_cast<double>(us) * 1e-6;
}
constexpr Micros from_seconds(double s) {
  return static_cast<Micros>(s * 1e6 + (s >= 0 ? 0.5 : -0.5));
}
// Period of a rate; throws std::invalid_argument for a rate that is not positive and finite.
Micros period_from_rate_hz(double rate_hz);

// A message's own stamp is fresh when it is known (> 0) and within max_age of now either way: a
// replayed log's stamps are old, a clock that is off puts them in the future.
inline bool stamp_fresh(Micros stamp_us, Micros now_us, Micros max_age_us) {
  return stamp_us > 0 && now_us - stamp_us <= max_age_us && stamp_us - now_us <= max_age_us;
}

class Clock {
 public:
  virtual ~Clock() = default;
  virtual Micros now_us() const = 0;
};

// CLOCK_MONOTONIC: shared by all processes on one host, never steps.
class SystemClock final : public Clock {
 public:
  Micros now_us() const override;
};

// Set by the lockstep scheduler (or a test). Time never goes backwards.
class ManualClock final : public Clock {
 public:
  explicit ManualClock(Micros start_us = 0) : now_us_(start_us) {}
  Micros now_us() const override { return now_us_; }
  // Throws std::logic_error when t_us is earlier than now.
  void set_us(Micros t_us);
  void advance_us(Micros dt_us) { set_us(now_us_ + dt_us); }

 private:
  Micros now_us_;
};

// Another host's clock in lockstep: the scheduler's clock plus that host's offset (which a test
// may step, as a host's clock can be stepped).
class OffsetClock final : public Clock {
 public:
  OffsetClock(const Clock& base, Micros offset_us) : base_(base), offset_us_(offset_us) {}
  Micros now_us() const override { return base_.now_us() + offset_us_; }
  Micros offset_us() const { return offset_us_; }
  void set_offset_us(Micros offset_us) { offset_us_ = offset_us; }

 private:
  const Clock& base_;
  Micros offset_us_;
};

// Wall-clock time for humans (manifests, file names): "2026-12-13T07:09:04Z".
std::string wall_clock_iso8601();

}  // namespace tether

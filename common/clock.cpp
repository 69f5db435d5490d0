#include "common/clock.hpp"

#include <cmath>
#include <ctime>
#include <stdexcept>

namespace tether {

Micros period_from_rate_hz(double rate_hz) {
  if (!std::isfinite(rate_hz) || rate_hz <= 0.0)
    throw std::invalid_argument("rate must be positive and finite, got " + std::to_string(rate_hz));
  return std::max<Micros>(1, from_seconds(1.0 / rate_hz));
}

Micros SystemClock::now_us() const {
  timespec ts{};
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return static_cast<Micros>(ts.tv_sec) * kMicrosPerSecond + ts.tv_nsec / 1000;
}

void ManualClock::set_us(Micros t_us) {
  if (t_us < now_us_)
    throw std::logic_error("ManualClock: time went backwards (" + std::to_string(t_us) + " < " + std::to_string(now_us_) + ")");
  now_us_ = t_us;
}

std::string wall_clock_iso8601() {
  std::time_t t = std::time(nullptr);
  std::tm tm{};
  gmtime_r(&t, &tm);
  char buf[32];
  std::strftime(buf, sizeof buf, "%Y-%m-%dT%H:%M:%SZ", &tm);
  return buf;
}

}  // namespace tether

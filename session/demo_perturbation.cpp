#include "session/demo_perturbation.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>

#include "common/random.hpp"

namespace tether {

std::string DemoPerturbationConfig::label(uint64_t seed) const {
  char s[160];
  std::snprintf(s, sizeof s, "dart sigma_m=%g tau_s=%g smooth_s=%g fade_in_s=%g seed=%llu", sigma_m, tau_s, smooth_s, fade_in_s,
                static_cast<unsigned long long>(seed));
  return s;
}

void DemoPerturbation::reset(uint64_t seed) {
  rng_ = seed ^ 0xDA57DA57ull;
  ou_.setZero();
  smooth_.setZero();
  last_us_ = -1;
  engaged_since_ = -1;
  sum_sq_ = max_ = 0;
  count_ = 0;
}

Eigen::Vector3d DemoPerturbation::offset(Micros now, bool engaged) {
  if (!cfg_.enabled()) return Eigen::Vector3d::Zero();
  const double dt = last_us_ < 0 ? 0.0 : std::max(0.0, to_seconds(now - last_us_));
  last_us_ = now;
  // Exact OU update for any step: the process stays stationary at sigma whatever the target rate.
  const double a = std::exp(-dt / cfg_.tau_s);
  const double b = cfg_.sigma_m * std::sqrt(std::max(0.0, 1.0 - a * a));
  for (int i = 0; i < 3; ++i) ou_[i] = a * ou_[i] + b * normal01(rng_);
  smooth_ += (ou_ - smooth_) * (1.0 - std::exp(-dt / cfg_.smooth_s));
  if (!engaged) {
    engaged_since_ = -1;
    return Eigen::Vector3d::Zero();
  }
  if (engaged_since_ < 0) engaged_since_ = now;
  const double fade = cfg_.fade_in_s > 0 ? std::min(1.0, to_seconds(now - engaged_since_) / cfg_.fade_in_s) : 1.0;
  const Eigen::Vector3d d = fade * smooth_;
  sum_sq_ += d.squaredNorm();
  max_ = std::max(max_, d.norm());
  ++count_;
  return d;
}

double DemoPerturbation::applied_rms_m() const {
  return count_ ? std::sqrt(sum_sq_ / static_cast<double>(count_)) : 0.0;
}

}  // namespace tether

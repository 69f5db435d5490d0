#pragma once
// DART (Laskey et al. 2017) for the scripted demonstrations: the executed target is perturbed and
// the recorded label stays the operator's clean target. The perturbation is a smooth random offset
// of the TCP target's position (an Ornstein-Uhlenbeck process, low-passed once so the servo is not
// asked to follow white noise), applied between the mapper and the servo in a lockstep session
// only. The mapper's TETHER_TARGET, which the logger records and the dataset labels from, is never
// touched; the operator sees the perturbed TCP and corrects, so the demonstrations contain the
// corrections a policy needs when it drifts off the demonstrated path. Pure: time passed in.
#include <Eigen/Core>
#include <cstdint>
#include <string>

#include "common/clock.hpp"

namespace tether {

struct DemoPerturbationConfig {
  double sigma_m = 0;      // [m] stationary std of the driving OU process per axis; 0 = off
  double tau_s = 0.5;      // [s] its correlation time
  double smooth_s = 0.2;   // [s] time constant of the low pass after it
  double fade_in_s = 0.5;  // [s] after every clutch engage the offset grows from 0 over this
  bool enabled() const { return sigma_m > 0; }
  // The manifest label: "dart sigma_m=0.004 tau_s=0.5 smooth_s=0.2 seed=..."
  std::string label(uint64_t seed) const;
};

class DemoPerturbation {
 public:
  explicit DemoPerturbation(DemoPerturbationConfig config) : cfg_(config) {}
  // A new episode: zero offset, noise drawn from seed.
  void reset(uint64_t seed);
  // The offset to add to a target arriving at now_us; zero while the clutch is open.
  Eigen::Vector3d offset(Micros now_us, bool engaged);
  // What was applied this episode (engaged targets only), for the manifest and the tests.
  double applied_rms_m() const;
  double applied_max_m() const { return max_; }
  const DemoPerturbationConfig& config() const { return cfg_; }

 private:
  DemoPerturbationConfig cfg_;
  uint64_t rng_ = 1;
  Eigen::Vector3d ou_ = Eigen::Vector3d::Zero(), smooth_ = Eigen::Vector3d::Zero();
  Micros last_us_ = -1, engaged_since_ = -1;
  double sum_sq_ = 0, max_ = 0;
  int64_t count_ = 0;
};

}  // namespace tether

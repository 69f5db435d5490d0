#pragma once
// A tiny seeded generator whose output is the same on every platform and standard library
// (std:: distributions are not), so a seed means the same cube pose, tremor and sample set
// everywhere.
#include <algorithm>
#include <cmath>
#include <cstdint>

namespace tether {

inline uint64_t splitmix64(uint64_t& state) {
  uint64_t z = (state += 0x9e3779b97f4a7c15ull);
  z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ull;
  z = (z ^ (z >> 27)) * 0x94d049bb133111ebull;
  return z ^ (z >> 31);
}

// Uniform in [0, 1).
inline double uniform01(uint64_t& state) {
  return static_cast<double>(splitmix64(state) >> 11) * 0x1.0p-53;
}

// Standard normal (Box-Muller, two uniform draws per value): tremor, rehearsal noise, DART.
inline double normal01(uint64_t& state) {
  const double u1 = std::max(uniform01(state), 1e-300), u2 = uniform01(state);
  return std::sqrt(-2.0 * std::log(u1)) * std::cos(2.0 * M_PI * u2);
}

}  // namespace tether

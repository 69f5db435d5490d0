#pragma once
// Test buses: every test gets its own UDP port with ttl=0 (never LCM's default bus), and
// deploy/run-tests runs the suite inside a private network namespace that has only loopback.
#include <unistd.h>

#include <atomic>
#include <string>

namespace tether::testing {

// A port no other test process uses at the same time: pid-derived base plus a per-call offset.
inline int unique_test_port() {
  static std::atomic<int> calls{0};
  return 20000 + static_cast<int>((getpid() * 7) % 20000) + calls.fetch_add(1);
}

inline std::string unique_test_lcm_url() {
  return "udpm://239.255.76.67:" + std::to_string(unique_test_port()) + "?ttl=0";
}

}  // namespace tether::testing

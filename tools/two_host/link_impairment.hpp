#pragma once
// What the two-host rig's link does to each datagram (tether-link, tools/two_host/README.md): the
// netem knobs this kernel lacks, decided per datagram and pure (a seeded generator in, a
// departure time or a drop out), so the schedule is tested without sockets.
#include <cstdint>
#include <optional>
#include <random>
#include <string>
#include <vector>

namespace tether {

struct Impairment {
  double delay_ms = 0;   // [ms] every datagram, one way
  double jitter_ms = 0;  // [ms] plus a uniform draw in [-jitter, +jitter] (order kept: FIFO)
  double loss = 0;       // [0..1] dropped, independently
  double reorder = 0;    // [0..1] held back reorder_gap_ms more, and overtaken by the next ones
  double reorder_gap_ms = 10;
  double duplicate = 0;        // [0..1] sent twice (the copy 0.1 ms later)
  double rate_kbps = 0;        // [kbit/s] serialization at this rate, 0 = unlimited
  double queue_bytes = 256e3;  // [bytes] a rate-limited queue holds at most this; more is dropped
  bool down = false;           // partition: nothing passes
};

// "delay_ms=20 jitter_ms=5 loss=0.05", "down", "up": applied onto base. Throws std::invalid_argument
// (one line) on an unknown key or a value out of range.
Impairment parse_impairment(const std::string& spec, Impairment base);
std::string describe(const Impairment& m);

struct LinkCounts {
  int64_t in = 0, out = 0, lost = 0, partitioned = 0, overflow = 0, duplicated = 0, reordered = 0;
  int64_t bytes_out = 0;
};

// One direction of the link.
class LinkDirection {
 public:
  explicit LinkDirection(uint64_t seed) : rng_(seed) {}
  void set(const Impairment& m) { m_ = m; }
  const Impairment& impairment() const { return m_; }
  // The departure times (us, the relay's clock) of a datagram of `bytes` that arrived at now_us:
  // empty when it is dropped, two when duplicated.
  std::vector<int64_t> schedule(int64_t now_us, size_t bytes);
  const LinkCounts& counts() const { return counts_; }

 private:
  Impairment m_;
  std::mt19937_64 rng_;
  int64_t last_departure_us_ = 0;  // FIFO: jitter never reorders on its own
  int64_t wire_free_us_ = 0;       // rate limit: when the wire is free again
  LinkCounts counts_;
};

}  // namespace tether

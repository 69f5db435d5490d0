#include "tools/two_host/link_impairment.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <sstream>
#include <stdexcept>

namespace tether {

Impairment parse_impairment(const std::string& spec, Impairment m) {
  std::istringstream in(spec);
  for (std::string word; in >> word;) {
    if (word == "down") {
      m.down = true;
      continue;
    }
    if (word == "up") {
      m.down = false;
      continue;
    }
    if (word == "clear") {
      m = Impairment{};
      continue;
    }
    const size_t eq = word.find('=');
    if (eq == std::string::npos) throw std::invalid_argument("'" + word + "': expected key=value, down, up or clear");
    const std::string key = word.substr(0, eq);
    double v = 0;
    try {
      size_t used = 0;
      v = std::stod(word.substr(eq + 1), &used);
      if (used != word.size() - eq - 1) throw std::invalid_argument("trailing");
    } catch (const std::exception&) {
      throw std::invalid_argument("'" + word + "': the value is not a number");
    }
    auto need = [&](double lo, double hi) {
      if (!std::isfinite(v) || v < lo || v > hi)
        throw std::invalid_argument("'" + word + "': " + key + " must be in [" + std::to_string(lo) + ", " + std::to_string(hi) +
                                    "]");
    };
    if (key == "delay_ms")
      need(0, 10000), m.delay_ms = v;
    else if (key == "jitter_ms")
      need(0, 10000), m.jitter_ms = v;
    else if (key == "loss")
      need(0, 1), m.loss = v;
    else if (key == "reorder")
      need(0, 1), m.reorder = v;
    else if (key == "reorder_gap_ms")
      need(0, 10000), m.reorder_gap_ms = v;
    else if (key == "duplicate")
      need(0, 1), m.duplicate = v;
    else if (key == "rate_kbps")
      need(0, 1e7), m.rate_kbps = v;
    else if (key == "queue_bytes")
      need(1500, 1e9), m.queue_bytes = v;
    else
      throw std::invalid_argument("'" + key +
                                  "': known keys are delay_ms, jitter_ms, loss, reorder, reorder_gap_ms, duplicate, rate_kbps, "
                                  "queue_bytes (and the words down, up, clear)");
  }
  if (m.jitter_ms > m.delay_ms) throw std::invalid_argument("jitter_ms must not exceed delay_ms (no negative delay)");
  return m;
}

std::string describe(const Impairment& m) {
  if (m.down) return "down (partition)";
  char b[240];
  std::snprintf(b, sizeof b, "delay %.1f ms +- %.1f, loss %.3f, reorder %.3f (gap %.0f ms), duplicate %.3f, rate %s", m.delay_ms,
                m.jitter_ms, m.loss, m.reorder, m.reorder_gap_ms, m.duplicate,
                m.rate_kbps > 0 ? (std::to_string(static_cast<int64_t>(m.rate_kbps)) + " kbit/s").c_str() : "unlimited");
  return b;
}

std::vector<int64_t> LinkDirection::schedule(int64_t now_us, size_t bytes) {
  ++counts_.in;
  std::uniform_real_distribution<double> u(0, 1);
  if (m_.down) {
    ++counts_.partitioned;
    return {};
  }
  if (m_.loss > 0 && u(rng_) < m_.loss) {
    ++counts_.lost;
    return {};
  }
  double delay_us = m_.delay_ms * 1e3;
  if (m_.jitter_ms > 0) delay_us += (2 * u(rng_) - 1) * m_.jitter_ms * 1e3;
  int64_t at = now_us + static_cast<int64_t>(std::llround(delay_us));
  if (m_.rate_kbps > 0) {  // the wire serializes: a datagram waits for the ones before it
    const int64_t start = std::max(now_us, wire_free_us_);
    const double ahead_bytes = static_cast<double>(start - now_us) * m_.rate_kbps / 8e3;  // still on the queue
    if (ahead_bytes + static_cast<double>(bytes) > m_.queue_bytes) {
      ++counts_.overflow;
      return {};
    }
    wire_free_us_ = start + static_cast<int64_t>(std::llround(static_cast<double>(bytes) * 8e3 / m_.rate_kbps));
    at = std::max(at, wire_free_us_);
  }
  std::vector<int64_t> out;
  if (m_.reorder > 0 && u(rng_) < m_.reorder) {
    ++counts_.reordered;
    out.push_back(at + static_cast<int64_t>(std::llround(m_.reorder_gap_ms * 1e3)));  // overtaken; not the FIFO's tail
  } else {
    at = std::max(at, last_departure_us_);
    last_departure_us_ = at;
    out.push_back(at);
  }
  if (m_.duplicate > 0 && u(rng_) < m_.duplicate) {
    ++counts_.duplicated;
    out.push_back(out.back() + 100);
  }
  counts_.out += static_cast<int64_t>(out.size());
  counts_.bytes_out += static_cast<int64_t>(out.size() * bytes);
  return out;
}

}  // namespace tether

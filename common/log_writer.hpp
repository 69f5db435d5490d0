#pragma once
// Writes typed messages into an LCM event log (the lcm-logger format), for tools that record a
// slice of the bus themselves and for tests that make small logs. The timestamp is whatever the
// caller passes (a receive time: never use it for latency, the trace stamps are in the message).
#include <lcm/lcm-cpp.hpp>

#include <cstdint>
#include <stdexcept>
#include <string>
#include <vector>

#include "common/decode.hpp"

namespace tether {

class TypedLogWriter {
 public:
  // Throws std::runtime_error("<path>: cannot write") when the file cannot be opened.
  explicit TypedLogWriter(const std::string& path) : log_(path, "w") {
    if (!log_.good()) throw std::runtime_error(path + ": cannot write the LCM log");
  }
  template <class Msg>
  void write(const std::string& channel, const Msg& m, int64_t utime) {
    encode_into(m, buf_);
    lcm::LogEvent e{};
    e.eventnum = events_++;
    e.timestamp = utime;
    e.channel = channel;
    e.datalen = static_cast<int32_t>(buf_.size());
    e.data = buf_.data();
    log_.writeEvent(&e);
  }
  int64_t events() const { return events_; }

 private:
  lcm::LogFile log_;
  std::vector<uint8_t> buf_;
  int64_t events_ = 0;
};

}  // namespace tether

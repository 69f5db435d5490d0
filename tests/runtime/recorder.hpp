#pragma once
// Records every message on a bus (channel + raw bytes), in arrival order: lockstep's in-process
// bus, or an lcm::LCM instance on a live one.
#include <lcm/lcm-cpp.hpp>

#include "common/transport/bus.hpp"

#include <string>
#include <vector>

namespace tether::testing {

struct RecordedMessage {
  std::string channel;
  std::vector<uint8_t> bytes;
  bool operator==(const RecordedMessage&) const = default;
};

class BusRecorder {
 public:
  explicit BusRecorder(lcm::LCM& lcm, const std::string& regex = ".*") {
    lcm.subscribe(regex, &BusRecorder::on, this)->setQueueCapacity(100000);
  }
  explicit BusRecorder(Bus& bus, const std::string& regex = ".*") { bus.subscribe(regex, &BusRecorder::on, this, 100000); }
  const std::vector<RecordedMessage>& messages() const { return messages_; }
  template <class Msg>
  std::vector<Msg> decoded(const std::string& channel) const;

 private:
  void on(const lcm::ReceiveBuffer* rb, const std::string& channel) {
    const auto* d = static_cast<const uint8_t*>(rb->data);
    messages_.push_back({channel, std::vector<uint8_t>(d, d + rb->data_size)});
  }
  std::vector<RecordedMessage> messages_;
};

template <class Msg>
std::vector<Msg> decode_channel(const std::vector<RecordedMessage>& messages, const std::string& channel);

template <class Msg>
std::vector<Msg> BusRecorder::decoded(const std::string& channel) const {
  return decode_channel<Msg>(messages_, channel);
}

}  // namespace tether::testing

#include "common/runtime.hpp"
#include "tests/support/pingpong.hpp"

namespace tether::testing {

// The reference run: pong (added first, 30 ms summaries) answers `pings` seeded pings sent
// every 10 ms, in lockstep until the ping stops. Returns everything that crossed the bus.
inline std::vector<RecordedMessage> lockstep_pingpong(uint64_t seed, int64_t pings) {
  Lockstep ls;
  PongNode pong(0, 30'000);
  PingNode ping(seed, pings, 10'000);
  ls.add(pong);
  ls.add(ping);
  BusRecorder rec(ls.bus());
  ls.run_for(1000 * kMicrosPerSecond);
  ls.shutdown();
  return rec.messages();
}

template <class Msg>
std::vector<Msg> decode_channel(const std::vector<RecordedMessage>& messages, const std::string& channel) {
  std::vector<Msg> out;
  for (const auto& m : messages)
    if (m.channel == channel) {
      Msg msg;
      if (!decode_only(m.bytes.data(), m.bytes.size(), msg)) out.push_back(msg);  // sealed or plain
    }
  return out;
}

}  // namespace tether::testing

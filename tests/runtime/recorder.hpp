#pragma once
// Records every message on an LCM instance (channel + raw bytes), in arrival order.
#include <lcm/lcm-cpp.hpp>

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
    sub_ = lcm.subscribe(regex, &BusRecorder::on, this);
    sub_->setQueueCapacity(100000);
  }
  const std::vector<RecordedMessage>& messages() const { return messages_; }
  template <class Msg>
  std::vector<Msg> decoded(const std::string& channel) const {
    std::vector<Msg> out;
    for (const auto& m : messages_)
      if (m.channel == channel) {
        Msg msg;
        if (msg.decode(m.bytes.data(), 0, static_cast<int>(m.bytes.size())) > 0) out.push_back(msg);
      }
    return out;
  }

 private:
  void on(const lcm::ReceiveBuffer* rb, const std::string& channel) {
    const auto* d = static_cast<const uint8_t*>(rb->data);
    messages_.push_back({channel, std::vector<uint8_t>(d, d + rb->data_size)});
  }
  lcm::Subscription* sub_;
  std::vector<RecordedMessage> messages_;
};

}  // namespace tether::testing

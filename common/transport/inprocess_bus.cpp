#include "common/transport/inprocess_bus.hpp"

#include <time.h>

namespace tether {

int InProcessBus::publish(const std::string& channel, const void* data, unsigned size) {
  timespec ts{};
  clock_gettime(CLOCK_REALTIME, &ts);  // LCM's receive stamp is wall clock (memq's was too)
  const auto* p = static_cast<const uint8_t*>(data);
  std::lock_guard<std::mutex> lock(mutex_);
  Message m;
  if (!spare_.empty()) {
    m = std::move(spare_.back());
    spare_.pop_back();
  }
  m.channel.assign(channel);
  m.data.assign(p, p + size);
  m.recv_utime = static_cast<int64_t>(ts.tv_sec) * 1'000'000 + ts.tv_nsec / 1000;
  queue_.push_back(std::move(m));
  return 0;
}

size_t InProcessBus::queued() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return queue_.size();
}

int InProcessBus::handle_ready(int max_messages) {
  int delivered = 0;
  while (delivered < max_messages) {
    Message m;
    {
      std::lock_guard<std::mutex> lock(mutex_);
      if (queue_.empty()) break;
      m = std::move(queue_.front());
      queue_.pop_front();
    }
    subs_.dispatch(m.channel, lcm::ReceiveBuffer{m.data.data(), static_cast<uint32_t>(m.data.size()), m.recv_utime});
    ++delivered;
    std::lock_guard<std::mutex> lock(mutex_);
    if (spare_.size() < 64) spare_.push_back(std::move(m));
  }
  return delivered;
}

}  // namespace tether

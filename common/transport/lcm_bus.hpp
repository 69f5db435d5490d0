#pragma once
// Bus over an lcm::LCM instance: lockstep's memq://, file:// and udpm:// through LCM's own receive
// thread (TETHER_TRANSPORT=lcm). See common/transport/bus.hpp.
#include <memory>
#include <set>
#include <sys/types.h>

#include "common/transport/bus.hpp"

namespace tether {

// Opens an LCM instance; throws std::runtime_error with a one-line reason when it cannot.
std::unique_ptr<lcm::LCM> open_lcm(const std::string& url);

class LcmBus final : public Bus {
 public:
  // Opens the URL; throws one line when LCM cannot.
  explicit LcmBus(const std::string& url);
  // Talks through an instance the caller keeps alive (lockstep's memq bus, a test's).
  LcmBus(lcm::LCM& lcm, std::string url);
  ~LcmBus() override;

  int publish(const std::string& channel, const void* data, unsigned size) override;
  void unsubscribe(BusSubscription* s) override;
  int fileno() override;
  int handle_ready(int max_messages) override;
  void filter_channels(const std::optional<std::vector<std::string>>& channels, std::string* why) override;
  lcm::LCM& lcm() { return lcm_; }

 protected:
  BusSubscription* add_subscription(const std::string& channel, Handler fn, int queue_capacity) override;

 private:
  struct Sub;
  std::unique_ptr<lcm::LCM> owned_;
  lcm::LCM& lcm_;
  std::string url_;
  std::set<ino_t> inherited_;  // UDP sockets on the port before LCM opened its own: not ours to filter
  std::vector<std::unique_ptr<Sub>> subs_;
};

}  // namespace tether

#include "common/transport/lcm_bus.hpp"

#include <algorithm>
#include <stdexcept>

#include "common/bus_filter.hpp"

namespace tether {

struct LcmBus::Sub final : BusSubscription {
  Handler fn;
  lcm::Subscription* lcm_sub = nullptr;
  void on(const lcm::ReceiveBuffer* rbuf, const std::string& channel) { fn(rbuf, channel); }
};

std::unique_ptr<lcm::LCM> open_lcm(const std::string& url) {
  auto lcm = std::make_unique<lcm::LCM>(url);
  if (!lcm->good()) throw std::runtime_error("cannot open the LCM bus '" + url + "' (is multicast routed? run deploy/bus-check)");
  return lcm;
}

LcmBus::LcmBus(const std::string& url) : owned_(open_lcm(url)), lcm_(*owned_), url_(url), inherited_(bus_sockets(url)) {}

LcmBus::LcmBus(lcm::LCM& lcm, std::string url) : lcm_(lcm), url_(std::move(url)), inherited_(bus_sockets(url_)) {}

LcmBus::~LcmBus() {
  for (auto& s : subs_)
    if (s->lcm_sub) lcm_.unsubscribe(s->lcm_sub);
}

int LcmBus::publish(const std::string& channel, const void* data, unsigned size) {
  return lcm_.publish(channel, data, size);
}

BusSubscription* LcmBus::add_subscription(const std::string& channel, Handler fn, int queue_capacity) {
  auto s = std::make_unique<Sub>();
  s->fn = std::move(fn);
  s->lcm_sub = lcm_.subscribe(channel, &Sub::on, s.get());
  if (!s->lcm_sub) throw std::runtime_error("cannot subscribe to " + channel);
  if (queue_capacity > 0) s->lcm_sub->setQueueCapacity(queue_capacity);
  subs_.push_back(std::move(s));
  return subs_.back().get();
}

void LcmBus::unsubscribe(BusSubscription* s) {
  auto it = std::find_if(subs_.begin(), subs_.end(), [s](const auto& p) { return p.get() == s; });
  if (it == subs_.end()) return;
  // LCM defers the removal of a subscription unsubscribed during its own dispatch; the handler
  // object must outlive that dispatch, so it is kept until the bus goes.
  lcm_.unsubscribe((*it)->lcm_sub);
  (*it)->lcm_sub = nullptr;
  (*it)->fn = [](const lcm::ReceiveBuffer*, const std::string&) {};
}

int LcmBus::fileno() {
  return lcm_.getFileno();
}

int LcmBus::handle_ready(int max_messages) {
  int n = 0;
  while (n < max_messages) {
    const int r = lcm_.handleTimeout(0);
    if (r < 0) return r;
    if (r == 0) break;
    ++n;
  }
  return n;
}

void LcmBus::filter_channels(const std::optional<std::vector<std::string>>& channels, std::string* why) {
  apply_bus_filter(url_, channels, why, inherited_);
}

}  // namespace tether

#include "common/transport/subscription_table.hpp"

#include <algorithm>
#include <stdexcept>

#include "common/bus_filter.hpp"

namespace tether {

struct SubscriptionTable::Sub final : BusSubscription {
  std::string pattern;
  bool exact = true;
  std::regex regex;
  Bus::Handler fn;
  bool dead = false;
  bool matches(const std::string& channel) const { return exact ? channel == pattern : std::regex_match(channel, regex); }
};

SubscriptionTable::SubscriptionTable() = default;
SubscriptionTable::~SubscriptionTable() = default;

BusSubscription* SubscriptionTable::add(const std::string& channel, Bus::Handler fn) {
  auto s = std::make_unique<Sub>();
  s->pattern = channel;
  s->exact = !is_channel_pattern(channel);
  if (!s->exact) {
    try {
      s->regex = std::regex(channel, std::regex::ECMAScript | std::regex::optimize);
    } catch (const std::regex_error& e) {
      throw std::runtime_error("cannot subscribe to '" + channel + "': not a regular expression (" + e.what() + ")");
    }
  }
  s->fn = std::move(fn);
  subs_.push_back(std::move(s));
  by_channel_.clear();
  return subs_.back().get();
}

void SubscriptionTable::remove(BusSubscription* s) {
  for (auto& p : subs_)
    if (p.get() == s) p->dead = true;
  by_channel_.clear();
  reap_pending_ = true;
  if (!dispatching_) reap();
}

void SubscriptionTable::reap() {
  subs_.erase(std::remove_if(subs_.begin(), subs_.end(), [](const auto& p) { return p->dead; }), subs_.end());
  reap_pending_ = false;
}

const std::vector<SubscriptionTable::Sub*>& SubscriptionTable::receivers_of(const std::string& channel) {
  auto it = by_channel_.find(channel);
  if (it != by_channel_.end()) return it->second;
  std::vector<Sub*> list;
  for (auto& s : subs_)
    if (!s->dead && s->matches(channel)) list.push_back(s.get());
  return by_channel_.emplace(channel, std::move(list)).first->second;
}

bool SubscriptionTable::dispatch(const std::string& channel, const lcm::ReceiveBuffer& rbuf) {
  // A handler may subscribe or unsubscribe (the fault relay does): the receivers are copied into
  // a reused list first, and one unsubscribed meanwhile is skipped, its object kept until the
  // outermost dispatch ends. A dispatch inside a handler (lockstep's drain from a timer) nests.
  const std::vector<Sub*>& list = receivers_of(channel);
  if (list.empty()) return false;
  std::vector<Sub*> mine;
  const bool nested = dispatching_ > 0;
  if (nested)
    mine = list;  // the outer dispatch is still iterating receivers_
  else
    receivers_ = list;
  ++dispatching_;
  for (Sub* s : nested ? mine : receivers_)
    if (!s->dead) s->fn(&rbuf, channel);
  if (--dispatching_ == 0 && reap_pending_) reap();
  return true;
}

}  // namespace tether

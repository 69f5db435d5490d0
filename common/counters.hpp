#pragma once
// Named event counters (rejects by reason, drops, ...). Ordered so heartbeats are deterministic.
#include <cstdint>
#include <map>
#include <string>
#include <string_view>

namespace tether {

class Counters {
 public:
  void add(std::string_view name, int64_t n = 1) {
    auto it = values_.find(name);
    if (it == values_.end()) it = values_.emplace(std::string(name), 0).first;
    it->second += n;
  }
  int64_t get(std::string_view name) const {
    auto it = values_.find(name);
    return it == values_.end() ? 0 : it->second;
  }
  const std::map<std::string, int64_t, std::less<>>& all() const { return values_; }

 private:
  std::map<std::string, int64_t, std::less<>> values_;
};

}  // namespace tether

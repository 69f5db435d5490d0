#pragma once
// Who may command the follower (DESIGN §5, defense in depth): one owner and lease at a time.
// A different owner or lease is rejected while the current one is alive (not expired, not
// stale); once it has lapsed, the next valid command takes the lease. Pure logic, no I/O.
#include <cstdint>
#include <string>
#include <vector>

#include <tether/joint_command_t.hpp>

#include "common/clock.hpp"

namespace tether {

class CommandGate {
 public:
  enum class Verdict { kAccepted, kTakeover, kNotOwner, kExpired, kSeqNotIncreasing, kJointMismatch };

  explicit CommandGate(std::vector<std::string> joint_names) : joint_names_(std::move(joint_names)) {}

  // stale_timeout_us: how long after its last accepted command a lease counts as lapsed.
  Verdict check(const joint_command_t& c, Micros now_us, Micros stale_timeout_us);

  bool has_owner() const { return !owner_.empty(); }
  const std::string& owner() const { return owner_; }
  int64_t lease_id() const { return lease_id_; }
  Micros last_accept_us() const { return last_accept_us_; }
  int64_t last_seq() const { return last_seq_; }
  void clear() { owner_.clear(); }

 private:
  std::vector<std::string> joint_names_;
  std::string owner_;
  int64_t lease_id_ = 0, last_seq_ = -1, lease_expiry_us_ = 0;
  Micros last_accept_us_ = 0;
};

const char* to_string(CommandGate::Verdict v);

}  // namespace tether

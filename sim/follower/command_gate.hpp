#pragma once
// Who may command the follower (docs/design.md, "Authority"; defense in depth): one owner and
// lease at a time, and only the holder the authority announces (TETHER_LEASE).
//   - A command from anyone but the announced holder is refused (not_announced): a second servo,
//     a replayed log or a stale instance cannot take the lease, however it numbers its commands.
//   - A different owner or lease is refused while the current one is alive (not_owner); once it
//     has lapsed, or the authority announces a new holder, the holder's next command takes it.
//   - The owner's seq must rise, and by no more than it could have in the time since its last
//     accepted command (seq_jump): a copy of the live lease with seq = INT64_MAX is refused and
//     does not lock the real servo out.
// Pure logic, no I/O.
#include <cstdint>
#include <string>
#include <vector>

#include <tether/joint_command_t.hpp>

#include "common/clock.hpp"

namespace tether {

class CommandGate {
 public:
  enum class Verdict {
    kAccepted,
    kTakeover,
    kNotOwner,
    kExpired,
    kSeqNotIncreasing,
    kJointMismatch,
    kNotAnnounced,
    kSeqJump,
    kNoAuthority,  // passed the gate, but the follower refused the motion (decided by the caller)
    kReadOnly      // the follower is configured read-only: every command is refused (decided by the caller)
  };
  // The fastest a real owner numbers its commands: seq may rise by at most
  // kSeqSlack + elapsed / kMinCommandPeriod_us since the last accepted command.
  static constexpr int64_t kSeqSlack = 16;
  static constexpr Micros kMinCommandPeriod_us = 100;  // 10 kHz

  explicit CommandGate(std::vector<std::string> joint_names) : joint_names_(std::move(joint_names)) {}

  // stale_timeout_us: how long after its last accepted command a lease counts as lapsed.
  // announced_holder: the instance the authority currently names ("" = none heard: nobody may
  // take the lease, and the current owner keeps it only while it is alive).
  Verdict check(const joint_command_t& c, Micros now_us, Micros stale_timeout_us, const std::string& announced_holder);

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

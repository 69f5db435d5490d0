#include "sim/follower/command_gate.hpp"

#include <algorithm>

namespace tether {

CommandGate::Verdict CommandGate::check(const joint_command_t& c, Micros now, Micros stale_timeout,
                                        const std::string& announced_holder) {
  if (c.joint_names != joint_names_) return Verdict::kJointMismatch;
  if (c.lease_expiry_utime != 0 && c.lease_expiry_utime < now) return Verdict::kExpired;
  if (c.owner != announced_holder) return Verdict::kNotAnnounced;
  bool takeover = false;
  if (!has_owner() || c.owner != owner_ || c.lease_id != lease_id_) {
    // The current owner keeps the lease while it is alive and still the announced holder.
    const bool current_alive = has_owner() && owner_ == announced_holder && now - last_accept_us_ <= stale_timeout &&
                               (lease_expiry_us_ == 0 || now <= lease_expiry_us_);
    if (current_alive) return Verdict::kNotOwner;
    takeover = true;
  } else if (c.seq <= last_seq_) {
    return Verdict::kSeqNotIncreasing;
  } else if (c.seq - last_seq_ > kSeqSlack + std::max<Micros>(0, now - last_accept_us_) / kMinCommandPeriod_us) {
    return Verdict::kSeqJump;  // more commands than the owner could have sent: not its stream
  }
  owner_ = c.owner;
  lease_id_ = c.lease_id;
  lease_expiry_us_ = c.lease_expiry_utime;
  last_seq_ = c.seq;
  last_accept_us_ = now;
  return takeover ? Verdict::kTakeover : Verdict::kAccepted;
}

const char* to_string(CommandGate::Verdict v) {
  switch (v) {
    case CommandGate::Verdict::kAccepted:
      return "accepted";
    case CommandGate::Verdict::kTakeover:
      return "takeover";
    case CommandGate::Verdict::kNotOwner:
      return "not_owner";
    case CommandGate::Verdict::kExpired:
      return "expired";
    case CommandGate::Verdict::kSeqNotIncreasing:
      return "seq_not_increasing";
    case CommandGate::Verdict::kJointMismatch:
      return "joint_mismatch";
    case CommandGate::Verdict::kNotAnnounced:
      return "not_announced";
    case CommandGate::Verdict::kSeqJump:
      return "seq_jump";
    case CommandGate::Verdict::kNoAuthority:
      return "no_authority";
    case CommandGate::Verdict::kReadOnly:
      return "read_only";
  }
  return "?";
}

}  // namespace tether

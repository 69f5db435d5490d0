#include "services/feedback/feedback.hpp"

#include <cstdio>

#include "services/authority/authority.hpp"

namespace tether {

std::string limiting_reasons(const joint_command_t& c) {
  struct Bit {
    int32_t bit;
    const char* name;
  };
  static const Bit bits[] = {{joint_command_t::LIMIT_AUTHORITY, "authority"},
                             {joint_command_t::LIMIT_WORKSPACE, "workspace"},
                             {joint_command_t::LIMIT_JOINT_POSITION, "joint_limit"},
                             {joint_command_t::LIMIT_JOINT_VELOCITY, "joint_velocity"},
                             {joint_command_t::LIMIT_JOINT_ACCELERATION, "joint_accel"},
                             {joint_command_t::LIMIT_SINGULARITY_SLOW, "singularity_slow"},
                             {joint_command_t::LIMIT_SINGULARITY_HALT, "singularity_halt"},
                             {joint_command_t::LIMIT_COLLISION_SLOW, "collision_slow"},
                             {joint_command_t::LIMIT_COLLISION_HALT, "collision_halt"},
                             {joint_command_t::LIMIT_IK_INFEASIBLE, "ik_infeasible"}};
  std::string out;
  for (const auto& b : bits) {
    if (!(c.limiting & b.bit)) continue;
    if (!out.empty()) out += ", ";
    out += b.name;
    char extra[96] = "";
    if (b.bit == joint_command_t::LIMIT_COLLISION_SLOW || b.bit == joint_command_t::LIMIT_COLLISION_HALT)
      std::snprintf(extra, sizeof extra, "(%s %.3f m)", c.nearest_pair.c_str(), c.min_distance_m);
    else if (b.bit == joint_command_t::LIMIT_SINGULARITY_SLOW || b.bit == joint_command_t::LIMIT_SINGULARITY_HALT)
      std::snprintf(extra, sizeof extra, "(cond %.0f)", c.condition_number);
    out += extra;
  }
  return out.empty() ? "none" : out;
}

void FeedbackCore::on_authority(const authority_t& a, Micros now) {
  authority_ = a;
  authority_rx_ = now;
  have_authority_ = true;
}
void FeedbackCore::on_device(const device_sample_t&, Micros now) {
  device_rx_ = now;
  have_device_ = true;
}
void FeedbackCore::on_target(const target_t& t, Micros) {
  target_ = t;
  have_target_ = true;
}
void FeedbackCore::on_command(const joint_command_t& c, Micros now) {
  command_ = c;
  command_rx_ = now;
  have_command_ = true;
  if (c.trace.utime_acquire > 0) command_latency_ms_ = (c.trace.utime_command - c.trace.utime_acquire) * 1e-3;
}

std::string FeedbackCore::on_watchdog(const watchdog_event_t& e) {
  char b[256];
  std::snprintf(b, sizeof b, "AUTHORITY %s -> %s: %s (sample age %.0f ms, %d missed)%s", authority_state_name(e.from_state),
                authority_state_name(e.to_state), e.reason_text.c_str(), e.sample_age_s * 1e3, e.missed_samples,
                e.to_state == authority_t::STATE_DEGRADED  ? " -- DEGRADED: motion at reduced scale"
                : e.to_state == authority_t::STATE_REVOKED ? " -- release the clutch and ACK to re-arm"
                                                           : "");
  return b;
}

std::string FeedbackCore::status_line(Micros now) const {
  char b[400];
  const char* state = "NO AUTHORITY";
  std::string reason = "no TETHER_AUTHORITY heard";
  if (have_authority_ && now - authority_rx_ < 200'000) {
    state = authority_state_name(authority_.state);
    reason = authority_.reason_text;
  } else if (have_authority_) {
    state = "REVOKED";
    reason = "TETHER_AUTHORITY silent";  // silence means REVOKED
  }
  const double age_ms = have_device_ ? (now - device_rx_) * 1e-3 : -1;
  std::snprintf(b, sizeof b, "[%-8s] %s | age %s | latency %.1f ms | scale %.2f | sat %.3f m | limits: %s", state, reason.c_str(),
                age_ms < 0 ? "-" : (std::to_string(static_cast<int>(age_ms)) + " ms").c_str(), command_latency_ms_,
                have_authority_ ? authority_.scale : 0.0, have_target_ ? target_.saturation_distance_m : 0.0,
                have_command_ ? limiting_reasons(command_).c_str() : "-");
  return b;
}

}  // namespace tether

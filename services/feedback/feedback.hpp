#pragma once
// What the operator sees: one live status line (authority state and reason, sample age, command
// latency, scale, saturation, what limits the motion) and a line of its own for every authority
// transition, DEGRADED announced as such. Pure formatting; the node decides where it goes.
#include <optional>
#include <string>

#include <tether/all_types.hpp>

#include "common/clock.hpp"

namespace tether {

class FeedbackCore {
 public:
  void on_authority(const authority_t& a, Micros now);
  void on_device(const device_sample_t& s, Micros now);
  void on_target(const target_t& t, Micros now);
  void on_command(const joint_command_t& c, Micros now);
  // A transition line to print on its own ("" if none).
  std::string on_watchdog(const watchdog_event_t& e);
  // The status line at `now` (no newline).
  std::string status_line(Micros now) const;

 private:
  bool have_authority_ = false, have_device_ = false, have_target_ = false, have_command_ = false;
  authority_t authority_{};
  Micros authority_rx_ = 0, device_rx_ = 0, command_rx_ = 0;
  target_t target_{};
  joint_command_t command_{};
  double command_latency_ms_ = 0;
};

// "collision_halt(link6:hand 0.020 m), joint_velocity" from the command's limiting bits.
std::string limiting_reasons(const joint_command_t& c);

}  // namespace tether

#pragma once
// tether-device-evdev's core: Linux input events (joystick, gamepad, SpaceMouse) -> a rate-device
// sample. Axes are committed per SYN_REPORT (a SYN_DROPPED frame is thrown away, as the kernel
// asks), normalized by their range, deadbanded (rescaled, so there is no step at its edge) and
// scaled into a twist; the twist is zero unless the deadman is held, and the deadman is the
// clutch. Unplug, a read error, or silence past the budget while an ABS axis is deflected (a
// frozen device) give TRACKING_LOST and no twist: never the last value. REL axes (older
// SpaceMice) are different: the kernel never passes a zero REL value, so a released puck is
// simply silent; a REL value therefore reads as rest once it is older than rel_hold_s.
// Pure: events and time in.
#include <string>
#include <vector>

#include <tether/all_types.hpp>

#include "common/clock.hpp"
#include "services/device_evdev/device_map.hpp"

namespace tether {

struct InputEvent {
  Micros utime = 0;  // [us] the kernel's event time
  uint16_t type = 0, code = 0;
  int32_t value = 0;
};

enum class SourceState { kOk, kEnded, kError };

class EvdevCore {
 public:
  explicit EvdevCore(DeviceMap map);
  // A real device's own range for an axis (libevdev's absinfo) replaces the map's.
  void set_axis_range(uint16_t type, uint16_t code, double min, double max);
  void on_event(const InputEvent& e, Micros now_us);
  // The sample for this tick. source/why: the event source's state (unplugged, read error).
  device_sample_t sample(Micros now_us, SourceState source, const std::string& why);
  std::vector<operator_event_t> take_events();
  // Why the last sample was LOST ("" when it was not).
  const std::string& lost_reason() const { return lost_reason_; }
  // The normalized, deadbanded axis value in [-1, 1] (triggers [0, 1]) at now: a REL axis reads
  // as rest once its value is older than the map's rel_hold_s.
  double axis_value(size_t i, Micros now_us) const;
  const DeviceMap& map() const { return map_; }

 private:
  void press(ButtonAction a, bool down, Micros now);
  DeviceMap map_;
  std::vector<double> pending_raw_, raw_;
  std::vector<Micros> axis_event_us_;  // when each axis last had an event
  std::vector<bool> pending_keys_, keys_;
  bool dropping_ = false, gripper_toggled_ = false;
  Micros last_event_us_ = -1;
  std::string lost_reason_;
  std::vector<operator_event_t> events_;
  int64_t seq_ = 0, event_seq_ = 0;
};

}  // namespace tether

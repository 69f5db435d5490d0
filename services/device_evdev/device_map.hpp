#pragma once
// What an evdev device's axes and buttons mean (a TOML file per device, deploy/devices/): each
// axis drives one twist component (or the analog gripper trigger) with a deadband, a scale and
// the raw range; each button an action. Event codes are kernel names ("ABS_X", "REL_RZ",
// "BTN_SOUTH"), resolved with libevdev, so a map reads like evtest's output.
#include <cstdint>
#include <string>
#include <vector>

#include "common/config.hpp"

namespace tether {

enum class ButtonAction {
  kDeadman,
  kAck,
  kStop,
  kGripper,
  kGripperToggle,
  kRecenter,
  kEpisodeStart,
  kEpisodeStop,
  kEpisodeAbort
};

struct AxisMap {
  std::string code_name;  // "ABS_Y", "REL_RZ"
  uint16_t type = 0, code = 0;
  int target = 0;                    // 0..5: vx vy vz wx wy wz; 6: the analog gripper trigger
  double scale = 0.1;                // [m/s or rad/s] at full deflection; negative flips the direction
  double deadband = 0.1;             // [-] fraction of the half-range around the centre that reads 0
  double min = -32768, max = 32767;  // raw range (a real device's own absinfo replaces it)
  bool centred = true;               // sticks: centred; triggers: from min (released) to max (pressed)
};

struct ButtonMap {
  std::string code_name;  // "BTN_TL"
  uint16_t code = 0;
  ButtonAction action = ButtonAction::kAck;
};

struct DeviceMap {
  std::string name = "device";       // for logs
  std::string device_id = "evdev0";  // TETHER_DEVICE device_id
  int8_t kind = 3;                   // device_sample_t::KIND_JOYSTICK or KIND_SPACEMOUSE
  double rate_hz = 100;              // [Hz] TETHER_DEVICE rate
  // While any axis is deflected, no event for this long means the device froze: tracking LOST,
  // never the last value. 0 = off (a device that may legitimately hold still and silent).
  double silence_budget_s = 1.0;  // [s]
  // A REL axis value reads as rest once older than this (the kernel drops zero REL values).
  double rel_hold_s = 0.05;  // [s]
  std::vector<AxisMap> axes;
  std::vector<ButtonMap> buttons;

  // Throws ConfigError with the file and the key for a bad map (unknown code, action or axis).
  static DeviceMap from(Config& cfg);
  static DeviceMap load(const std::string& path);
};

const char* button_action_name(ButtonAction a);

}  // namespace tether

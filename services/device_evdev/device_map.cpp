#include "services/device_evdev/device_map.hpp"

#include <libevdev/libevdev.h>
#include <linux/input.h>

#include <algorithm>
#include <array>

#include <tether/device_sample_t.hpp>

namespace tether {
namespace {

constexpr std::array<const char*, 7> kTargets = {"vx", "vy", "vz", "wx", "wy", "wz", "trigger"};
constexpr std::array<std::pair<const char*, ButtonAction>, 9> kActions = {{{"deadman", ButtonAction::kDeadman},
                                                                           {"ack", ButtonAction::kAck},
                                                                           {"stop", ButtonAction::kStop},
                                                                           {"gripper", ButtonAction::kGripper},
                                                                           {"gripper_toggle", ButtonAction::kGripperToggle},
                                                                           {"recenter", ButtonAction::kRecenter},
                                                                           {"episode_start", ButtonAction::kEpisodeStart},
                                                                           {"episode_stop", ButtonAction::kEpisodeStop},
                                                                           {"episode_abort", ButtonAction::kEpisodeAbort}}};

}  // namespace

const char* button_action_name(ButtonAction a) {
  for (const auto& [name, action] : kActions)
    if (action == a) return name;
  return "?";
}

DeviceMap DeviceMap::from(Config& cfg) {
  DeviceMap m;
  m.name = cfg.get_string("device.name", m.name);
  m.device_id = cfg.get_string("device.id", m.device_id);
  m.kind = cfg.get_choice("device.kind", "joystick", {"joystick", "spacemouse"}) == "spacemouse"
               ? device_sample_t::KIND_SPACEMOUSE
               : device_sample_t::KIND_JOYSTICK;
  m.rate_hz = cfg.get_double("device.rate_hz", m.rate_hz, 1, 2000);
  m.silence_budget_s = cfg.get_double("device.silence_budget_s", m.silence_budget_s, 0, 60);
  m.rel_hold_s = cfg.get_double("device.rel_hold_s", m.rel_hold_s, 0.001, 1);
  for (size_t i = 0; i < cfg.array_size("axis"); ++i) {
    const std::string k = "axis[" + std::to_string(i) + "].";
    AxisMap a;
    a.code_name = cfg.get_string(k + "code", "");
    const bool rel = a.code_name.rfind("REL_", 0) == 0;
    a.type = rel ? EV_REL : EV_ABS;
    const int code = libevdev_event_code_from_name(a.type, a.code_name.c_str());
    if (code < 0) throw ConfigError(cfg.source() + ": " + k + "code: \"" + a.code_name + "\" is not an ABS_ or REL_ event code");
    a.code = static_cast<uint16_t>(code);
    const std::string t = cfg.get_choice(k + "twist", "vx", {kTargets.begin(), kTargets.end()});
    a.target = static_cast<int>(std::find(kTargets.begin(), kTargets.end(), t) - kTargets.begin());
    a.scale = cfg.get_double(k + "scale", a.target == 6 ? 1.0 : a.scale, -10, 10);
    a.deadband = cfg.get_double(k + "deadband", a.deadband, 0, 0.9);
    a.min = cfg.get_double(k + "min", a.min);
    a.max = cfg.get_double(k + "max", a.max);
    a.centred = cfg.get_bool(k + "centred", a.target != 6);
    if (a.max <= a.min) throw ConfigError(cfg.source() + ": " + k + "max must exceed min");
    m.axes.push_back(a);
  }
  for (size_t i = 0; i < cfg.array_size("button"); ++i) {
    const std::string k = "button[" + std::to_string(i) + "].";
    ButtonMap b;
    b.code_name = cfg.get_string(k + "code", "");
    const int code = libevdev_event_code_from_name(EV_KEY, b.code_name.c_str());
    if (code < 0) throw ConfigError(cfg.source() + ": " + k + "code: \"" + b.code_name + "\" is not a KEY_ or BTN_ event code");
    b.code = static_cast<uint16_t>(code);
    std::vector<std::string> names;
    for (const auto& [name, action] : kActions) names.push_back(name);
    const std::string a = cfg.get_choice(k + "action", "ack", names);
    for (const auto& [name, action] : kActions)
      if (a == name) b.action = action;
    m.buttons.push_back(b);
  }
  bool deadman = false;
  for (const auto& b : m.buttons) deadman |= b.action == ButtonAction::kDeadman;
  if (!deadman) throw ConfigError(cfg.source() + ": no button has action \"deadman\": a rate device needs one to move");
  if (m.axes.empty()) throw ConfigError(cfg.source() + ": no [[axis]]");
  return m;
}

DeviceMap DeviceMap::load(const std::string& path) {
  Config cfg = Config::load_file(path);
  DeviceMap m = from(cfg);
  cfg.finish();
  return m;
}

}  // namespace tether

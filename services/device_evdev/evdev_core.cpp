#include "services/device_evdev/evdev_core.hpp"

#include <linux/input.h>

#include <algorithm>
#include <cmath>

namespace tether {

EvdevCore::EvdevCore(DeviceMap map) : map_(std::move(map)) {
  for (const auto& a : map_.axes) {
    const double rest = a.centred ? (a.min + a.max) / 2 : a.min;
    pending_raw_.push_back(rest);
    raw_.push_back(rest);
    axis_event_us_.push_back(-1);
  }
  pending_keys_.assign(map_.buttons.size(), false);
  keys_ = pending_keys_;
}

void EvdevCore::set_axis_range(uint16_t type, uint16_t code, double min, double max) {
  if (max <= min) return;
  for (size_t i = 0; i < map_.axes.size(); ++i)
    if (map_.axes[i].type == type && map_.axes[i].code == code) {
      map_.axes[i].min = min;
      map_.axes[i].max = max;
      raw_[i] = pending_raw_[i] = map_.axes[i].centred ? (min + max) / 2 : min;
    }
}

double EvdevCore::axis_value(size_t i, Micros now) const {
  const AxisMap& a = map_.axes[i];
  if (a.type == EV_REL && (axis_event_us_[i] < 0 || now - axis_event_us_[i] > from_seconds(map_.rel_hold_s))) return 0.0;
  double u = (raw_[i] - a.min) / (a.max - a.min);
  if (a.centred) u = 2 * u - 1;
  u = std::clamp(u, a.centred ? -1.0 : 0.0, 1.0);
  const double m = std::abs(u);
  if (m <= a.deadband) return 0.0;
  return std::copysign((m - a.deadband) / (1 - a.deadband), u);  // continuous at the deadband's edge
}

void EvdevCore::on_event(const InputEvent& e, Micros now) {
  last_event_us_ = now;
  if (e.type == EV_SYN) {
    if (e.code == SYN_DROPPED) {
      dropping_ = true;  // the kernel's buffer overflowed: this frame is incomplete
      pending_raw_ = raw_;
      pending_keys_ = keys_;
    } else if (e.code == SYN_REPORT) {
      if (!dropping_) {
        raw_ = pending_raw_;
        for (size_t i = 0; i < keys_.size(); ++i)
          if (keys_[i] != pending_keys_[i]) press(map_.buttons[i].action, pending_keys_[i], now);
        keys_ = pending_keys_;
      }
      dropping_ = false;
    }
    return;
  }
  if (dropping_) return;
  if (e.type == EV_ABS || e.type == EV_REL) {
    for (size_t i = 0; i < map_.axes.size(); ++i)
      if (map_.axes[i].type == e.type && map_.axes[i].code == e.code) {
        pending_raw_[i] = e.value;
        axis_event_us_[i] = now;
      }
  } else if (e.type == EV_KEY && e.value != 2) {  // 2 = autorepeat
    for (size_t i = 0; i < map_.buttons.size(); ++i)
      if (map_.buttons[i].code == e.code) pending_keys_[i] = e.value != 0;
  }
}

void EvdevCore::press(ButtonAction a, bool down, Micros now) {
  if (a == ButtonAction::kGripperToggle && down) gripper_toggled_ = !gripper_toggled_;
  if (!down) return;
  operator_event_t e{};
  e.utime = now;
  e.source = map_.device_id;
  switch (a) {
    case ButtonAction::kAck:
      e.kind = operator_event_t::KIND_ACK;
      break;
    case ButtonAction::kStop:
      e.kind = operator_event_t::KIND_STOP;
      break;
    case ButtonAction::kRecenter:
      e.kind = operator_event_t::KIND_RECENTER;
      break;
    case ButtonAction::kEpisodeStart:
      e.kind = operator_event_t::KIND_EPISODE_START;
      break;
    case ButtonAction::kEpisodeStop:
      e.kind = operator_event_t::KIND_EPISODE_STOP;
      break;
    case ButtonAction::kEpisodeAbort:
      e.kind = operator_event_t::KIND_EPISODE_STOP;
      e.label = "abort";
      break;
    default:
      return;  // deadman and gripper are levels, carried by every sample
  }
  e.seq = event_seq_++;
  events_.push_back(e);
}

std::vector<operator_event_t> EvdevCore::take_events() {
  std::vector<operator_event_t> e;
  e.swap(events_);
  return e;
}

device_sample_t EvdevCore::sample(Micros now, SourceState source, const std::string& why) {
  device_sample_t s{};
  s.seq = seq_++;
  // The device state is "as of this read": the stamp is the read time, so a quiet device at rest
  // is not a frozen stamp; a device that froze while deflected is caught by the silence budget.
  s.trace.utime_device = now;
  s.trace.utime_acquire = now;
  s.trace.device_seq = s.seq;
  s.device_id = map_.device_id;
  s.device_kind = map_.kind;
  s.pose = pose_t{{0, 0, 0}, {1, 0, 0, 0}};
  s.pose_valid = false;
  s.confidence = 1.0f;
  bool deflected = false;
  double trigger = 0;
  double twist[6] = {0, 0, 0, 0, 0, 0};
  for (size_t i = 0; i < map_.axes.size(); ++i) {
    const double u = axis_value(i, now);
    if (map_.axes[i].target == 6) {
      trigger = std::max(trigger, u * std::abs(map_.axes[i].scale));
    } else {
      deflected |= u != 0 && map_.axes[i].type == EV_ABS;
      twist[map_.axes[i].target] += map_.axes[i].scale * u;
    }
  }
  bool deadman = false;
  for (size_t i = 0; i < keys_.size(); ++i) {
    if (!keys_[i]) continue;
    switch (map_.buttons[i].action) {
      case ButtonAction::kDeadman:
        deadman = true;
        break;
      case ButtonAction::kAck:
        s.buttons |= device_sample_t::BUTTON_ACK;
        break;
      case ButtonAction::kStop:
        s.buttons |= device_sample_t::BUTTON_STOP;
        break;
      case ButtonAction::kRecenter:
        s.buttons |= device_sample_t::BUTTON_RECENTER;
        break;
      case ButtonAction::kGripper:
        trigger = 1.0;
        break;
      case ButtonAction::kEpisodeStart:
      case ButtonAction::kEpisodeStop:
      case ButtonAction::kEpisodeAbort:
        s.buttons |= device_sample_t::BUTTON_EPISODE;
        break;
      default:
        break;
    }
  }
  if (gripper_toggled_) trigger = 1.0;
  lost_reason_.clear();
  if (source != SourceState::kOk)
    lost_reason_ = why.empty() ? "the event source ended" : why;
  else if (map_.silence_budget_s > 0 && deflected && last_event_us_ >= 0 &&
           now - last_event_us_ > from_seconds(map_.silence_budget_s))
    lost_reason_ =
        "no event for " + std::to_string(to_seconds(now - last_event_us_)).substr(0, 4) + " s while deflected (frozen device)";
  if (!lost_reason_.empty()) {
    s.tracking = device_sample_t::TRACKING_LOST;
    s.twist_valid = false;  // no twist at all, and the clutch released
    s.trigger = 0;
    s.buttons &= ~device_sample_t::BUTTON_CLUTCH;
    return s;
  }
  s.tracking = device_sample_t::TRACKING_OK;
  s.twist_valid = true;
  if (deadman) {
    s.buttons |= device_sample_t::BUTTON_CLUTCH;
    std::copy(twist, twist + 6, s.twist);
  }
  s.trigger = static_cast<float>(std::clamp(trigger, 0.0, 1.0));
  return s;
}

}  // namespace tether

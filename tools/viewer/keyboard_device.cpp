#include "tools/viewer/keyboard_device.hpp"

#include <cmath>

#include "common/frames.hpp"

namespace tether {

KeyboardDevice::KeyboardDevice() = default;

void KeyboardDevice::key(ViewerKey k, bool down, Micros now) {
  const int i = static_cast<int>(k);
  const bool press = down && !held_[i];
  held_[i] = down;
  if (!press) return;
  operator_event_t e{};
  e.utime = now;
  e.source = "viewer_keyboard";
  switch (k) {
    case ViewerKey::kAck:
      ack_until_ = now + 100'000;  // the button bit for 0.1 s: the authority takes the edge
      e.kind = operator_event_t::KIND_ACK;
      break;
    case ViewerKey::kStop:
      stop_until_ = now + 100'000;
      e.kind = operator_event_t::KIND_STOP;
      break;
    case ViewerKey::kGripper:
      gripper_closed_ = !gripper_closed_;
      return;
    case ViewerKey::kRecenter:
      e.kind = operator_event_t::KIND_RECENTER;
      break;
    case ViewerKey::kEpisodeStart:
      e.kind = operator_event_t::KIND_EPISODE_START;
      break;
    case ViewerKey::kEpisodeStop:
      e.kind = operator_event_t::KIND_EPISODE_STOP;
      break;
    case ViewerKey::kEpisodeAbort:
      e.kind = operator_event_t::KIND_EPISODE_STOP;
      e.label = "abort";
      break;
    default:
      return;
  }
  e.seq = event_seq_++;
  events_.push_back(e);
}

void KeyboardDevice::drag(double dx, double dy, double screen_h, double azimuth_deg, double elevation_deg, double distance) {
  // The camera's right and up vectors in the base frame (MuJoCo's free camera convention).
  const double az = azimuth_deg * M_PI / 180, el = elevation_deg * M_PI / 180;
  const Eigen::Vector3d forward(std::cos(el) * std::cos(az), std::cos(el) * std::sin(az), std::sin(el));
  const Eigen::Vector3d right = forward.cross(Eigen::Vector3d::UnitZ()).normalized();
  const Eigen::Vector3d up = right.cross(forward);
  const double m_per_px = distance / std::max(screen_h, 1.0);
  hand_ += (dx * right - dy * up) * m_per_px;
}

device_sample_t KeyboardDevice::sample(Micros now) {
  const double dt = last_us_ >= 0 ? std::min(to_seconds(now - last_us_), 0.1) : 0.0;
  last_us_ = now;
  auto held = [&](ViewerKey k) { return held_[static_cast<int>(k)] ? 1.0 : 0.0; };
  hand_ += kKeySpeed_m_s * dt *
           Eigen::Vector3d(held(ViewerKey::kForward) - held(ViewerKey::kBack), held(ViewerKey::kLeft) - held(ViewerKey::kRight),
                           held(ViewerKey::kUp) - held(ViewerKey::kDown));
  device_sample_t s{};
  s.seq = seq_++;
  s.trace.utime_device = s.trace.utime_acquire = now;
  s.trace.device_seq = s.seq;
  s.device_id = "viewer_keyboard";
  s.device_kind = device_sample_t::KIND_SYNTHETIC;
  Eigen::Isometry3d hand = Eigen::Isometry3d::Identity();
  hand.translation() = hand_;
  s.pose = to_pose(base_from_device_.inverse() * hand);
  s.pose_valid = true;
  if (clutch()) s.buttons |= device_sample_t::BUTTON_CLUTCH;
  if (now < ack_until_) s.buttons |= device_sample_t::BUTTON_ACK;
  if (now < stop_until_) s.buttons |= device_sample_t::BUTTON_STOP;
  if (held_[static_cast<int>(ViewerKey::kRecenter)]) s.buttons |= device_sample_t::BUTTON_RECENTER;
  s.trigger = gripper_closed_ ? 1.0f : 0.0f;
  s.tracking = device_sample_t::TRACKING_OK;
  s.confidence = 1.0f;
  return s;
}

std::vector<operator_event_t> KeyboardDevice::take_events() {
  std::vector<operator_event_t> e;
  e.swap(events_);
  return e;
}

}  // namespace tether

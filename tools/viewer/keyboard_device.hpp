#pragma once
// The viewer's keyboard and mouse as a 6-DoF device, for a person without hardware: the
// "hand" is a point in the robot base frame that a mouse drag (in the view plane) or the arrow
// keys / Page Up / Page Down (0.1 m/s) move; it is published on TETHER_DEVICE in the device
// frame of the calibration in use (the inverse of the record heard on TETHER_CALIBRATION), so
// the mapper maps it back exactly and a drag moves the target the way it moves on screen.
// Keys: SPACE held = clutch; A = ACK; G = gripper toggle; R = recenter; X = stop; 1/2/3 =
// episode start / stop / abort. Pure: input and time in.
#include <Eigen/Geometry>
#include <string>
#include <vector>

#include <tether/all_types.hpp>

#include "common/clock.hpp"

namespace tether {

enum class ViewerKey {
  kClutch,
  kAck,
  kGripper,
  kRecenter,
  kStop,
  kEpisodeStart,
  kEpisodeStop,
  kEpisodeAbort,
  kLeft,
  kRight,
  kForward,
  kBack,
  kUp,
  kDown
};

class KeyboardDevice {
 public:
  static constexpr double kKeySpeed_m_s = 0.1;
  KeyboardDevice();
  void key(ViewerKey k, bool down, Micros now_us);
  // A drag of the mouse by (dx, dy) pixels with the camera at azimuth/elevation [deg] and
  // distance [m]: moves the hand in the view plane (one screen height = the camera distance).
  void drag(double dx_px, double dy_px, double screen_h_px, double azimuth_deg, double elevation_deg, double distance_m);
  void set_calibration(const Eigen::Isometry3d& base_from_device) { base_from_device_ = base_from_device; }
  device_sample_t sample(Micros now_us);
  std::vector<operator_event_t> take_events();
  bool clutch() const { return held_[static_cast<int>(ViewerKey::kClutch)]; }

 private:
  bool held_[14] = {};
  Eigen::Vector3d hand_{0.45, 0.0, 0.25};
  Eigen::Isometry3d base_from_device_ = Eigen::Isometry3d::Identity();
  bool gripper_closed_ = false;
  Micros last_us_ = -1, ack_until_ = -1, stop_until_ = -1;
  int64_t seq_ = 0, event_seq_ = 0;
  std::vector<operator_event_t> events_;
};

}  // namespace tether

#pragma once
// tether-device-webxr's core: what a WebXR page on a headset sends (one JSON message per XR
// frame, and the answers to the host's clock pings) -> TETHER_DEVICE samples and TETHER_OPERATOR
// events. Pure: messages and the host time of their receipt in, samples and events out; the
// WebSocket server (webxr_server.hpp) and the node around it do the I/O.
//
// Conventions (docs/guides/devices.md, "A WebXR headset"):
//  - The device frame is the page's `local-floor` reference space exactly as WebXR gives it:
//    right-handed, metres, x right, y up, -z forward (the way the person faced when the session
//    began), origin on the floor. The calibration record (deploy/calibration/webxr_local_floor.json,
//    or a rehearsal) says where that frame is in the robot base; this core never rotates it.
//  - WebXR writes orientations x, y, z, w (DOMPointReadOnly); the wire's pose_t is w, x, y, z:
//    the core reorders, so the record's quaternion_order is "wxyz".
//  - The lead hand's grip pose is the sample's pose. Its squeeze (button 1 of the xr-standard
//    gamepad) is the clutch and deadman; its trigger (button 0) the gripper.
//  - Tracking: a grip pose with emulatedPosition (orientation-only tracking, the position
//    guessed) is TRACKING_LIMITED; no grip pose, the lead controller missing, or a page that says
//    it is hidden or ended its session is TRACKING_LOST (and no clutch).
//  - The headset may move the reference space's origin under the page (the user recentred with
//    the system button: XRReferenceSpace "reset"). Every pose after it is in a new frame, so the
//    clutch reads released until the squeeze is let go and pressed again: the next engage starts
//    a new mapping epoch from there, never a jump. The same after every (re)connection.
//
// Time: the page stamps each frame on its own clock (performance.timeOrigin + the XR frame time,
// in microseconds): that stamp is utime_device; utime_acquire is the receipt on this host. The
// page's clock is related to the host's by four-timestamp exchanges (common/clock_offset.hpp):
// the host pings at t1, the page answers with its receipt t2 and reply t3, the host hears it at
// t4. A frame's age at receipt is receipt - (its stamp on the host clock) + the offset's
// uncertainty, an upper bound of its true age; over max_frame_age_s it is refused as stale (a
// network stall delivering old frames in a burst reads as the silence it was), and until the
// offset is measured every frame reads LOST (clock_unmeasured).
#include <optional>
#include <string>
#include <vector>

#include <tether/all_types.hpp>

#include "common/clock.hpp"
#include "common/clock_offset.hpp"
#include "common/config.hpp"
#include "common/counters.hpp"
#include "common/stats.hpp"

namespace tether {

// A button on one of the two controllers, as the xr-standard gamepad numbers them (0 trigger,
// 1 squeeze, 2 touchpad, 3 thumbstick press, 4 A/X, 5 B/Y).
struct WebxrButton {
  enum class Hand { kLead, kOther, kAny } hand = Hand::kLead;
  int index = -1;                                     // -1: not mapped
  static WebxrButton parse(const std::string& text);  // "lead:4", "other:5", "any:3", "none"; throws ConfigError
  std::string text() const;
};

struct WebxrConfig {
  std::string lead_hand = "right";  // the controller whose grip pose drives the arm
  std::string device_id;            // TETHER_DEVICE device_id; "" = "webxr_<lead_hand>"
  double clutch_threshold = 0.5;    // [0..1] squeeze value that holds the clutch
  double max_frame_age_s = 0.05;    // [s] a frame older than this on receipt (upper bound) is refused
  WebxrButton ack{WebxrButton::Hand::kLead, 4};
  WebxrButton recenter{WebxrButton::Hand::kLead, 5};
  WebxrButton stop{WebxrButton::Hand::kAny, 3};
  WebxrButton episode_start{WebxrButton::Hand::kOther, 4};
  WebxrButton episode_stop{WebxrButton::Hand::kOther, 5};
  ClockOffsetConfig clock;  // the headset's clock against this host's

  static WebxrConfig from(Config& cfg);
  std::string resolved_device_id() const { return device_id.empty() ? "webxr_" + lead_hand : device_id; }
};

// One controller as the page saw it in one XR frame.
struct WebxrController {
  std::string hand;  // "left" | "right" | "none"
  bool has_pose = false;
  bool emulated = false;  // XRPose.emulatedPosition
  double position[3] = {0, 0, 0};
  double orientation_xyzw[4] = {0, 0, 0, 1};
  std::vector<double> buttons;  // gamepad button values [0..1], xr-standard order
};

struct WebxrFrame {
  Micros page_us = 0;  // the page's clock
  std::vector<WebxrController> controllers;
};

class WebxrCore {
 public:
  explicit WebxrCore(WebxrConfig config);

  // One text message from the page, received at host time now_us. A frame yields a sample (and
  // maybe events: take_events); a pong feeds the clock estimate; a "state" message ("hidden",
  // "ended") yields a LOST sample. nullopt when the message gave no sample; *why says why when
  // it was refused (malformed, stale), and is counted in counters().
  std::optional<device_sample_t> on_message(const std::string& text, Micros now_us, std::string* why = nullptr);
  // The connection closed: one LOST sample (nothing more until the page is back).
  device_sample_t on_disconnect(Micros now_us, const std::string& why);
  // A new connection: the page's clock is new (another page, a reload), so the estimate restarts.
  void on_connect();

  ClockOffset clock(Micros now_us) const { return clock_.estimate(now_us); }

  // What the page shows the operator (its overlay), from the authority and follower state.
  void on_authority(const authority_t& a) { authority_ = a, have_authority_ = true; }
  void on_state(const follower_state_t& s) { tcp_ = s.tcp_pose, gripper_ = s.gripper_opening, have_state_ = true; }
  std::string status_json(Micros now_us) const;

  std::vector<operator_event_t> take_events();
  const WebxrConfig& config() const { return cfg_; }
  // frames, frames.malformed, frames.stale, frames.out_of_order, frames.bad_pose.<code>,
  // frames.clock_unmeasured, pongs, pongs.refused, clock.steps, page.hello, page.reset, lost.<why>
  const Counters& counts() const { return counts_; }
  int64_t count(const std::string& name) const { return counts_.get(name); }
  // Why the newest sample was LOST ("" when it was not).
  const std::string& lost_reason() const { return lost_reason_; }
  // The newest sample's age bound at receipt [us] (receipt - stamp on the host clock + uncertainty).
  double last_age_us() const { return last_age_us_; }
  // The newest frame's stamp on the host clock, and that reading's uncertainty [us] (0 before a frame).
  Micros last_frame_on_host_us() const { return last_on_host_us_; }
  double last_uncertainty_us() const { return last_uncertainty_us_; }
  // The accepted exchanges' round trips less the page's turnaround [us], from the first accepted
  // frame on (the page's start-up is not the transport).
  const StreamingStats& round_trips_us() const { return round_trips_us_; }

 private:
  device_sample_t blank(Micros now_us) const;
  device_sample_t lost(device_sample_t s, const std::string& why);
  device_sample_t from_frame(const WebxrFrame& f, Micros now_us);
  bool pressed(const WebxrFrame& f, const WebxrButton& b) const;
  void edge(bool now, bool& was, int8_t kind, const std::string& label, Micros now_us);

  WebxrConfig cfg_;
  std::string device_id_;
  ClockOffsetEstimator clock_;
  Counters counts_;
  std::vector<operator_event_t> events_;
  int64_t seq_ = 0, event_seq_ = 0;
  bool clutch_blocked_ = true;  // until the squeeze is released (a new connection, a reset)
  bool ack_ = false, stop_ = false, recenter_ = false, ep_start_ = false, ep_stop_ = false;
  std::string lost_reason_;
  double last_age_us_ = 0, last_uncertainty_us_ = 0;
  Micros last_on_host_us_ = 0;
  StreamingStats round_trips_us_;
  Micros last_page_us_ = 0;  // the newest accepted frame's stamp (the page's clock)
  authority_t authority_{};
  bool have_authority_ = false;
  pose_t tcp_{};
  double gripper_ = 0;
  bool have_state_ = false;
};

}  // namespace tether

#include "services/mapper/mapper.hpp"

#include <algorithm>
#include <cmath>
#include <filesystem>

#include "common/frames.hpp"

namespace tether {
namespace {

// Applies the rotation increment dR (base frame) scaled by s to R.
Eigen::Matrix3d rotate_scaled(const Eigen::Matrix3d& dR, double s, const Eigen::Matrix3d& R) {
  Eigen::AngleAxisd aa(dR);
  if (std::abs(aa.angle()) < 1e-15) return R;
  return (Eigen::AngleAxisd(aa.angle() * s, aa.axis()).toRotationMatrix() * R);
}

}  // namespace

MapperConfig MapperConfig::from(Config& cfg) {
  MapperConfig c;
  const auto p = cfg.get_doubles({"mapper.calibration.position_m", "m", "base_from_device translation (until a record arrives)"},
                                 {0, 0, 0}, 3);
  const auto q = cfg.get_doubles({"mapper.calibration.orientation_wxyz", "", "base_from_device rotation"}, {1, 0, 0, 0}, 4);
  if (auto bad = check_quaternion_wxyz(q.data(), "mapper.calibration.orientation_wxyz"))
    throw ConfigError(cfg.source() + ": " + bad->text);
  c.base_from_device = Eigen::Isometry3d::Identity();
  c.base_from_device.linear() = quaternion_from_wxyz(q.data()).toRotationMatrix();
  c.base_from_device.translation() = Eigen::Vector3d(p[0], p[1], p[2]);
  c.calibration_epoch = cfg.get_int({"mapper.calibration.epoch", "", "the epoch of the config transform"}, 0, 0);
  c.quaternion_order =
      cfg.get_choice({"mapper.quaternion_order", "", "how the device writes orientations (`xyzw` for OpenXR-style)"},
                     c.quaternion_order, {"wxyz", "xyzw"});
  c.handedness =
      cfg.get_choice({"mapper.handedness", "", "`left` mirrors the device frame in y"}, c.handedness, {"right", "left"});
  // A record (tether-calibrate's output) replaces the transform above. It was fitted to samples
  // read in its own quaternion order and handedness: the mapper must read them the same way.
  std::string record =
      cfg.get_string({"mapper.calibration.record", "path",
                      "a tether-calibrate record (relative to the config file); replaces the two keys below, sets the quaternion "
                      "order and handedness it was fitted with (a conflicting `mapper.quaternion_order`/`handedness` is an "
                      "error), and is republished on `TETHER_CALIBRATION` at 1 Hz"},
                     "");
  if (!record.empty()) {
    if (!std::filesystem::path(record).is_absolute() && std::filesystem::path(cfg.source()).has_parent_path())
      record = (std::filesystem::path(cfg.source()).parent_path() / record).string();
    CalibrationRecord r = CalibrationRecord::load(record);
    for (const auto& [key, mine, theirs] : {std::tuple{"mapper.quaternion_order", &c.quaternion_order, r.quaternion_order},
                                            std::tuple{"mapper.handedness", &c.handedness, r.handedness}}) {
      if (cfg.has(key) && *mine != theirs)
        throw ConfigError(cfg.source() + ": " + key + " is \"" + *mine + "\" but the calibration record " + record +
                          " was fitted with \"" + theirs + "\"");
      *mine = theirs;
    }
    c.base_from_device = r.base_from_device;
    c.calibration_epoch = r.epoch;
    c.record = std::move(r);
  }
  c.base_frame = cfg.get_string({"mapper.base_frame", "", "the frame name targets carry (`target_t.frame`)"}, c.base_frame);
  c.scale_translation = cfg.get_double({"mapper.scale_translation", "", "robot m per device m"}, c.scale_translation, 0.01, 10);
  c.scale_rotation = cfg.get_double({"mapper.scale_rotation", "", "robot rad per device rad"}, c.scale_rotation, 0.0, 10);
  c.filter = cfg.get_bool({"mapper.filter.enabled", "", "One Euro filter"}, c.filter);
  c.filter_position.min_cutoff_hz =
      cfg.get_double({"mapper.filter.min_cutoff_hz", "Hz", "position: jitter at rest kept 28%, lag 3 mm at 0.2 m/s"},
                     c.filter_position.min_cutoff_hz, 0.01, 100);
  c.filter_position.beta =
      cfg.get_double({"mapper.filter.beta", "1/(m/s)", "position: jitter at rest kept 28%, lag 3 mm at 0.2 m/s"},
                     c.filter_position.beta, 0, 1000);
  c.filter_rotation.min_cutoff_hz =
      cfg.get_double({"mapper.filter.rotation_min_cutoff_hz", "Hz", "orientation"}, c.filter_rotation.min_cutoff_hz, 0.01, 100);
  c.filter_rotation.beta =
      cfg.get_double({"mapper.filter.rotation_beta", "1/(rad/s)", "orientation"}, c.filter_rotation.beta, 0, 1000);
  const auto lo = cfg.get_doubles({"mapper.workspace.min_m", "m", "hard envelope (base frame)"},
                                  {c.workspace.min.x(), c.workspace.min.y(), c.workspace.min.z()}, 3);
  const auto hi = cfg.get_doubles({"mapper.workspace.max_m", "m", "hard envelope (base frame)"},
                                  {c.workspace.max.x(), c.workspace.max.y(), c.workspace.max.z()}, 3);
  c.workspace.min = Eigen::Vector3d(lo[0], lo[1], lo[2]);
  c.workspace.max = Eigen::Vector3d(hi[0], hi[1], hi[2]);
  if ((c.workspace.max - c.workspace.min).minCoeff() <= 0)
    throw ConfigError(cfg.source() + ": mapper.workspace.max_m must exceed min_m on every axis");
  c.soft_margin_m =
      cfg.get_double({"mapper.workspace.soft_margin_m", "m", "soft zone inside it (Polymetis: 0.05)"}, c.soft_margin_m, 0, 1);
  c.trigger_open = cfg.get_double({"mapper.gripper.trigger_open", "", "trigger calibration"}, c.trigger_open, 0, 1);
  c.trigger_closed = cfg.get_double({"mapper.gripper.trigger_closed", "", "trigger calibration"}, c.trigger_closed, 0, 1);
  if (c.trigger_closed <= c.trigger_open)
    throw ConfigError(cfg.source() + ": mapper.gripper.trigger_closed must exceed trigger_open");
  c.gripper_deadband =
      cfg.get_double({"mapper.gripper.deadband", "", "trigger changes smaller than this leave the gripper opening where it is"},
                     c.gripper_deadband, 0, 0.5);
  c.gripper_rate_per_s =
      cfg.get_double({"mapper.gripper.rate_per_s", "1/s", "full range in 0.5 s"}, c.gripper_rate_per_s, 0.01, 100);
  c.rate_max_dt_s =
      cfg.get_double({"mapper.rate.max_dt_s", "s",
                      "rate devices: the longest interval a twist is integrated over (a late sample never integrates a jump)"},
                     c.rate_max_dt_s, 0.001, 1);
  return c;
}

Mapper::Mapper(MapperConfig config)
    : cfg_(std::move(config)),
      reads_xyzw_(cfg_.quaternion_order == "xyzw"),
      left_handed_(cfg_.handedness == "left"),
      filter_(cfg_.filter_position, cfg_.filter_rotation) {}

void Mapper::on_state(const Eigen::Isometry3d& tcp, double gripper) {
  measured_tcp_ = tcp;
  measured_gripper_ = gripper;
  if (!have_state_) {
    have_state_ = true;
    target_ = raw_target_ = tcp;
    gripper_ = gripper;
    have_target_ = true;
  }
}

void Mapper::on_authority(int8_t state, double scale, int64_t grant_epoch) {
  if (state == authority_t::STATE_REVOKED) revoked_since_origin_ = true;
  authority_ = state;
  authority_scale_ = scale;
  grant_epoch_ = grant_epoch;
}

void Mapper::set_calibration(const Eigen::Isometry3d& base_from_device, int64_t epoch) {
  cfg_.base_from_device = base_from_device;
  cfg_.calibration_epoch = epoch;
  // A new calibration starts a new mapping epoch: the next engaged sample takes a new relative
  // origin (the target does not jump, and no increment mixes the old and new transforms).
  engaged_ = false;
}

void Mapper::set_yielded(bool yielded) {
  if (yielded_ && !yielded) reseed_after_plan_ = true;
  yielded_ = yielded;
}

Eigen::Isometry3d Mapper::device_in_base(const device_sample_t& s) const {
  return cfg_.base_from_device * device_pose_as_read(s.pose, reads_xyzw_, left_handed_);
}

int8_t Mapper::zone_of(const Eigen::Vector3d& p) const {
  const auto& w = cfg_.workspace;
  for (int i = 0; i < 3; ++i)
    if (p[i] < w.min[i] || p[i] > w.max[i]) return target_t::ZONE_FORBIDDEN;
  for (int i = 0; i < 3; ++i)
    if (p[i] < w.min[i] + cfg_.soft_margin_m || p[i] > w.max[i] - cfg_.soft_margin_m) return target_t::ZONE_SOFT;
  return target_t::ZONE_OPERATING;
}

// Moves p by step: in the soft zone, motion toward the boundary scales with the distance left;
// the hard envelope is never crossed (closest feasible point: per-axis clamp of a box).
void Mapper::project(Eigen::Vector3d& p, const Eigen::Vector3d& step, bool& saturated) const {
  const auto& w = cfg_.workspace;
  Eigen::Vector3d s = step;
  for (int i = 0; i < 3; ++i) {
    const double room = s[i] > 0 ? w.max[i] - p[i] : p[i] - w.min[i];
    if (s[i] != 0 && cfg_.soft_margin_m > 0 && room < cfg_.soft_margin_m) {
      s[i] *= std::max(room, 0.0) / cfg_.soft_margin_m;
      saturated = true;
    }
  }
  const Eigen::Vector3d wanted = p + s;
  p = wanted.cwiseMax(w.min).cwiseMin(w.max);
  if ((p - wanted).norm() > 0) saturated = true;
}

// The sample interval on the device's clock: what the device measured, not when the bus delivered
// it (arrival jitter is not motion; and a replayed log filters the same). A stamp that did not
// advance falls back to the arrival interval.
double Mapper::sample_interval_s(const device_sample_t& s, Micros now) {
  const Micros stamp = s.trace.utime_device;
  const double dt = last_device_us_ > 0 && stamp > last_device_us_ ? to_seconds(stamp - last_device_us_)
                    : last_us_ > 0                                 ? to_seconds(now - last_us_)
                                                                   : 0.0;
  last_device_us_ = stamp;
  last_us_ = now;
  return dt;
}

// A pose device's increment since the last sample: the filtered motion moves the target, the raw
// motion moves the raw target (both in the base frame; translation scaled, rotation not yet).
Mapper::Increment Mapper::pose_increment(const Eigen::Isometry3d& raw, const Eigen::Isometry3d& filtered, double st) const {
  Increment inc;
  inc.step = st * (filtered.translation() - prev_filtered_.translation());
  inc.turn = filtered.linear() * prev_filtered_.linear().transpose();
  inc.raw_step = st * (raw.translation() - prev_raw_.translation());
  inc.raw_turn = raw.linear() * prev_raw_.linear().transpose();
  return inc;
}

// A rate device's increment (SpaceMouse, joystick): its twist integrated over the sample interval
// (at most rate_max_dt_s, so a late sample never integrates a jump), in the base frame.
Mapper::Increment Mapper::rate_increment(const device_sample_t& s, double dt, double st) const {
  const double h = std::min(dt, cfg_.rate_max_dt_s);
  Eigen::Vector3d v(s.twist[0], s.twist[1], s.twist[2]), w(s.twist[3], s.twist[4], s.twist[5]);
  if (left_handed_) {  // mirror in y: a velocity as a point, an angular velocity as an axial vector
    v.y() = -v.y();
    w = Eigen::Vector3d(-w.x(), w.y(), -w.z());
  }
  const Eigen::Matrix3d& R = cfg_.base_from_device.linear();
  Increment inc;
  inc.raw_step = inc.step = st * (R * v) * h;
  const Eigen::Vector3d wb = R * w * h;
  inc.raw_turn = inc.turn =
      wb.norm() > 0 ? Eigen::AngleAxisd(wb.norm(), wb.normalized()).toRotationMatrix() : Eigen::Matrix3d::Identity();
  return inc;
}

// The increment onto the target (projected into the workspace) and the raw target.
void Mapper::apply_increment(const Increment& inc, double sr) {
  Eigen::Vector3d p = target_.translation();
  bool sat = false;
  project(p, inc.step, sat);
  target_.translation() = p;
  intent_ += inc.step;
  target_.linear() = rotate_scaled(inc.turn, sr, target_.linear());
  raw_target_.translation() += inc.raw_step;
  raw_target_.linear() = rotate_scaled(inc.raw_turn, sr, raw_target_.linear());
  // Orthonormalize against drift from many small rotations.
  target_.linear() = Eigen::Quaterniond(target_.linear()).normalized().toRotationMatrix();
  raw_target_.linear() = Eigen::Quaterniond(raw_target_.linear()).normalized().toRotationMatrix();
  saturation_m_ = (intent_ - target_.translation()).norm();
  saturated_ = sat || zone_of(intent_) != target_t::ZONE_OPERATING;
}

// Gripper: follows the trigger only while engaged (the caller's condition); otherwise it holds
// (never keeps closing on an old trigger). Rate-limited, with a deadband except at the ends.
void Mapper::follow_trigger(double trigger, double dt) {
  const double pressed = std::clamp((trigger - cfg_.trigger_open) / (cfg_.trigger_closed - cfg_.trigger_open), 0.0, 1.0);
  const double want = 1.0 - pressed;
  if (std::abs(want - gripper_) > cfg_.gripper_deadband || want == 0.0 || want == 1.0) {
    const double max_step = cfg_.gripper_rate_per_s * dt;
    gripper_ += std::clamp(want - gripper_, -max_step, max_step);
  }
}

target_t Mapper::target_message(const device_sample_t& s, Micros now, bool engaged, bool moving) const {
  target_t t{};
  t.seq = 0;  // the node numbers its messages
  t.trace = s.trace;
  t.trace.device_seq = s.seq;
  t.trace.utime_mapped = now;
  t.base_frame = cfg_.base_frame;
  t.tcp_target = to_pose(target_);
  t.tcp_target_raw = to_pose(raw_target_);
  t.gripper_opening = std::clamp(gripper_, 0.0, 1.0);
  t.clutch_engaged = engaged;
  t.mapping_epoch = epoch_;
  t.calibration_epoch = cfg_.calibration_epoch;
  t.scale_translation = cfg_.scale_translation * (moving ? authority_scale_ : 0.0);
  t.scale_rotation = cfg_.scale_rotation * (moving ? authority_scale_ : 0.0);
  t.zone = zone_of(intent_);
  t.saturated = saturated_;
  t.saturation_distance_m = saturation_m_;
  return t;
}

// One sample: the interval, the pose path's filter (a rate device has a twist and no pose: the
// same clutch, scaling, envelopes and limits, with increments from the twist), the clutch and
// its origin, the increment, the gripper, the message.
std::optional<target_t> Mapper::on_device(const device_sample_t& s, Micros now) {
  const bool rate = !s.pose_valid && s.twist_valid;
  if (!have_state_ || (!s.pose_valid && !rate)) return std::nullopt;
  const double dt = sample_interval_s(s, now);
  Eigen::Isometry3d raw = Eigen::Isometry3d::Identity(), filtered = Eigen::Isometry3d::Identity();
  if (!rate) {
    raw = device_in_base(s);
    if (cfg_.filter)
      filter_.filter(raw.translation(), Eigen::Quaterniond(raw.linear()), dt);
    else
      filter_.reset(raw.translation(), Eigen::Quaterniond(raw.linear()));
    filtered.linear() = filter_.orientation().toRotationMatrix();
    filtered.translation() = filter_.position();
  }

  const bool moving = authority_ == authority_t::STATE_ACTIVE || authority_ == authority_t::STATE_DEGRADED;
  const bool clutch = s.buttons & device_sample_t::BUTTON_CLUTCH;
  const bool recenter = s.buttons & device_sample_t::BUTTON_RECENTER;
  if (yielded_) {  // the planner leads: nothing from here, and the next engage starts afresh
    engaged_ = false;
    return std::nullopt;
  }
  if (reseed_after_plan_) {
    // The arm is where the plan left it: the target is its measured TCP from now on (the old
    // target is where the arm was before the plan), held until the deadman clutch is released;
    // engaging again is a new origin at this target, so neither edge jumps.
    target_ = raw_target_ = measured_tcp_;
    intent_ = target_.translation();
    saturated_ = false;
    saturation_m_ = 0;
    reseed_after_plan_ = false;
    wait_release_ = true;
  }
  if (wait_release_ && !clutch) wait_release_ = false;
  const bool engaged = clutch && moving && !wait_release_;
  const bool new_origin = engaged && (!engaged_ || grant_epoch_ != origin_grant_epoch_ || (recenter && !prev_recenter_));
  prev_recenter_ = recenter;

  if (authority_ == authority_t::STATE_REVOKED) {
    // REVOKED holds the measured pose: the published target says so, so that nothing jumps when
    // the operator engages again (and logs show what the robot was told to hold).
    target_ = raw_target_ = measured_tcp_;
    intent_ = target_.translation();
  }
  if (new_origin) {
    // After a revoke the robot held its measured pose: start from it. Otherwise from the last
    // target, which the follower holds: engaging never moves the target.
    if (revoked_since_origin_) target_ = measured_tcp_;
    raw_target_ = target_;
    intent_ = target_.translation();
    if (!rate) {
      filter_.reset(raw.translation(), Eigen::Quaterniond(raw.linear()));
      filtered = raw;
    }
    ++epoch_;
    origin_grant_epoch_ = grant_epoch_;
    revoked_since_origin_ = false;
    saturated_ = false;
    saturation_m_ = 0;
  } else if (engaged) {
    const double st = cfg_.scale_translation * authority_scale_;
    const double sr = cfg_.scale_rotation * authority_scale_;
    apply_increment(rate ? rate_increment(s, dt, st) : pose_increment(raw, filtered, st), sr);
  }
  engaged_ = engaged;
  if (!rate) {
    prev_filtered_ = filtered;
    prev_raw_ = raw;
  }
  if (engaged && dt > 0) follow_trigger(s.trigger, dt);
  return target_message(s, now, engaged, moving);
}

}  // namespace tether

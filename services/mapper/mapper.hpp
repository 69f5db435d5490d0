#pragma once
// The mapper: operator device samples -> a TCP target in the robot base frame.
//   calibration (device frame -> base, with an explicit quaternion order and handedness)
//   -> One Euro filter (optional) -> clutch with relative origins (engage/recenter start a new
//   mapping epoch; the target never jumps at an edge) -> incremental scaling (translation and
//   rotation separately, times the authority scale, so a scale change cannot jump the target)
//   -> workspace projection (operating / soft / forbidden envelopes) -> gripper.
// Rate devices (SpaceMouse, joystick: a twist, no pose) take the velocity path: the twist,
// rotated into the base by the calibration, integrated into the target under the same clutch,
// scaling, envelopes and gripper.
// Pure: inputs in, time passed in.
#include <Eigen/Geometry>
#include <optional>
#include <string>

#include <tether/all_types.hpp>

#include "common/calibration_record.hpp"
#include "common/clock.hpp"
#include "common/config.hpp"
#include "common/one_euro.hpp"

namespace tether {

struct WorkspaceBox {
  Eigen::Vector3d min{0.25, -0.45, 0.01}, max{0.85, 0.45, 0.55};  // [m] base frame: the hard envelope
};

struct MapperConfig {
  Eigen::Isometry3d base_from_device = Eigen::Isometry3d::Identity();  // calibration
  int64_t calibration_epoch = 0;
  // The record file the calibration came from (mapper.calibration.record), if any: the node
  // republishes it on TETHER_CALIBRATION so every log says which transform was in use.
  std::optional<CalibrationRecord> record;
  std::string quaternion_order = "wxyz";  // how the device writes pose.orientation: wxyz or xyzw
  std::string handedness = "right";       // left: the device frame is mirrored in its y axis
  std::string base_frame = "base_link";
  double scale_translation = 1.0;  // [-] robot m per device m
  double scale_rotation = 1.0;     // [-] robot rad per device rad
  bool filter = true;
  OneEuroParams filter_position{1.0, 20.0, 1.0};  // beta per m/s: 20 keeps lag under 1 cm at 0.2 m/s
  OneEuroParams filter_rotation{1.0, 5.0, 1.0};   // beta per rad/s
  WorkspaceBox workspace;                         // hard envelope
  double soft_margin_m = 0.05;                    // [m] soft zone inside the hard boundary (Polymetis: 0.05)
  double trigger_open = 0.05;                     // trigger value that means fully open
  double trigger_closed = 0.95;                   // trigger value that means fully closed
  double gripper_deadband = 0.02;                 // [0..1] changes smaller than this are ignored
  double gripper_rate_per_s = 2.0;                // [1/s] full range in 0.5 s
  // Rate devices (a twist, no pose): the longest sample interval a twist is integrated over, so
  // a late sample never integrates into a jump.
  double rate_max_dt_s = 0.05;  // [s]

  static MapperConfig from(Config& cfg);
};

class Mapper {
 public:
  explicit Mapper(MapperConfig config);

  // Feedback: the measured TCP (base frame) and gripper opening from the follower state.
  void on_state(const Eigen::Isometry3d& measured_tcp, double gripper_opening);
  void on_authority(int8_t state, double scale, int64_t grant_epoch);
  void set_calibration(const Eigen::Isometry3d& base_from_device, int64_t epoch);
  // Planned motion (tether-planner) leads the servo: no target while it does. When it ends, the
  // target becomes the measured TCP (where the plan left the arm), held until the operator
  // releases the clutch they held as the deadman; the next engage is a new mapping epoch there.
  void set_yielded(bool yielded);
  bool yielded() const { return yielded_; }

  // One target per device sample with a valid pose or a valid twist; nullopt before the first
  // follower state or for a sample with neither.
  std::optional<target_t> on_device(const device_sample_t& s, Micros now_us);

  // The device pose in the base frame (calibration, order and handedness applied).
  Eigen::Isometry3d device_in_base(const device_sample_t& s) const;
  int32_t mapping_epoch() const { return epoch_; }

 private:
  // The stages of on_device, in order.
  struct Increment {
    Eigen::Vector3d step, raw_step;  // base frame, scaled
    Eigen::Matrix3d turn, raw_turn;  // base frame, unscaled
  };
  double sample_interval_s(const device_sample_t& s, Micros now);
  Increment pose_increment(const Eigen::Isometry3d& raw, const Eigen::Isometry3d& filtered, double st) const;
  Increment rate_increment(const device_sample_t& s, double dt, double st) const;
  void apply_increment(const Increment& inc, double sr);
  void follow_trigger(double trigger, double dt);
  target_t target_message(const device_sample_t& s, Micros now, bool engaged, bool moving) const;
  void project(Eigen::Vector3d& p, const Eigen::Vector3d& step, bool& saturated) const;
  int8_t zone_of(const Eigen::Vector3d& p) const;

  MapperConfig cfg_;
  // The device conventions as read once from cfg_ (they never change after construction): no
  // string compare per sample.
  bool reads_xyzw_ = false, left_handed_ = false;
  bool have_state_ = false;
  Eigen::Isometry3d measured_tcp_ = Eigen::Isometry3d::Identity();
  double measured_gripper_ = 1.0;
  int8_t authority_ = authority_t::STATE_REVOKED;
  double authority_scale_ = 0;
  int64_t grant_epoch_ = -1, origin_grant_epoch_ = -1;
  bool revoked_since_origin_ = true;
  bool yielded_ = false, reseed_after_plan_ = false, wait_release_ = false;

  bool have_target_ = false, engaged_ = false, prev_recenter_ = false;
  int32_t epoch_ = 0;
  OneEuroPose filter_;
  Eigen::Isometry3d prev_filtered_ = Eigen::Isometry3d::Identity(), prev_raw_ = Eigen::Isometry3d::Identity();
  Eigen::Isometry3d target_ = Eigen::Isometry3d::Identity(), raw_target_ = Eigen::Isometry3d::Identity();
  Eigen::Vector3d intent_ = Eigen::Vector3d::Zero();  // filtered but not projected: saturation is intent - target
  double gripper_ = 1.0;
  Micros last_us_ = 0, last_device_us_ = 0;
  bool saturated_ = false;
  double saturation_m_ = 0;
};

}  // namespace tether

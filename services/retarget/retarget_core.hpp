#pragma once
// What tether-retarget decides per message (pure: inputs and time in, a hand_target_t out).
//
//   hand sample, authority ACTIVE/DEGRADED, palm seen   -> solve (the optimizer or the joint
//                                                          copy); occluded fingers held
//   tracking LOST or the palm not seen                  -> HOLD_LOST      (last target)
//   authority HOLD/REVOKED, or no authority heard       -> HOLD_AUTHORITY (last target)
//   no hand sample for max_sample_age_s (on_tick)       -> HOLD_STALE     (last target)
// A held hand never moves: the target is the last published one, so a hand that was closing
// when its input stopped stays where it was (no continued closing).
#include <cstdint>
#include <optional>
#include <string>

#include "common/clock.hpp"
#include "common/config.hpp"
#include "common/hand/hand_model.hpp"
#include "common/hand/glove_calibration.hpp"
#include "services/retarget/retargeter.hpp"
#include <tether/hand_sample_t.hpp>
#include <tether/hand_target_t.hpp>

namespace tether {

struct RetargetNodeConfig {
  std::string hand = "sim/models/hand16/hand16.toml";  // the robot hand's TOML (default: in the source tree)
  std::string method = "optimizer";                    // optimizer | joint_copy
  double keypoint_confidence_floor = 0.5;              // [0..1] a point under it is occluded
  double max_sample_age_s = 0.1;                       // [s] no hand sample this long: HOLD_STALE
  double authority_timeout_s = 0.2;                    // [s] no TETHER_AUTHORITY this long: HOLD_AUTHORITY
  double stale_publish_rate_hz = 30;                   // [Hz] how often a stale hold is republished
  std::string glove_calibration;                       // per-user glove file ("": optical input only)
  RetargetConfig solver;
  // [retarget] keys; relative paths are relative to base_dir.
  static RetargetNodeConfig from(Config& cfg, const std::string& base_dir);
};

struct RetargetCounters {
  int64_t solved = 0, held_fingers = 0, held_lost = 0, held_authority = 0, held_stale = 0, rejected_glove = 0;
};

class RetargetCore {
 public:
  RetargetCore(const HandModel& hand, RetargetNodeConfig config, std::optional<GloveCalibration> glove = std::nullopt);
  void on_authority(int8_t state, Micros now);
  // Every hand sample gets a target (solved or held). *reason says why a sample could not be
  // used (a glove sample with unknown sensors), empty otherwise.
  hand_target_t on_hand(const hand_sample_t& s, Micros now, std::string* reason = nullptr);
  // A stale hold when the input went quiet (every call while it is quiet), else nullopt.
  std::optional<hand_target_t> on_tick(Micros now);
  const RetargetCounters& counters() const { return counters_; }
  const RetargetNodeConfig& config() const { return cfg_; }
  const HandModel& hand() const { return hand_; }
  const Retargeter& retargeter() const { return retargeter_; }

 private:
  hand_target_t held(int8_t hold, Micros now) const;
  void fill_errors(hand_target_t& t, const HandErrors& e, const std::vector<bool>& measured) const;

  const HandModel& hand_;
  RetargetNodeConfig cfg_;
  std::optional<GloveCalibration> glove_;
  Retargeter retargeter_;
  Eigen::VectorXd joints_;  // the last published target
  hand_target_t last_{};    // its trace and seq, for holds
  std::vector<std::string> features_;
  int8_t authority_ = -1;
  Micros authority_us_ = 0, sample_us_ = 0;
  bool heard_sample_ = false;
  RetargetCounters counters_;
};

}  // namespace tether

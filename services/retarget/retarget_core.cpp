#include "services/retarget/retarget_core.hpp"
#include "common/data_dir.hpp"

#include <tether/authority_t.hpp>
#include <tether/device_sample_t.hpp>

namespace tether {

RetargetNodeConfig RetargetNodeConfig::from(Config& cfg, const std::string& base_dir) {
  RetargetNodeConfig c;
  // The shipped hand by default; a configured path is relative to the config's folder.
  const std::string hand = cfg.get_string(
      {"retarget.hand", "path", "the robot hand's TOML, relative to the config file; \"\" = the shipped hand16"}, "");
  c.hand = hand.empty() ? data_path(c.hand) : resolve_path(hand, base_dir);
  c.method = cfg.get_choice({"retarget.method", "", "or `joint_copy`"}, c.method, {"optimizer", "joint_copy"});
  c.keypoint_confidence_floor = cfg.get_double({"retarget.keypoint_confidence_floor", "[0..1]", "a point under it is occluded"},
                                               c.keypoint_confidence_floor, 0, 1);
  c.max_sample_age_s = cfg.get_double({"retarget.max_sample_age_s", "s", "stale after"}, c.max_sample_age_s, 0.001, 10);
  c.authority_timeout_s = cfg.get_double({"retarget.authority_timeout_s", "s", "authority silent this long = no authority"},
                                         c.authority_timeout_s, 0.001, 10);
  c.stale_publish_rate_hz = cfg.get_double({"retarget.stale_publish_rate_hz", "Hz", "how often a stale hold is republished"},
                                           c.stale_publish_rate_hz, 0.1, 1000);
  const std::string glove = cfg.get_string(
      {"retarget.glove_calibration", "path", "a glove user's calibration (`deploy/hand/`; \"\" = none, keypoints only)"}, "");
  c.glove_calibration = glove.empty() ? "" : resolve_path(glove, base_dir);
  c.solver = RetargetConfig::from(cfg);
  return c;
}

RetargetCore::RetargetCore(const HandModel& hand, RetargetNodeConfig config, std::optional<GloveCalibration> glove)
    : hand_(hand), cfg_(std::move(config)), glove_(std::move(glove)), retargeter_(hand, cfg_.solver) {
  joints_ = hand_.joints_from_variables(retargeter_.last());
  features_ = feature_names(hand_);
  last_.hand_seq = -1;
}

void RetargetCore::on_authority(int8_t state, Micros now) {
  authority_ = state;
  authority_us_ = now;
}

hand_target_t RetargetCore::held(int8_t hold, Micros now) const {
  hand_target_t t = last_;
  t.trace.utime_mapped = now;
  t.hand_model = hand_.name();
  t.method = cfg_.method == "optimizer" ? hand_target_t::METHOD_OPTIMIZER : hand_target_t::METHOD_JOINT_COPY;
  t.num_joints = static_cast<int16_t>(hand_.num_joints());
  t.joint_names = hand_.joint_names();
  t.position.assign(joints_.data(), joints_.data() + joints_.size());
  t.hold = hold;
  t.fingers_held = static_cast<int16_t>((1 << hand_.fingers().size()) - 1);
  t.num_features = static_cast<int16_t>(features_.size());
  t.feature_names = features_;
  t.feature_error.assign(features_.size(), -1.0);
  t.min_self_distance_m = hand_.min_self_distance(hand_.kinematics(hand_.variables_from_joints(joints_)));
  t.evaluations = 0;
  t.solve_time_us = 0;
  t.solver_status = 0;
  t.kept_last = retargeter_.rejected();
  return t;
}

void RetargetCore::fill_errors(hand_target_t& t, const HandErrors& e, const std::vector<bool>& measured) const {
  const std::vector<double> v = feature_values(hand_, e);
  // Features in feature_names order: tips per finger, pinches per non-thumb finger, aperture.
  const size_t nf = hand_.fingers().size();
  size_t k = 0;
  for (size_t f = 0; f < nf; ++f, ++k) t.feature_error[k] = measured[f] ? v[k] : -1.0;
  const int thumb = hand_.finger_index("thumb");
  for (size_t f = 0; f < nf; ++f) {
    if (static_cast<int>(f) == thumb) continue;
    t.feature_error[k] = measured[f] && measured[thumb] ? v[k] : -1.0;
    ++k;
  }
  bool all = true;
  for (bool m : measured) all = all && m;
  t.feature_error[k] = all ? v[k] : -1.0;
}

hand_target_t RetargetCore::on_hand(const hand_sample_t& s, Micros now, std::string* reason) {
  if (reason) reason->clear();
  heard_sample_ = true;
  sample_us_ = now;
  last_.trace = s.trace;
  last_.hand_seq = s.seq;
  const bool authority_fresh = authority_ >= 0 && now - authority_us_ <= from_seconds(cfg_.authority_timeout_s);
  const bool may_move = authority_fresh && (authority_ == authority_t::STATE_ACTIVE || authority_ == authority_t::STATE_DEGRADED);

  // The observation: keypoints, or a glove through its user's calibration and hand model.
  HumanHandObservation obs;
  if (s.num_keypoints == hand_keypoint::kCount) {
    HandKeypoints kp;
    for (int i = 0; i < hand_keypoint::kCount; ++i)
      kp[i] = Eigen::Vector3d(s.keypoints[i][0], s.keypoints[i][1], s.keypoints[i][2]);
    obs = observe_hand(kp, s.keypoint_confidence.data(), static_cast<float>(cfg_.keypoint_confidence_floor), s.left_hand);
  } else if (s.num_sensors > 0) {
    HumanHandAngles a;
    std::string why;
    if (!glove_)
      why = "a glove sample, but no retarget.glove_calibration";
    else
      glove_->angles(s.sensor_names, s.sensor_raw, a, &why);  // sets why when it fails
    if (!why.empty()) {
      ++counters_.rejected_glove;
      if (reason) *reason = why;
      ++counters_.held_lost;
      return held(hand_target_t::HOLD_LOST, now);
    }
    const HandKeypoints kp = HumanHand(glove_->size).keypoints(a);
    const std::array<float, hand_keypoint::kCount> seen = [] {
      std::array<float, hand_keypoint::kCount> c;
      c.fill(1.0f);
      return c;
    }();
    obs = observe_hand(kp, seen.data(), 0.5f);
  }
  if (s.tracking == device_sample_t::TRACKING_LOST || !obs.palm_visible) {
    ++counters_.held_lost;
    return held(hand_target_t::HOLD_LOST, now);
  }
  if (!may_move) {
    ++counters_.held_authority;
    return held(hand_target_t::HOLD_AUTHORITY, now);
  }

  const HandTargets targets = hand_targets(hand_, obs);
  std::vector<bool> held_fingers(hand_.fingers().size(), false), measured(hand_.fingers().size(), true);
  int16_t mask = 0;
  for (size_t f = 0; f < held_fingers.size(); ++f)
    if (!targets.visible[f]) {
      held_fingers[f] = true;
      measured[f] = false;
      mask = static_cast<int16_t>(mask | (1 << f));
    }
  hand_target_t t = held(mask ? hand_target_t::HOLD_FINGERS : hand_target_t::HOLD_NONE, now);
  t.fingers_held = mask;
  if (cfg_.method == "optimizer") {
    const RetargetResult r = retargeter_.solve(targets, held_fingers);
    joints_ = r.joints;
    t.evaluations = r.evaluations;
    t.solver_status = static_cast<int8_t>(r.status);
    t.kept_last = retargeter_.rejected();
  } else {
    // The naive copy, clamped into the limits; held fingers keep their joints; a copy that
    // collides is not published (the last one is kept).
    Eigen::VectorXd q = joint_copy(hand_, estimate_hand_angles(obs.palm_keypoints), true);
    for (size_t f = 0; f < held_fingers.size(); ++f)
      if (held_fingers[f])
        for (int j : hand_.fingers()[f].joints) q[j] = joints_[j];
    if (hand_.min_self_distance(hand_.kinematics(hand_.variables_from_joints(q))) >= 0) joints_ = q;
  }
  t.position.assign(joints_.data(), joints_.data() + joints_.size());
  const HandErrors e = hand_errors(hand_, joints_, targets);
  fill_errors(t, e, measured);
  t.min_self_distance_m = e.min_self_distance_m;
  ++counters_.solved;
  if (mask) ++counters_.held_fingers;
  last_.trace = t.trace;
  return t;
}

std::optional<hand_target_t> RetargetCore::on_tick(Micros now) {
  if (heard_sample_ && now - sample_us_ <= from_seconds(cfg_.max_sample_age_s)) return std::nullopt;
  ++counters_.held_stale;
  hand_target_t t = held(hand_target_t::HOLD_STALE, now);
  if (!heard_sample_) t.hand_seq = -1;
  return t;
}

}  // namespace tether

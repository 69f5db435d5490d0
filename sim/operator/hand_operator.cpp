#include "sim/operator/hand_operator.hpp"

#include "common/frames.hpp"

namespace tether {

Eigen::Isometry3d HandOperatorConfig::default_device_from_palm() {
  // 0.35 m in front of the tracker at 1.1 m, fingers pointing forward (+x), palm down (-z).
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  Eigen::Matrix3d R;
  R.col(2) = Eigen::Vector3d::UnitX();   // palm z: along the fingers
  R.col(0) = -Eigen::Vector3d::UnitZ();  // palm x: out of the palm, down
  R.col(1) = R.col(2).cross(R.col(0));   // toward the thumb
  T.linear() = R;
  T.translation() = Eigen::Vector3d(0.35, 0.0, 1.1);
  return T;
}

HandOperatorConfig HandOperatorConfig::from(Config& cfg, const std::string& base_dir) {
  HandOperatorConfig c;
  const std::string size =
      cfg.get_choice({"device_sim.hand.size", "", "the simulated human hand's size"}, "medium", {"small", "medium", "large"});
  c.size = size == "small" ? HumanHandSize::small() : size == "large" ? HumanHandSize::large() : HumanHandSize::medium();
  c.motion.sequence = cfg.get_strings(
      {"device_sim.hand.sequence", "", "the poses the hand goes through, in order (names from `sim/operator/hand_poses.cpp`)"},
      c.motion.sequence);
  c.motion.move_s = cfg.get_double({"device_sim.hand.move_s", "s", "time between two poses"}, c.motion.move_s, 0.05, 30);
  c.motion.hold_s = cfg.get_double({"device_sim.hand.hold_s", "s", "time each pose is held"}, c.motion.hold_s, 0, 30);
  c.noise_m =
      cfg.get_double({"device_sim.hand.noise_mm", "mm", "keypoint noise per sample (std)"}, c.noise_m * 1e3, 0, 20) * 1e-3;
  c.form = cfg.get_choice({"device_sim.hand.form", "", "`optical`: keypoints; `glove`: raw sensors through a glove calibration"},
                          c.form, {"optical", "glove"});
  const std::string glove = cfg.get_string(
      {"device_sim.hand.glove_calibration", "path", "the glove user's calibration (`deploy/hand/`), for `form = \"glove\"`"}, "");
  c.glove_calibration = glove.empty() ? "" : resolve_path(glove, base_dir);
  if (c.form == "glove" && c.glove_calibration.empty())
    throw ConfigError(cfg.source() + ": device_sim.hand.form = \"glove\" needs device_sim.hand.glove_calibration");
  c.device_id = cfg.get_string({"device_sim.hand.device_id", "", "the samples' device id"}, c.device_id);
  for (const std::string& f : cfg.get_strings({"device_sim.hand.occluded_fingers", "",
                                               "fingers whose points are occluded between `occlude_start_s` and its duration"},
                                              {})) {
    int idx = -1;
    for (int i = 0; i < kHumanFingers; ++i)
      if (f == kHumanFingerNames[i]) idx = i;
    if (idx < 0)
      throw ConfigError(cfg.source() + ": device_sim.hand.occluded_fingers: '" + f + "' is not thumb/index/middle/ring/little");
    c.occluded_fingers.push_back(idx);
  }
  c.occlude_start_s =
      cfg.get_double({"device_sim.hand.occlude_start_s", "s", "when the occlusion starts (none while its duration is 0)"}, 0, 0);
  c.occlude_duration_s = cfg.get_double({"device_sim.hand.occlude_duration_s", "s", "how long the occlusion lasts"}, 0, 0);
  c.lost_start_s =
      cfg.get_double({"device_sim.hand.lost_start_s", "s", "when the whole hand is lost (never while its duration is 0)"}, 0, 0);
  c.lost_duration_s = cfg.get_double({"device_sim.hand.lost_duration_s", "s", "how long it stays lost"}, 0, 0);
  c.seed = static_cast<uint64_t>(cfg.get_int({"device_sim.hand.seed", "", "the noise stream"}, 1, 0));
  return c;
}

HandOperator::HandOperator(HandOperatorConfig config, Micros start_us)
    : cfg_(std::move(config)), human_(cfg_.size), suite_(hand_pose_suite(human_)), start_us_(start_us), rng_(cfg_.seed) {
  for (const auto& name : cfg_.motion.sequence) find_pose(suite_, name);  // an unknown pose fails here, not mid-run
  if (cfg_.form == "glove") {
    glove_ = GloveCalibration::load(cfg_.glove_calibration);
    // The glove's wearer is the calibrated user: their hand model, not the configured size.
    human_ = HumanHand(glove_->size);
    suite_ = hand_pose_suite(human_);
  }
}

void HandOperator::observe_authority(const authority_t& a, Micros) {
  authority_ = a.state;
}

HumanHandAngles HandOperator::angles_at(Micros now) const {
  const double t = to_seconds(now - start_us_);
  return cfg_.motion.at(suite_, std::fmod(t, cfg_.motion.duration_s()));
}

bool HandOperator::occluded_at(Micros now) const {
  const double t = to_seconds(now - start_us_);
  return cfg_.occlude_duration_s > 0 && t >= cfg_.occlude_start_s && t < cfg_.occlude_start_s + cfg_.occlude_duration_s;
}

bool HandOperator::lost_at(Micros now) const {
  const double t = to_seconds(now - start_us_);
  return cfg_.lost_duration_s > 0 && t >= cfg_.lost_start_s && t < cfg_.lost_start_s + cfg_.lost_duration_s;
}

void HandOperator::sample(Micros now, device_sample_t& d, hand_sample_t& h) {
  const HumanHandAngles a = angles_at(now);
  const bool lost = lost_at(now);
  unsigned mask = 0;
  if (occluded_at(now))
    for (int f : cfg_.occluded_fingers) mask |= 1u << f;

  d = device_sample_t{};
  d.trace.utime_device = now;
  d.device_id = cfg_.device_id;
  d.device_kind = device_sample_t::KIND_HAND;
  d.pose = to_pose(cfg_.device_from_palm);
  d.pose_valid = !lost;
  h = hand_sample_t{};
  h.device_id = cfg_.device_id;
  h.left_hand = false;
  if (cfg_.form == "optical") {
    h.source = hand_sample_t::SOURCE_OPTICAL;
    HandTrackerModel tm;
    tm.noise_m = cfg_.noise_m;
    if (lost) tm.visible_confidence = tm.occluded_confidence;  // every point, knuckles and wrist too
    const TrackedHand t = track_hand(human_, a, cfg_.device_from_palm, tm, lost ? 0x1Fu : mask, rng_);
    h.num_keypoints = hand_keypoint::kCount;
    h.keypoints.resize(hand_keypoint::kCount);
    h.keypoint_confidence.assign(t.confidence.begin(), t.confidence.end());
    float sum = 0;
    for (int i = 0; i < hand_keypoint::kCount; ++i) {
      h.keypoints[i] = {t.keypoints[i].x(), t.keypoints[i].y(), t.keypoints[i].z()};
      sum += t.confidence[i];
    }
    d.confidence = sum / hand_keypoint::kCount;
    d.num_keypoints = h.num_keypoints;
    d.keypoints = h.keypoints;
  } else {
    // A glove senses the joints it has; occlusion does not apply, a lost glove sends nothing new.
    h.source = hand_sample_t::SOURCE_GLOVE;
    for (const auto& [name, sensor] : glove_->sensors) {
      h.sensor_names.push_back(name);
      h.sensor_raw.push_back(glove_->raw_for(name, a.finger[sensor.finger][sensor.joint]));
    }
    h.num_sensors = static_cast<int16_t>(h.sensor_names.size());
    d.confidence = lost ? 0.0f : 1.0f;
    mask = 0;
  }
  d.tracking = lost ? device_sample_t::TRACKING_LOST : mask ? device_sample_t::TRACKING_LIMITED : device_sample_t::TRACKING_OK;
  h.tracking = d.tracking;
  h.confidence = d.confidence;

  // The person: ACK while REVOKED (once a second, not while the hand is lost), clutch held in HOLD and up.
  if (authority_ == authority_t::STATE_REVOKED && !lost && now - last_ack_us_ > kMicrosPerSecond) {
    operator_event_t e{};
    e.seq = event_seq_++;
    e.utime = now;
    e.source = "hand_operator";
    e.kind = operator_event_t::KIND_ACK;
    events_.push_back(e);
    last_ack_us_ = now;
  }
  if (authority_ != authority_t::STATE_REVOKED && !lost) d.buttons |= device_sample_t::BUTTON_CLUTCH;
}

std::vector<operator_event_t> HandOperator::take_events() {
  std::vector<operator_event_t> out;
  out.swap(events_);
  return out;
}

}  // namespace tether

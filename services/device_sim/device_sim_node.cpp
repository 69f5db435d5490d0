#include "services/device_sim/device_sim_node.hpp"

#include <lcm/lcm-cpp.hpp>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <limits>

#include <nlohmann/json.hpp>
#include <sstream>

#include "common/channels.hpp"
#include "common/decode.hpp"
#include "common/frames.hpp"
#include "sim/operator/device_conventions.hpp"

namespace tether {

DeviceSimOptions DeviceSimOptions::from(Config& cfg, const std::string& base_dir) {
  DeviceSimOptions o;
  o.rate_hz = cfg.get_double({"device_sim.rate_hz", "Hz", "sample rate"}, o.rate_hz, 1, 2000);
  o.source = cfg.get_choice({"device_sim.source", "", "`scripted`, `trajectory`, `replay` or `rehearsal`"}, o.source,
                            {"scripted", "trajectory", "replay", "rehearsal", "hand"});
  o.scene_calibration = cfg.get_bool({"device_sim.scene_calibration", "",
                                      "with `source = \"scripted\"`: publish the simulator's true stance as a `scene_default` "
                                      "record; the deploy sessions set false and load the rehearsal record"},
                                     o.source == "scripted");
  o.path =
      cfg.get_string({"device_sim.path", "path", "trajectory CSV or LCM log (`source = \"trajectory\"` or `\"replay\"`)"}, "");
  if (!o.path.empty() && !std::filesystem::path(o.path).is_absolute())
    o.path = (std::filesystem::path(base_dir) / o.path).string();
  o.channel = cfg.get_string({"device_sim.channel", "", "`TETHER_DEVICE_UPSTREAM` when tether-fault relays the device stream"},
                             o.channel);
  if (!find_channel(o.channel))
    throw ConfigError(cfg.source() + ": device_sim.channel \"" + o.channel + "\" is not in the channel table");
  o.op = OperatorConfig::from(cfg);
  if (o.source == "hand") o.hand = HandOperatorConfig::from(cfg, base_dir);
  if (o.source == "rehearsal") {
    auto& r = o.rehearsal;
    r.base_from_device = o.op.base_from_device;
    if (o.op.device_frame == "webxr") r.device_id = "webxr_right";  // the record is for the headset's controller
    r.plan = RehearsalPlan::from(cfg);
    r.convention = cfg.get_choice({"device_sim.rehearsal.convention", "",
                                   "a classic mistake for the simulated device: `swapped_axes`, `sign_flip`, `left_handed`, "
                                   "`degrees_as_radians`, `xyzw_as_wxyz`, `centimetres_as_metres`, `tool_offset`"},
                                  r.convention, kDeviceConventions);
    r.runs = static_cast<int>(
        cfg.get_int({"device_sim.rehearsal.runs", "",
                     "rehearsals per start, RECENTER between; 0 = only the step test (for `tether-calibrate --verify`)"},
                    r.runs, 0, 10));
    r.move_s = cfg.get_double({"device_sim.rehearsal.move_s", "s", "min-jerk move between poses; hold before the trigger"},
                              r.move_s, 0.1, 10);
    r.hold_s = cfg.get_double({"device_sim.rehearsal.hold_s", "s", "min-jerk move between poses; hold before the trigger"},
                              r.hold_s, 0.6, 10);
    r.position_noise_m = cfg.get_double({"device_sim.rehearsal.position_noise_m", "m", "tracker noise per sample (std)"},
                                        r.position_noise_m, 0, 0.01);
    r.orientation_noise_rad =
        cfg.get_double({"device_sim.rehearsal.orientation_noise_deg", "deg", "tracker noise per sample (std)"},
                       r.orientation_noise_rad * 180 / M_PI, 0, 1) *
        M_PI / 180;
    r.recenter_yaw_rad = cfg.get_double({"device_sim.rehearsal.recenter_yaw_deg", "deg",
                                         "what RECENTER does to the tracking frame (VR runtimes re-origin it)"},
                                        0, -180, 180) *
                         M_PI / 180;
    r.recenter_shift_m = cfg.get_double(
        {"device_sim.rehearsal.recenter_shift_m", "m", "what RECENTER does to the tracking frame (VR runtimes re-origin it)"}, 0,
        -1, 1);
    r.step_m = cfg.get_double({"device_sim.rehearsal.step_m", "m", "each step of the dynamic step test"}, r.step_m, 0.005, 0.2);
    r.seed = o.op.seed;
  }
  std::vector<std::string> kinds = kDeviceFaultKinds;
  kinds.insert(kinds.begin(), "none");
  o.fault.kind = cfg.get_choice({"device_sim.fault.kind", "", "one of the faults above"}, o.fault.kind, kinds);
  o.fault.start_s = cfg.get_double({"device_sim.fault.start_s", "s", "when, how long"}, o.fault.start_s, 0, 1e6);
  o.fault.duration_s = cfg.get_double({"device_sim.fault.duration_s", "s", "when, how long"}, o.fault.duration_s, 0, 1e6);
  o.fault.value =
      cfg.get_double({"device_sim.fault.value", "", "`low_confidence`: the confidence (0.2); `rate_drop`: keep 1 in N (10)"},
                     o.fault.value, 0, 1e6);
  if ((o.source == "trajectory" || o.source == "replay") && o.path.empty())
    throw ConfigError(cfg.source() + ": device_sim.path is needed for source " + o.source);
  return o;
}

DeviceSimNode::DeviceSimNode(DeviceSimOptions options) : options_(std::move(options)) {
  if (options_.source == "scripted") {
    op_ = std::make_unique<ScriptedOperator>(options_.op);
  } else if (options_.source == "rehearsal" || options_.source == "hand") {
    // made in setup(): it starts at the node's start time
  } else if (options_.source == "trajectory") {
    std::ifstream in(options_.path);
    if (!in) throw std::runtime_error(options_.path + ": cannot read the trajectory file");
    std::string line;
    int n = 0;
    while (std::getline(in, line)) {
      ++n;
      if (line.empty() || line[0] == '#' || line.rfind("t_s", 0) == 0) continue;
      std::replace(line.begin(), line.end(), ',', ' ');
      std::istringstream f(line);
      double t, v[7];
      int buttons;
      float trigger;
      if (!(f >> t >> v[0] >> v[1] >> v[2] >> v[3] >> v[4] >> v[5] >> v[6] >> buttons >> trigger))
        throw std::runtime_error(options_.path + ":" + std::to_string(n) + ": expected t_s,x,y,z,qw,qx,qy,qz,buttons,trigger");
      device_sample_t s{};
      std::copy(v, v + 3, s.pose.position);
      std::copy(v + 3, v + 7, s.pose.orientation);
      if (auto bad = check_pose(s.pose, "trajectory pose"))
        throw std::runtime_error(options_.path + ":" + std::to_string(n) + ": " + bad->text);
      s.pose_valid = true;
      s.buttons = buttons;
      s.trigger = trigger;
      frames_.push_back({from_seconds(t), s});
    }
    if (frames_.empty()) throw std::runtime_error(options_.path + ": no samples in the trajectory file");
  } else {
    lcm::LogFile log(options_.path, "r");
    if (!log.good()) throw std::runtime_error(options_.path + ": cannot read the LCM log");
    Micros first = -1;
    while (const lcm::LogEvent* e = log.readNextEvent()) {
      if (e->channel != channel::kDevice) continue;
      device_sample_t s;
      if (decode_only(e->data, static_cast<size_t>(e->datalen), s)) continue;
      const Micros t = s.trace.utime_acquire ? s.trace.utime_acquire : e->timestamp;
      if (first < 0) first = t;
      frames_.push_back({t - first, s});
    }
    if (frames_.empty()) throw std::runtime_error(options_.path + ": no TETHER_DEVICE samples in the log");
  }
}

Micros DeviceSimNode::local_stamp(const NodeContext& ctx, Micros stamp, const ReceiveInfo& i) {
  if (stamp <= 0 || !ctx.from_other_host(i)) return stamp;
  // The simulated person reacts on this host's clock. A stamp from the robot's host is read through
  // the measured offset (its best estimate: a reaction time is not a safety bound); when that
  // clock is not measured (the seal lets nothing through then), the arrival stands in for it.
  const auto local = ctx.to_local(stamp, i);
  return local ? local->us : i.now_us;
}

const authority_t& DeviceSimNode::on_local_clock(const NodeContext& ctx, const authority_t& a, const ReceiveInfo& i) {
  if (!ctx.from_other_host(i)) return a;
  local_authority_ = a;
  local_authority_.utime = local_stamp(ctx, a.utime, i);
  local_authority_.since_utime = local_stamp(ctx, a.since_utime, i);
  return local_authority_;
}

void DeviceSimNode::setup(NodeContext& ctx) {
  start_us_ = ctx.now_us();
  if (op_) {
    op_->reset(options_.op.seed, options_.op.failure, start_us_);
    // The scripted operator looks at the arm and the task when it acts (its tick, a verdict): the
    // newest state will do, and 500 Hz of states need not wake it.
    ctx.subscribe_latest<follower_state_t>(
        channel::kState, [this](const follower_state_t& s, const ReceiveInfo& i) { op_->observe_state(s, i.now_us); });
    ctx.subscribe_latest<task_state_t>(channel::kTask,
                                       [this](const task_state_t& t, const ReceiveInfo& i) { op_->observe_task(t, i.now_us); });
    ctx.subscribe<authority_t>(channel::kAuthority, [this, &ctx](const authority_t& a, const ReceiveInfo& i) {
      op_->observe_authority(on_local_clock(ctx, a, i), i.now_us);
    });
    ctx.subscribe<plan_status_t>(channel::kPlan,
                                 [this](const plan_status_t& p, const ReceiveInfo& i) { op_->observe_plan(p, i.now_us); });
    // A reset starts a new attempt; its label may ask for a failure ("failure=miss_grasp").
    ctx.subscribe<episode_event_t>(channel::kEpisode, [this](const episode_event_t& e, const ReceiveInfo& i) {
      if (e.kind != episode_event_t::KIND_RESET) return;
      std::string failure = options_.op.failure;
      if (e.label.rfind("failure=", 0) == 0) failure = e.label.substr(8);
      op_->reset(static_cast<uint64_t>(e.seed), failure, i.now_us);
    });
  }
  if (options_.source == "rehearsal") {
    rehearsal_ = std::make_unique<RehearsalOperator>(options_.rehearsal, start_us_);
    ctx.subscribe<authority_t>(channel::kAuthority, [this, &ctx](const authority_t& a, const ReceiveInfo& i) {
      rehearsal_->observe_authority(on_local_clock(ctx, a, i), i.now_us);
    });
    ctx.subscribe<calibration_t>(channel::kCalibration, [this, &ctx](const calibration_t& c, const ReceiveInfo& i) {
      calibration_t local = c;
      local.utime = local_stamp(ctx, c.utime, i);
      rehearsal_->observe_calibration(local, i.now_us);
    });
  }
  if (options_.source == "hand") {
    hand_ = std::make_unique<HandOperator>(options_.hand, start_us_);
    ctx.subscribe<authority_t>(channel::kAuthority, [this, &ctx](const authority_t& a, const ReceiveInfo& i) {
      hand_->observe_authority(on_local_clock(ctx, a, i), i.now_us);
    });
  }
  ctx.subscribe<fault_event_t>(channel::kFault,
                               [this, &ctx](const fault_event_t& e, const ReceiveInfo& i) { on_fault_event(ctx, e, i.now_us); });
  ctx.add_timer("device", period_from_rate_hz(options_.rate_hz), [this, &ctx](Micros now) { tick(ctx, now); });
  if (options_.scene_calibration)
    ctx.add_timer("calibration", kMicrosPerSecond, [this, &ctx](Micros now) {
      calibration_t c{};
      c.utime = now;
      c.epoch = 1;
      c.device_id = "scripted_vr_right";
      c.device_frame = "tracking";
      c.base_frame = "base_link";
      c.base_from_device = to_pose(options_.op.base_from_device);
      c.handedness = calibration_t::HANDED_RIGHT;
      c.method = "scene_default";
      ctx.publish(channel::kCalibration, c);
    });
}

void DeviceSimNode::on_fault_event(NodeContext& ctx, const fault_event_t& e, Micros now) {
  if (e.target != service_name()) return;
  if (e.phase == fault_event_t::PHASE_CLEAR) {
    if (active_.kind == e.fault || e.fault == "all") active_ = ActiveFault{};
    ctx.log("fault cleared by " + e.scenario + ": " + e.fault);
    return;
  }
  if (std::find(kDeviceFaultKinds.begin(), kDeviceFaultKinds.end(), e.fault) == kDeviceFaultKinds.end()) {
    ctx.counters().add("fault.unknown_kind");
    ctx.log("ignored an unknown fault '" + e.fault + "' from " + e.scenario);
    return;
  }
  double duration_s = 0, value = 0;
  try {
    const auto p = nlohmann::json::parse(e.parameters.empty() ? "{}" : e.parameters);
    duration_s = p.value("duration_s", 0.0);
    value = p.value("value", 0.0);
  } catch (const std::exception& ex) {
    ctx.counters().add("fault.bad_parameters");
    ctx.log("ignored fault '" + e.fault + "': parameters are not JSON (" + ex.what() + ")");
    return;
  }
  start_fault(ctx, e.fault, value, duration_s > 0 ? now + from_seconds(duration_s) : 0);
  ctx.log("fault injected by " + e.scenario + ": " + e.fault);
}

void DeviceSimNode::start_fault(NodeContext& ctx, const std::string& kind, double value, Micros until) {
  active_ = ActiveFault{kind, value, until};
  frozen_stamp_ = last_.trace.utime_device;
  ctx.counters().add("fault." + kind);
  if (kind == "exit") ctx.request_stop(3, "fault drill: exit");
}

bool DeviceSimNode::apply_fault(NodeContext& ctx, device_sample_t& s, Micros now) {
  // A fault scheduled in the config ([device_sim.fault]): announced on TETHER_FAULT by us.
  const auto& f = options_.fault;
  if (f.kind != "none" && !fault_done_) {
    const Micros t = now - start_us_;
    const bool in_window = t >= from_seconds(f.start_s) && t < from_seconds(f.start_s + f.duration_s);
    if (in_window != fault_active_) {
      fault_active_ = in_window;
      if (!in_window) fault_done_ = true;
      fault_event_t e{};
      e.seq = fault_seq_++;
      e.utime = now;
      e.scenario = "device_sim";
      e.fault = f.kind;
      e.target = service_name();
      e.phase = in_window ? fault_event_t::PHASE_INJECT : fault_event_t::PHASE_CLEAR;
      std::ostringstream p;
      p << "{\"start_s\": " << f.start_s << ", \"duration_s\": " << f.duration_s << ", \"value\": " << f.value << "}";
      e.parameters = p.str();
      ctx.publish(channel::kFault, e);
      ctx.log(std::string(in_window ? "injecting fault " : "cleared fault ") + f.kind);
      if (in_window)
        start_fault(ctx, f.kind, f.value, 0);
      else
        active_ = ActiveFault{};
    }
  }
  // A fault injected over the bus (tether-fault) ends at its CLEAR or its duration.
  if (active_.until_us > 0 && now >= active_.until_us) active_ = ActiveFault{};
  const std::string& kind = active_.kind;
  if (kind == "none") return true;
  if (kind == "frozen_stamp") s.trace.utime_device = frozen_stamp_;
  if (kind == "repeated_packet") {
    s = last_;  // the same packet again, seq and all
    return true;
  }
  if (kind == "tracking_loss") {
    s.tracking = device_sample_t::TRACKING_LOST;
    s.pose_valid = false;
  }
  if (kind == "clutch_release") s.buttons &= ~device_sample_t::BUTTON_CLUTCH;  // the hand opened
  if (kind == "low_confidence") s.confidence = static_cast<float>(active_.value > 0 ? active_.value : 0.2);
  if (kind == "nan_pose") s.pose.position[0] = std::numeric_limits<double>::quiet_NaN();
  if (kind == "rate_drop") {
    const int64_t keep = active_.value >= 1 ? static_cast<int64_t>(active_.value) : 10;
    if (tick_count_ % keep != 0) {
      ++seq_;  // a dropped sample still used its number: the receiver sees the gap
      return false;
    }
  }
  return true;
}

void DeviceSimNode::tick(NodeContext& ctx, Micros now) {
  ++tick_count_;
  device_sample_t s{};
  if (op_) {
    s = op_->sample(now);
    for (auto& e : op_->take_events()) ctx.publish(channel::kOperator, e);
  } else if (rehearsal_) {
    s = rehearsal_->sample(now);
    for (auto& e : rehearsal_->take_events()) ctx.publish(channel::kOperator, e);
  } else if (hand_) {
    hand_->sample(now, s, hand_sample_);
    for (auto& e : hand_->take_events()) ctx.publish(channel::kOperator, e);
  } else {
    const Micros t = now - start_us_;
    while (next_frame_ + 1 < frames_.size() && frames_[next_frame_ + 1].t <= t) ++next_frame_;
    s = frames_[next_frame_].s;
    s.trace.utime_device = now;
    s.trace.utime_acquire = now;
    s.device_kind = device_sample_t::KIND_SYNTHETIC;
    s.tracking = device_sample_t::TRACKING_OK;
    s.confidence = 1.0f;
  }
  s.seq = seq_;
  s.trace.device_seq = s.seq;
  s.trace.utime_acquire = now;
  const bool send = apply_fault(ctx, s, now);
  if (!send) return;
  if (active_.kind != "repeated_packet") ++seq_;
  last_ = s;
  ctx.publish(options_.channel, s);
  if (hand_) {
    // The hand's detail: the same frame's seq and trace (a repeated packet repeats it too).
    if (active_.kind != "repeated_packet") {
      hand_sample_.seq = s.seq;
      hand_sample_.trace = s.trace;
      last_hand_ = hand_sample_;
    }
    ctx.publish(channel::kHand, last_hand_);
  }
}

}  // namespace tether

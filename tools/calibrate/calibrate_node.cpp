#include "tools/calibrate/calibrate_node.hpp"

#include <filesystem>
#include <fstream>

#include "common/channels.hpp"
#include "common/version.hpp"
#include "common/decode.hpp"
#include "tools/latency/latency.hpp"
#include "tools/plot/plot.hpp"

namespace tether {

CalibrateOptions CalibrateOptions::from(Config& cfg) {
  CalibrateOptions o;
  o.plan = RehearsalPlan::from(cfg);
  auto& r = o.rehearsal;
  r.capture_window_s = cfg.get_double(
      {"calibration.capture_window_s", "s", "samples before the trigger pull that make a capture"}, r.capture_window_s, 0.1, 5);
  r.still_position_m = cfg.get_double({"calibration.still_position_m", "m", "drift allowed within a capture window"},
                                      r.still_position_m, 0.0001, 0.05);
  r.still_rotation_rad = cfg.get_double({"calibration.still_rotation_deg", "deg", "drift allowed within a capture window"},
                                        r.still_rotation_rad * 180 / M_PI, 0.01, 10) *
                         M_PI / 180;
  r.repeats = cfg.get_strings({"calibration.repeats", "", "the runs"}, r.repeats);
  for (const auto& x : r.repeats)
    if (x != "initial" && x != "recenter" && x != "restart")
      throw ConfigError(cfg.source() + ": calibration.repeats: \"" + x + "\" is not initial, recenter or restart");
  // The mapper's reading of the device: the fit must see what the mapper will see.
  r.xyzw = cfg.get_choice({"mapper.quaternion_order", "", "how the device writes orientations (`xyzw` for OpenXR-style)"}, "wxyz",
                          {"wxyz", "xyzw"}) == "xyzw";
  r.left_handed =
      cfg.get_choice({"mapper.handedness", "", "`left` mirrors the device frame in y"}, "right", {"right", "left"}) == "left";
  auto& t = o.tolerances;
  t.residual_max_m =
      cfg.get_double({"calibration.residual_max_m", "m", "a capture this far from its reference after the fit refuses"},
                     t.residual_max_m, 0.0001, 0.1);
  t.rotation_error_max_deg =
      cfg.get_double({"calibration.rotation_error_max_deg", "deg", "rotation steps: axis or angle off the prompt"},
                     t.rotation_error_max_deg, 0.01, 30);
  t.pivot_max_m = cfg.get_double({"calibration.pivot_max_m", "m", "grip motion during a pure rotation before `tool_offset`"},
                                 t.pivot_max_m, 0.0001, 0.1);
  t.repeat_position_m =
      cfg.get_double({"calibration.repeat_position_m", "m", "repeats must agree at the mark"}, t.repeat_position_m, 0.0001, 0.1);
  t.repeat_rotation_deg = cfg.get_double({"calibration.repeat_rotation_deg", "deg", "repeats must agree at the mark"},
                                         t.repeat_rotation_deg, 0.001, 10);
  o.device_serial = cfg.get_string({"calibration.device_serial", "", "the device's serial in the record (\"\" = its device id)"},
                                   o.device_serial);
  o.operator_profile = cfg.get_string({"calibration.operator_profile", "", "for the record"}, o.operator_profile);
  o.step_test = cfg.get_bool({"calibration.step_test", "", "the dynamic step test after the record"}, o.step_test);
  o.step_test_timeout_s = cfg.get_double({"calibration.step_test_timeout_s", "s", "the dynamic step test after the record"},
                                         o.step_test_timeout_s, 1, 600);
  return o;
}

CalibrateNode::CalibrateNode(CalibrateOptions options, LineSink out)
    : options_(std::move(options)), out_(std::move(out)), core_(options_.plan, options_.rehearsal) {}

CalibrateNode::~CalibrateNode() = default;

void CalibrateNode::say(const std::string& line) const {
  if (out_)
    out_(line);
  else
    std::printf("%s\n", line.c_str()), std::fflush(stdout);
}

void CalibrateNode::setup(NodeContext& ctx) {
  ctx.subscribe<calibration_t>(channel::kCalibration, [this](const calibration_t& c, const ReceiveInfo& i) {
    heard_epoch_ = std::max(heard_epoch_, c.epoch);
    record_event(channel::kCalibration, c, i.now_us);
    if (options_.verify_only && !record_) {
      record_ = CalibrationRecord::from_message(c);
      published_at_ = i.now_us;
      say("verifying calibration epoch " + std::to_string(c.epoch) + " (" + c.method + ", " + c.device_id + ") in use");
      start_step_test(*record_);
    }
  });
  ctx.subscribe<device_sample_t>(channel::kDevice,
                                 [this, &ctx](const device_sample_t& s, const ReceiveInfo& i) { on_device(&ctx, s, i.now_us); });
  ctx.subscribe<target_t>(channel::kTarget, [this](const target_t& t, const ReceiveInfo& i) {
    if (step_) step_->on_target(t);
    record_event(channel::kTarget, t, i.now_us);
  });
  ctx.subscribe<follower_state_t>(channel::kState, [this](const follower_state_t& s, const ReceiveInfo& i) {
    if (step_) step_->on_state(s);
    record_event(channel::kState, s, i.now_us);
  });
  ctx.subscribe<joint_command_t>(channel::kCommand, [this](const joint_command_t& c, const ReceiveInfo& i) {
    record_event(channel::kCommand, c, i.now_us);
  });
  ctx.subscribe<authority_t>(channel::kAuthority, [this](const authority_t& a, const ReceiveInfo& i) {
    record_event(channel::kAuthority, a, i.now_us);
  });
  // Republish the new record once a second (the mapper adopts it on the first; loggers and late
  // joiners see it), and time out a step test nobody does.
  ctx.add_timer("record", kMicrosPerSecond, [this, &ctx](Micros now) {
    if (!said_first_prompt_ && !options_.verify_only) {
      said_first_prompt_ = true;
      say(core_.current_prompt());
    }
    if (!record_) return;
    if (publish_record_) ctx.publish(channel::kCalibration, record_->to_message(calibration_seq_++));
    if (!options_.step_test && now - published_at_ >= 2 * kMicrosPerSecond)
      ctx.request_stop(0, "calibration epoch " + std::to_string(record_->epoch) + " written");
    if (step_ && now - published_at_ > from_seconds(options_.step_test_timeout_s)) {
      say("step test: no step-and-release within " + std::to_string(static_cast<int>(options_.step_test_timeout_s)) + " s");
      finish_step_test(ctx);
    }
  });
}

template <class Msg>
void CalibrateNode::record_event(const std::string& channel, const Msg& m, Micros now) {
  if (step_log_) step_log_->write(channel, m, now);
}

void CalibrateNode::on_device(NodeContext* ctx, const device_sample_t& s, Micros now) {
  if (!core_.done() && !options_.verify_only) {
    if (!said_first_prompt_) {
      said_first_prompt_ = true;
      say(core_.current_prompt());
    }
    for (const auto& line : core_.on_sample(s, now)) say(line);
    if (core_.waiting_for() == RehearsalCore::Waiting::kRestart && restart_needed_) {
      restart_needed_();
      restart_needed_ = nullptr;
    }
    if (core_.done()) {
      const int code = finish_rehearsal(ctx, now);
      if (ctx && code != 0) ctx->request_stop(code, "calibration refused: " + fit_->mistakes.front().code);
    }
    return;
  }
  if (step_) {
    record_event(channel::kDevice, s, now);
    step_->on_device(s);
    if (step_->finished() && ctx) finish_step_test(*ctx);
  }
}

int CalibrateNode::finish_rehearsal(NodeContext* ctx, Micros now) {
  fit_ = fit_rehearsal(core_, options_.tolerances);
  say(fit_->to_text());
  if (!fit_->ok) {
    say("no record written: fix the mistake above and rehearse again");
    write_report();
    return 1;
  }
  CalibrationRecord r;
  int64_t previous = heard_epoch_;
  if (std::filesystem::exists(options_.record_path)) {
    try {
      previous = std::max(previous, CalibrationRecord::load(options_.record_path).epoch);
    } catch (const std::exception& e) {
      say(std::string("note: the old record is unreadable, its epoch not counted: ") + e.what());
    }
  }
  r.epoch = options_.epoch > 0 ? options_.epoch : previous + 1;
  r.device_id = core_.device_id();
  r.device_serial = options_.device_serial.empty() ? core_.device_id() : options_.device_serial;
  r.mount_revision = options_.plan.mount_revision;
  r.operator_profile = options_.operator_profile;
  r.method = "rehearsal";
  r.software_version = software_version();
  r.created_utc = options_.created_utc;
  r.utime = now;
  r.base_from_device = fit_->base_from_device;
  r.quaternion_order = options_.rehearsal.xyzw ? "xyzw" : "wxyz";
  r.handedness = options_.rehearsal.left_handed ? "left" : "right";
  r.num_samples = fit_->samples;
  r.residual_rms_m = fit_->residual_rms_m;
  r.residual_max_m = fit_->residual_max_m;
  r.evidence = fit_->to_json();
  r.evidence["tolerances"] = {{"residual_max_m", options_.tolerances.residual_max_m},
                              {"rotation_error_max_deg", options_.tolerances.rotation_error_max_deg},
                              {"pivot_max_m", options_.tolerances.pivot_max_m},
                              {"repeat_position_m", options_.tolerances.repeat_position_m},
                              {"repeat_rotation_deg", options_.tolerances.repeat_rotation_deg}};
  r.evidence["plan"] = {
      {"translation_m", options_.plan.translation_m},
      {"rotation_deg", options_.plan.rotation_rad * 180 / M_PI},
      {"mark_m", {options_.plan.mark_in_base.x(), options_.plan.mark_in_base.y(), options_.plan.mark_in_base.z()}},
      {"repeats", options_.rehearsal.repeats}};
  r.save(options_.record_path);
  record_ = r;
  say("wrote " + options_.record_path + ": calibration epoch " + std::to_string(r.epoch));
  if (ctx) {
    publish_record_ = true;
    ctx->publish(channel::kCalibration, r.to_message(calibration_seq_++));
    published_at_ = now;
    if (options_.step_test) start_step_test(r);
  }
  write_report();
  return 0;
}

void CalibrateNode::start_step_test(const CalibrationRecord& r) {
  step_ = std::make_unique<StepTestAnalyzer>(r.base_from_device.linear(), options_.rehearsal.xyzw, options_.rehearsal.left_handed,
                                             r.epoch);
  if (!options_.report_dir.empty()) {
    std::filesystem::create_directories(options_.report_dir);
    step_log_ = std::make_unique<TypedLogWriter>(options_.report_dir + "/step_test.lcmlog");
  }
  say("step test: engage the clutch (ACK first if asked) and make a step along each device axis, then let go");
}

void CalibrateNode::finish_step_test(NodeContext& ctx) {
  step_result_ = step_->result();
  step_.reset();
  if (step_log_) {
    step_log_.reset();  // closes the file
    LatencyAnalyzer a;
    a.add_log(options_.report_dir + "/step_test.lcmlog");
    step_result_->latency = a.report().to_json();
    say(a.report().to_text());
  }
  say(step_result_->to_text());
  if (!options_.report_dir.empty() && !step_result_->steps.empty()) {
    // All steps on one time base: two clouds, the mapped target and the follower's TCP.
    std::vector<plot::Series> series{{"mapped target (" + std::to_string(step_result_->steps.size()) + " steps)", {}, {}},
                                     {"follower TCP", {}, {}}};
    for (const auto& s : step_result_->steps) {
      series[0].x.insert(series[0].x.end(), s.target_t_ms.begin(), s.target_t_ms.end());
      series[0].y.insert(series[0].y.end(), s.target_progress.begin(), s.target_progress.end());
      series[1].x.insert(series[1].x.end(), s.state_t_ms.begin(), s.state_t_ms.end());
      series[1].y.insert(series[1].y.end(), s.state_progress.begin(), s.state_progress.end());
    }
    plot::timeline_png(options_.report_dir + "/step_response.png",
                       "Step test: mapped target and follower TCP after a device step", "time since the device step began [ms]",
                       "fraction of the expected base step", series);
    say("wrote " + options_.report_dir + "/step_response.png");
  }
  write_report();
  ctx.request_stop(step_result_->known_axis_ok ? 0 : 4,
                   step_result_->known_axis_ok ? "step test passed" : "known-axis test failed");
}

void CalibrateNode::write_report() const {
  if (options_.report_dir.empty()) return;
  std::filesystem::create_directories(options_.report_dir);
  nlohmann::json j{{"fit", fit_ ? fit_->to_json() : nlohmann::json()}};
  if (record_) j["record"] = record_->to_json();
  if (step_result_) j["step_test"] = step_result_->to_json();
  j["refused_captures"] = core_.refused_captures();
  std::ofstream(options_.report_dir + "/report.json") << j.dump(2) << "\n";
  std::ofstream txt(options_.report_dir + "/report.txt");
  if (fit_) txt << fit_->to_text();
  if (step_result_) txt << step_result_->to_text();
}

int CalibrateNode::run_from_log(const std::string& path) {
  {
    // First pass: every epoch the log knows of (the new record must be newer than all of them,
    // also those published after the rehearsal it holds).
    lcm::LogFile log(path, "r");
    if (!log.good()) throw std::runtime_error(path + ": cannot read the LCM log");
    while (const lcm::LogEvent* e = log.readNextEvent()) {
      calibration_t c;
      if (e->channel == channel::kCalibration && !decode_only(e->data, static_cast<size_t>(e->datalen), c))
        heard_epoch_ = std::max(heard_epoch_, c.epoch);
    }
  }
  lcm::LogFile log(path, "r");
  say(core_.current_prompt());
  said_first_prompt_ = true;
  uint64_t bad = 0;
  while (const lcm::LogEvent* e = log.readNextEvent()) {
    if (e->channel == channel::kDevice && !core_.done()) {
      device_sample_t s;
      if (decode_and_validate(e->data, static_cast<size_t>(e->datalen), s)) {
        ++bad;
        continue;
      }
      on_device(nullptr, s, s.trace.utime_acquire ? s.trace.utime_acquire : e->timestamp);
    }
  }
  if (bad) say(std::to_string(bad) + " TETHER_DEVICE events did not decode or validate (skipped)");
  if (!core_.done()) {
    say("the log ends before the rehearsal does: " + core_.current_prompt());
    return 1;
  }
  return record_ ? 0 : 1;
}

}  // namespace tether

// The calibration rehearsal end to end, in lockstep with the simulated rig: device-sim plays a
// person following the prompts (standing 4 degrees and a few centimetres off the mount drawing),
// tether-calibrate's node fits, repeats after RECENTER and after a device-sim restart, writes the
// record and publishes it; the mapper adopts it and the step test runs. Then the record, loaded
// by a fresh mapper from the file, passes the known-axis test against the truth, and the nominal
// mount does not. A mistaken device writes no record and nothing moves.
#include <gtest/gtest.h>

#include <filesystem>

#include "common/calibration_record.hpp"
#include "common/channels.hpp"
#include "common/log_writer.hpp"
#include "sim/operator/scripted_operator.hpp"
#include "tools/calibrate/calibrate_node.hpp"
#include "session/lockstep_session.hpp"

namespace tether {
namespace {

const char* kRig = R"(
[device_sim]
source = "rehearsal"
scene_calibration = false
[device_sim.rehearsal]
convention = "%CONVENTION%"
runs = %RUNS%
[operator]
stance_yaw_deg = 4.0
stance_offset_m = [0.03, -0.02, 0.01]
[calibration]
repeats = [%REPEATS%]
[authority]
required_services = ["servo", "follower-sim"]
%MAPPER%
)";

std::string rig(const std::string& convention, int runs, const std::string& repeats, const std::string& mapper = "") {
  std::string s = kRig;
  auto put = [&](const std::string& k, const std::string& v) { s.replace(s.find(k), k.size(), v); };
  put("%CONVENTION%", convention);
  put("%RUNS%", std::to_string(runs));
  put("%REPEATS%", repeats);
  put("%MAPPER%", mapper);
  return s;
}

std::string temp_dir(const std::string& name) {
  const auto d = std::filesystem::temp_directory_path() / ("tether-test-cal-" + name + "-" + std::to_string(::getpid()));
  std::filesystem::remove_all(d);
  std::filesystem::create_directories(d);
  return d.string();
}

// Records every TETHER_DEVICE and TETHER_CALIBRATION event, and the highest authority state.
struct Tap final : Node {
  explicit Tap(const std::string& path) : log(path) {}
  std::string service_name() const override { return "tap"; }
  void setup(NodeContext& ctx) override {
    ctx.subscribe<device_sample_t>(
        channel::kDevice, [this](const device_sample_t& s, const ReceiveInfo& i) { log.write(channel::kDevice, s, i.now_us); });
    ctx.subscribe<calibration_t>(channel::kCalibration, [this](const calibration_t& c, const ReceiveInfo& i) {
      log.write(channel::kCalibration, c, i.now_us);
    });
    ctx.subscribe<authority_t>(
        channel::kAuthority, [this](const authority_t& a, const ReceiveInfo&) { max_state = std::max<int>(max_state, a.state); });
  }
  TypedLogWriter log;
  int max_state = +authority_t::STATE_REVOKED;
};

struct Outcome {
  int exit_code = -1;
  std::optional<CalibrationResult> fit;
  std::optional<CalibrationRecord> record;
  std::optional<StepTestResult> step;
  Eigen::Isometry3d truth;
  int max_authority_state = 0;
  std::vector<std::string> lines;
};

Outcome run_rig(const std::string& config_text, const std::string& dir, bool verify = false, const std::string& tap_path = "") {
  Config cfg = Config::from_string(config_text, dir + "/rig.toml");
  SessionOptions so = SessionOptions::from(cfg, dir, "arm7");
  CalibrateOptions co = CalibrateOptions::from(cfg);
  co.record_path = dir + "/record.json";
  co.report_dir = dir + "/report";
  co.verify_only = verify;
  Outcome out;
  out.truth = so.device.op.base_from_device;
  CalibrateNode node(co, [&out](const std::string& l) { out.lines.push_back(l); });
  std::unique_ptr<Tap> tap = tap_path.empty() ? nullptr : std::make_unique<Tap>(tap_path);
  std::vector<Node*> extra{&node};
  if (tap) extra.push_back(tap.get());
  LockstepSession session(so, extra);
  auto& ls = session.lockstep();
  bool restarted = false;
  const Micros end = ls.now_us() + from_seconds(300);
  while (ls.run_for(100'000) && ls.now_us() < end)
    if (!restarted && node.rehearsal().waiting_for() == RehearsalCore::Waiting::kRestart) {
      session.restart_service("device-sim");
      restarted = true;
    }
  out.exit_code = ls.stopped_by() ? ls.stopped_by()->exit_code() : -1;
  out.fit = node.fit();
  out.record = node.record();
  out.step = node.step_test();
  if (tap) out.max_authority_state = tap->max_state;
  return out;
}

double truth_angle_deg(const StepTestStep& s, const Eigen::Isometry3d& truth) {
  const Eigen::Vector3d e = truth.linear() * s.device_m;
  return std::acos(std::clamp(e.normalized().dot(s.target_m.normalized()), -1.0, 1.0)) * 180 / M_PI;
}

std::string dump(const Outcome& o) {
  std::string s;
  for (size_t i = o.lines.size() > 40 ? o.lines.size() - 40 : 0; i < o.lines.size(); ++i) s += o.lines[i] + "\n";
  return s;
}

TEST(CalibrateLockstep, TheRehearsalWritesARecordTheMapperUsesAndTheKnownAxisTestPasses) {
  const std::string dir = temp_dir("e2e");
  const Outcome o = run_rig(rig("correct", 2, "\"initial\", \"recenter\", \"restart\""), dir, false, dir + "/rehearsal.lcmlog");
  ASSERT_EQ(o.exit_code, 0) << dump(o);
  ASSERT_TRUE(o.fit && o.fit->ok);
  ASSERT_EQ(o.fit->repeats.size(), 2u);  // recenter and restart, each against the first run
  // The record on disk: the truth (not the drawing) within 1 mm / 0.1 deg, and its provenance.
  const CalibrationRecord r = CalibrationRecord::load(dir + "/record.json");
  EXPECT_EQ(r.epoch, 1);
  EXPECT_EQ(r.method, "rehearsal");
  EXPECT_EQ(r.device_id, "scripted_vr_right");
  EXPECT_EQ(r.mount_revision, "scripted-stance-A");
  EXPECT_FALSE(r.software_version.empty());
  EXPECT_EQ(r.evidence["repeats"].size(), 2u);
  EXPECT_LT((r.base_from_device.translation() - o.truth.translation()).norm(), 0.001);
  EXPECT_LT(Eigen::AngleAxisd(r.base_from_device.linear() * o.truth.linear().transpose()).angle() * 180 / M_PI, 0.1);
  // The mapper adopted it (the targets carry epoch 1) and every step went along the truth.
  ASSERT_TRUE(o.step.has_value()) << dump(o);
  EXPECT_TRUE(o.step->known_axis_ok) << o.step->to_text();
  EXPECT_EQ(o.step->epoch_seen, 1);
  ASSERT_EQ(o.step->steps.size(), 6u) << o.step->to_text();
  for (const auto& s : o.step->steps) {
    EXPECT_LT(truth_angle_deg(s, o.truth), 1.0) << s.axis;
    EXPECT_GT(s.state_90_ms, 0) << s.axis << ": the follower never got 90 % of the way";
  }
  EXPECT_TRUE(o.step->latency.contains("stages"));
  EXPECT_TRUE(std::filesystem::exists(dir + "/report/report.json"));

  // The same rehearsal from its recorded log: the same transform (the same samples, the same code).
  Config log_cfg = Config::from_string(rig("correct", 2, "\"initial\", \"recenter\", \"restart\""), dir + "/rig.toml");
  CalibrateOptions co = CalibrateOptions::from(log_cfg);
  co.record_path = dir + "/from_log.json";
  co.step_test = false;
  std::vector<std::string> lines;
  CalibrateNode offline(co, [&lines](const std::string& l) { lines.push_back(l); });
  // A device restart in a log is the seq starting again, as it is live.
  ASSERT_EQ(offline.run_from_log(dir + "/rehearsal.lcmlog"), 0) << (lines.empty() ? "" : lines.back());
  const CalibrationRecord again = CalibrationRecord::load(dir + "/from_log.json");
  EXPECT_EQ(again.epoch, 2);  // the log holds epoch 1 on TETHER_CALIBRATION
  EXPECT_LT((again.base_from_device.translation() - r.base_from_device.translation()).norm(), 1e-6);

  // A fresh rig whose mapper loads the record file: the known-axis test against the truth.
  const std::string with_record = "[mapper]\ncalibration.record = \"" + dir + "/record.json\"\n";
  const Outcome v = run_rig(rig("correct", 0, "\"initial\"", with_record), dir, true);
  ASSERT_TRUE(v.step.has_value()) << dump(v);
  ASSERT_EQ(v.step->steps.size(), 6u) << v.step->to_text();
  for (const auto& s : v.step->steps) EXPECT_LT(truth_angle_deg(s, v.truth), 1.0) << s.axis;

  // The nominal mount as a record (what a rig without calibration would use): 4 degrees off.
  CalibrationRecord nominal = r;
  nominal.method = "rehearsal";  // so the simulated operator starts its step test
  nominal.base_from_device = OperatorConfig::default_base_from_device();
  nominal.save(dir + "/nominal.json");
  const Outcome n =
      run_rig(rig("correct", 0, "\"initial\"", "[mapper]\ncalibration.record = \"" + dir + "/nominal.json\"\n"), dir, true);
  ASSERT_TRUE(n.step.has_value()) << dump(n);
  double worst = 0;
  for (const auto& s : n.step->steps) worst = std::max(worst, truth_angle_deg(s, n.truth));
  EXPECT_GT(worst, 3.0) << "the nominal mount should miss the truth by about 4 degrees";
  std::filesystem::remove_all(dir);
}

TEST(CalibrateLockstep, AMistakenDeviceWritesNoRecordAndNothingMoves) {
  const std::string dir = temp_dir("mistake");
  const Outcome o = run_rig(rig("sign_flip", 1, "\"initial\""), dir, false, dir + "/tap.lcmlog");
  EXPECT_EQ(o.exit_code, 1);
  ASSERT_TRUE(o.fit.has_value());
  ASSERT_FALSE(o.fit->mistakes.empty());
  EXPECT_EQ(o.fit->mistakes[0].code, "sign_flip");
  EXPECT_FALSE(o.record.has_value());
  EXPECT_FALSE(std::filesystem::exists(dir + "/record.json"));
  EXPECT_EQ(o.max_authority_state, +authority_t::STATE_REVOKED) << "authority must never have left REVOKED";
  std::filesystem::remove_all(dir);
}

// A WebXR headset's frame (tether-device-webxr publishes local-floor: y up, -z forward): the
// rehearsal finds the stance the same way, the record names the headset's controller, and the
// classic WebXR mistake (a page that writes x, y, z, w where w, x, y, z is read) is named.
std::string webxr_rig(const std::string& convention) {
  std::string s = rig(convention, 2, "\"initial\", \"recenter\"");
  s.insert(s.find("[operator]\n") + 11, "device_frame = \"webxr\"\n");
  s.insert(s.find("[calibration]\n") + 14, "nominal.orientation_wxyz = [0.5, 0.5, -0.5, -0.5]\n");
  return s;
}

TEST(CalibrateLockstep, AWebxrLocalFloorFrameIsRehearsedAndItsMistakeNamed) {
  const std::string dir = temp_dir("webxr");
  const Outcome o = run_rig(webxr_rig("correct"), dir);
  ASSERT_EQ(o.exit_code, 0) << dump(o);
  // The truth is y up: WebXR's up is the base's +z, its forward (-z) about the base's +x (4 deg yawed).
  EXPECT_GT((o.truth.linear() * Eigen::Vector3d::UnitY()).z(), 0.999);
  EXPECT_GT((o.truth.linear() * -Eigen::Vector3d::UnitZ()).x(), 0.99);
  const CalibrationRecord r = CalibrationRecord::load(dir + "/record.json");
  EXPECT_EQ(r.device_id, "webxr_right");
  EXPECT_LT((r.base_from_device.translation() - o.truth.translation()).norm(), 0.001);
  EXPECT_LT(Eigen::AngleAxisd(r.base_from_device.linear() * o.truth.linear().transpose()).angle() * 180 / M_PI, 0.1);
  ASSERT_TRUE(o.step.has_value()) << dump(o);
  EXPECT_TRUE(o.step->known_axis_ok) << o.step->to_text();
  for (const auto& s : o.step->steps) EXPECT_LT(truth_angle_deg(s, o.truth), 1.0) << s.axis;

  const Outcome m = run_rig(webxr_rig("xyzw_as_wxyz"), dir);
  EXPECT_EQ(m.exit_code, 1);
  ASSERT_TRUE(m.fit.has_value() && !m.fit->mistakes.empty()) << dump(m);
  EXPECT_EQ(m.fit->mistakes[0].code, "xyzw_as_wxyz");
  std::filesystem::remove_all(dir);
}

}  // namespace
}  // namespace tether

// The calibration fit on synthetic devices: a simulated person does the rehearsal (the real
// plan, the real capture core) with a device that commits one classic convention mistake; each
// must be caught and named, and a correct device must give the truth within 1 mm / 0.1 deg.
#include <gtest/gtest.h>

#include <cmath>

#include "common/frames.hpp"
#include "sim/operator/device_conventions.hpp"
#include "sim/operator/rehearsal_operator.hpp"
#include "sim/operator/scripted_operator.hpp"
#include "tools/calibrate/calibration_fit.hpp"
#include "tools/calibrate/rehearsal.hpp"

namespace tether {
namespace {

// Where the simulated person really stands: the scripted stance turned 4 degrees and moved
// 3 cm, so a fit that returned the nominal mount would fail the accuracy checks.
Eigen::Isometry3d truth() {
  Eigen::Isometry3d T = OperatorConfig::default_base_from_device();
  T.linear() = Eigen::AngleAxisd(4 * M_PI / 180, Eigen::Vector3d(0.2, 0.1, 1).normalized()).toRotationMatrix() * T.linear();
  T.translation() += Eigen::Vector3d(0.03, -0.02, 0.01);
  return T;
}

RehearsalPlan plan() {
  RehearsalPlan p = RehearsalPlan::standard(0.10, 30 * M_PI / 180);
  p.nominal_base_R_device = OperatorConfig::default_base_from_device().linear();
  p.mark_in_base = Eigen::Vector3d(0.45, 0.0, 0.25);
  p.mount_revision = "test-A";
  return p;
}

struct Rehearsal {
  RehearsalCore core;
  std::vector<std::string> lines;
  RehearsalOperator op;
};

// Runs one simulated rehearsal at 90 Hz until the core has every capture (or 200 s passed).
std::unique_ptr<Rehearsal> rehearse(const std::string& convention, uint64_t seed = 7,
                                    std::vector<std::string> repeats = {"initial"}, RehearsalOptions options = {}) {
  RehearsalOperatorConfig oc;
  oc.base_from_device = truth();
  oc.plan = plan();
  oc.convention = convention;
  oc.runs = static_cast<int>(repeats.size());
  oc.seed = seed;
  options.repeats = repeats;
  auto r = std::unique_ptr<Rehearsal>(new Rehearsal{RehearsalCore(plan(), options), {}, RehearsalOperator(oc, 0)});
  const Micros dt = 1'000'000 / 90;
  for (Micros t = 0; t < 200'000'000 && !r->core.done(); t += dt)
    for (auto& l : r->core.on_sample(r->op.sample(t), t)) r->lines.push_back(l);
  return r;
}

std::vector<std::string> codes(const CalibrationResult& r) {
  std::vector<std::string> c;
  for (const auto& m : r.mistakes) c.push_back(m.code);
  return c;
}

TEST(CalibrationFit, CorrectDeviceGivesTheTruthWithin1mmAnd0p1Degree) {
  for (uint64_t seed : {1, 2, 3}) {
    auto r = rehearse("correct", seed);
    ASSERT_TRUE(r->core.done()) << "the rehearsal did not finish";
    EXPECT_EQ(r->core.refused_captures(), 0);
    const CalibrationResult fit = fit_rehearsal(r->core);
    ASSERT_TRUE(fit.ok) << fit.to_text();
    const double t_err = (fit.base_from_device.translation() - truth().translation()).norm();
    const double r_err = Eigen::AngleAxisd(fit.base_from_device.linear() * truth().linear().transpose()).angle() * 180 / M_PI;
    EXPECT_LT(t_err, 0.001) << "seed " << seed;
    EXPECT_LT(r_err, 0.1) << "seed " << seed;
    // And it is not the nominal mount: the fit moved 4 degrees off it.
    EXPECT_NEAR(fit.runs[0].from_nominal_deg, 4.0, 0.1);
    EXPECT_LT(fit.residual_max_m, 0.001);
  }
}

TEST(CalibrationFit, EveryClassicMistakeIsCaughtAndNamed) {
  const std::vector<std::pair<std::string, std::string>> cases = {
      {"swapped_axes", "swapped_axes"}, {"sign_flip", "sign_flip"},
      {"left_handed", "left_handed"},   {"degrees_as_radians", "degrees_as_radians"},
      {"xyzw_as_wxyz", "xyzw_as_wxyz"}, {"centimetres_as_metres", "centimetres_as_metres"},
      {"tool_offset", "tool_offset"}};
  for (const auto& [convention, code] : cases) {
    auto r = rehearse(convention);
    ASSERT_TRUE(r->core.done()) << convention << ": the rehearsal did not finish";
    const CalibrationResult fit = fit_rehearsal(r->core);
    EXPECT_FALSE(fit.ok) << convention;
    const auto c = codes(fit);
    ASSERT_FALSE(c.empty()) << convention;
    EXPECT_EQ(c.front(), code) << convention << ":\n" << fit.to_text();
    EXPECT_EQ(c.size(), 1u) << convention << " should be named once, alone:\n" << fit.to_text();
  }
}

TEST(CalibrationFit, MistakeTextsSayWhatWasMeasured) {
  auto swapped = fit_rehearsal(rehearse("swapped_axes")->core);
  ASSERT_FALSE(swapped.mistakes.empty());
  EXPECT_NE(swapped.mistakes[0].text.find("x reads as +y"), std::string::npos) << swapped.mistakes[0].text;
  EXPECT_NE(swapped.mistakes[0].text.find("left-handed"), std::string::npos) << swapped.mistakes[0].text;
  auto tool = fit_rehearsal(rehearse("tool_offset")->core);
  ASSERT_FALSE(tool.mistakes.empty());
  // The pivot estimate finds the driver's offset (0.08, 0, -0.03).
  EXPECT_NE(tool.mistakes[0].text.find("(0.080, 0.000, -0.030)"), std::string::npos) << tool.mistakes[0].text;
  auto cm = fit_rehearsal(rehearse("centimetres_as_metres")->core);
  ASSERT_FALSE(cm.mistakes.empty());
  EXPECT_NE(cm.mistakes[0].text.find("100 x"), std::string::npos) << cm.mistakes[0].text;
}

TEST(CalibrationFit, TheMapperReadingDecidesWhatIsAMistake) {
  // A left-handed device read as left-handed (mapper.handedness = "left") is no mistake, and
  // the fit then matches the truth as the mapper will apply it.
  RehearsalOptions o;
  o.left_handed = true;
  auto r = rehearse("left_handed", 7, {"initial"}, o);
  const CalibrationResult fit = fit_rehearsal(r->core);
  ASSERT_TRUE(fit.ok) << fit.to_text();
  EXPECT_LT((fit.base_from_device.translation() - truth().translation()).norm(), 0.001);
  // An xyzw device read as xyzw likewise.
  RehearsalOptions q;
  q.xyzw = true;
  EXPECT_TRUE(fit_rehearsal(rehearse("xyzw_as_wxyz", 7, {"initial"}, q)->core).ok);
}

TEST(CalibrationFit, RepeatsAfterRecenterAreComparedAndAShiftingFrameIsRefused) {
  {
    auto r = rehearse("correct", 5, {"initial", "recenter"});
    ASSERT_TRUE(r->core.done());
    const auto fit = fit_rehearsal(r->core);
    ASSERT_TRUE(fit.ok) << fit.to_text();
    ASSERT_EQ(fit.repeats.size(), 1u);
    EXPECT_LT(fit.repeats[0]["at_mark_m"].get<double>(), 0.0005);
  }
  // A runtime that re-origins its tracking frame on RECENTER (5 degrees, 4 cm).
  RehearsalOperatorConfig oc;
  oc.base_from_device = truth();
  oc.plan = plan();
  oc.runs = 2;
  oc.recenter_yaw_rad = 5 * M_PI / 180;
  oc.recenter_shift_m = 0.04;
  RehearsalOptions o;
  o.repeats = {"initial", "recenter"};
  RehearsalCore core(plan(), o);
  RehearsalOperator op(oc, 0);
  for (Micros t = 0; t < 200'000'000 && !core.done(); t += 1'000'000 / 90) core.on_sample(op.sample(t), t);
  ASSERT_TRUE(core.done());
  const auto fit = fit_rehearsal(core);
  EXPECT_FALSE(fit.ok);
  ASSERT_FALSE(fit.mistakes.empty());
  EXPECT_EQ(fit.mistakes[0].code, "unstable_after_recenter") << fit.to_text();
}

TEST(CalibrationFit, AMovingCaptureIsRefusedAndTheStepRepeated) {
  RehearsalCore core(plan(), RehearsalOptions{});
  device_sample_t s{};
  s.pose_valid = true;
  s.pose.orientation[0] = 1;
  // 0.5 s sweeping 1 cm/s... 5 mm: more than the 2 mm a capture may move.
  for (int i = 0; i < 45; ++i) {
    s.seq = i;
    s.pose.position[0] = 0.01 * i / 45.0;
    core.on_sample(s, i * 11'111);
  }
  s.trigger = 1;
  const auto lines = core.on_sample(s, 46 * 11'111);
  ASSERT_FALSE(lines.empty());
  EXPECT_NE(lines[0].find("capture refused"), std::string::npos) << lines[0];
  EXPECT_EQ(core.refused_captures(), 1);
  EXPECT_TRUE(core.runs()[0].captures.empty());
}

TEST(CalibrationFit, PromptsNameTheBaseDirectionBeforeTheMeasurement) {
  auto r = rehearse("correct");
  // Device +x is base +Y for the scripted stance (nominal mount: yaw +90 degrees).
  bool prompt = false, measured = false;
  for (const auto& l : r->lines) {
    if (l.find("translate +x 0.10 m: move the device 0.10 m toward base +Y (left)") != std::string::npos) prompt = true;
    if (prompt && l.find("measured: device +x 0.100 m -> by the mount: base +Y (left) (as expected)") != std::string::npos)
      measured = true;
  }
  EXPECT_TRUE(prompt);
  EXPECT_TRUE(measured);
  // A sign-flipped device is shown as not what the prompt said, at the step itself.
  auto f = rehearse("sign_flip");
  bool flagged = false;
  for (const auto& l : f->lines)
    if (l.find("device -x 0.100 m") != std::string::npos && l.find("NOT as expected") != std::string::npos) flagged = true;
  EXPECT_TRUE(flagged);
}

}  // namespace
}  // namespace tether

#include "tools/calibrate/rehearsal_plan.hpp"

#include <cmath>
#include <cstdio>

#include "common/frames.hpp"

namespace tether {
namespace {

const char* kAxis[] = {"x", "y", "z"};

std::string dominant(const Eigen::Vector3d& v, bool upper) {
  int i = 0;
  v.cwiseAbs().maxCoeff(&i);
  std::string s = v[i] >= 0 ? "+" : "-";
  s += upper ? static_cast<char>('X' + i) : static_cast<char>('x' + i);
  return s;
}

}  // namespace

RehearsalPlan RehearsalPlan::standard(double translation_m, double rotation_rad) {
  RehearsalPlan p;
  p.translation_m = translation_m;
  p.rotation_rad = rotation_rad;
  p.steps.push_back({RehearsalStep::Kind::kNeutral, 0, 0, "neutral"});
  char buf[64];
  for (auto kind : {RehearsalStep::Kind::kTranslate, RehearsalStep::Kind::kRotate})
    for (int axis = 0; axis < 3; ++axis)
      for (int sign : {+1, -1}) {
        const bool t = kind == RehearsalStep::Kind::kTranslate;
        if (t)
          std::snprintf(buf, sizeof buf, "translate %c%s %.2f m", sign > 0 ? '+' : '-', kAxis[axis], translation_m);
        else
          std::snprintf(buf, sizeof buf, "rotate %c%s %.0f deg", sign > 0 ? '+' : '-', kAxis[axis], rotation_rad * 180 / M_PI);
        p.steps.push_back({kind, axis, sign * (t ? translation_m : rotation_rad), buf});
        p.steps.push_back({RehearsalStep::Kind::kNeutral, 0, 0, "neutral"});
      }
  return p;
}

RehearsalPlan RehearsalPlan::from(Config& cfg) {
  const RehearsalPlan d;
  RehearsalPlan p =
      standard(cfg.get_double({"calibration.translation_m", "m", "the steps"}, d.translation_m, 0.02, 0.5),
               cfg.get_double({"calibration.rotation_deg", "deg", "the steps"}, d.rotation_rad * 180 / M_PI, 5, 90) * M_PI / 180);
  const auto m = cfg.get_doubles({"calibration.mark_m", "m", "the calibration mark (base frame)"},
                                 {d.mark_in_base.x(), d.mark_in_base.y(), d.mark_in_base.z()}, 3);
  p.mark_in_base = Eigen::Vector3d(m[0], m[1], m[2]);
  const Eigen::Quaterniond nq(Eigen::AngleAxisd(M_PI / 2, Eigen::Vector3d::UnitZ()));
  const auto q =
      cfg.get_doubles({"calibration.nominal.orientation_wxyz", "",
                       "the nominal mount: device axes in the base (prompts and mistake names only; the fit measures)"},
                      {nq.w(), nq.x(), nq.y(), nq.z()}, 4);
  if (auto bad = check_quaternion_wxyz(q.data(), "calibration.nominal.orientation_wxyz"))
    throw ConfigError(cfg.source() + ": " + bad->text);
  p.nominal_base_R_device = quaternion_from_wxyz(q.data()).toRotationMatrix();
  p.mount_revision = cfg.get_string(
      {"calibration.mount_revision", "", "the rig drawing the nominal mount comes from (in the record)"}, "scripted-stance-A");
  return p;
}

Eigen::Vector3d RehearsalPlan::expected_base_motion(const RehearsalStep& s) const {
  if (s.kind == RehearsalStep::Kind::kNeutral) return Eigen::Vector3d::Zero();
  return nominal_base_R_device.col(s.axis) * s.amount;
}

Eigen::Vector3d RehearsalPlan::reference_in_base(const RehearsalStep& s) const {
  return s.kind == RehearsalStep::Kind::kTranslate ? Eigen::Vector3d(mark_in_base + expected_base_motion(s)) : mark_in_base;
}

std::string RehearsalPlan::prompt(const RehearsalStep& s) const {
  char buf[200];
  const Eigen::Vector3d m = expected_base_motion(s);
  switch (s.kind) {
    case RehearsalStep::Kind::kNeutral:
      return "neutral: grip point on the mark, device axes as mounted; hold still, pull the trigger";
    case RehearsalStep::Kind::kTranslate:
      std::snprintf(buf, sizeof buf, "%s: move the device %.2f m toward base %s; hold, trigger", s.name.c_str(),
                    std::abs(s.amount), base_direction_words(m).c_str());
      return buf;
    case RehearsalStep::Kind::kRotate:
      std::snprintf(buf, sizeof buf, "%s: turn the device %.0f deg about base %s (right hand), grip on the mark; hold, trigger",
                    s.name.c_str(), std::abs(s.amount) * 180 / M_PI, base_direction_words(m).c_str());
      return buf;
  }
  return s.name;
}

std::string base_direction_words(const Eigen::Vector3d& v) {
  if (v.norm() < 1e-12) return "(none)";
  static const char* names[3][2] = {{"forward", "back"}, {"left", "right"}, {"up", "down"}};
  int i = 0;
  v.cwiseAbs().maxCoeff(&i);
  std::string s = dominant(v, true) + " (" + names[i][v[i] >= 0 ? 0 : 1] + ")";
  const double off_deg = std::acos(std::min(1.0, std::abs(v[i]) / v.norm())) * 180 / M_PI;
  if (off_deg > 5) {
    char buf[32];
    std::snprintf(buf, sizeof buf, " %.0f deg off it", off_deg);
    s += buf;
  }
  return s;
}

std::string device_axis_words(const Eigen::Vector3d& v) {
  return v.norm() < 1e-12 ? "(none)" : dominant(v, false);
}

}  // namespace tether

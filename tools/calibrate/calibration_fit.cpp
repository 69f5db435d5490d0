#include "tools/calibrate/calibration_fit.hpp"

#include <Eigen/Geometry>
#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <sstream>

#include "common/frames.hpp"

namespace tether {
namespace {

constexpr double kDeg = M_PI / 180;
const char* kAxisName[] = {"x", "y", "z"};

Eigen::Vector3d rotation_vector(const Eigen::Matrix3d& R) {
  const Eigen::AngleAxisd aa(R);
  return aa.axis() * aa.angle();
}

// One capture against the run's previous neutral, as read with the given conventions.
struct Relative {
  const RehearsalStep* step;
  size_t capture;         // index into run.captures
  Eigen::Vector3d dp, w;  // [m], rotation vector [rad]
};

std::vector<Relative> relatives(const RehearsalPlan& plan, const RehearsalRun& run, bool xyzw, bool left) {
  std::vector<Relative> out;
  const Capture* neutral = nullptr;
  for (size_t i = 0; i < run.captures.size(); ++i) {
    const Capture& c = run.captures[i];
    const RehearsalStep& s = plan.steps[c.step];
    if (s.kind == RehearsalStep::Kind::kNeutral) {
      neutral = &c;
      continue;
    }
    if (!neutral) continue;
    const Eigen::Isometry3d T = device_pose_as_read(c.raw_mean, xyzw, left),
                            N = device_pose_as_read(neutral->raw_mean, xyzw, left);
    out.push_back({&s, i, T.translation() - N.translation(), rotation_vector(T.linear() * N.linear().transpose())});
  }
  return out;
}

// Per device axis: (+step - -step) / 2, i.e. the measured direction of that axis's steps.
std::array<Eigen::Vector3d, 3> per_axis(const std::vector<Relative>& rel, RehearsalStep::Kind kind) {
  std::array<Eigen::Vector3d, 3> v{Eigen::Vector3d::Zero(), Eigen::Vector3d::Zero(), Eigen::Vector3d::Zero()};
  for (const auto& r : rel)
    if (r.step->kind == kind)
      v[r.step->axis] += (kind == RehearsalStep::Kind::kTranslate ? r.dp : r.w) * (r.step->amount > 0 ? 0.5 : -0.5);
  return v;
}

// The signed permutation that maps the expected device axes onto the measured ones: column a
// is +-e_b for the axis b the steps along a actually moved. ok = every axis inside the cone and
// a true permutation.
struct AxisMap {
  Eigen::Matrix3i P = Eigen::Matrix3i::Zero();
  bool ok = true;
  int worst_axis = 0;
  double worst_deg = 0;
};

AxisMap axis_map(const std::array<Eigen::Vector3d, 3>& v, double cone_deg) {
  AxisMap m;
  for (int a = 0; a < 3; ++a) {
    if (v[a].norm() < 1e-9) {
      m.ok = false;
      continue;
    }
    const Eigen::Vector3d u = v[a].normalized();
    int b = 0;
    u.cwiseAbs().maxCoeff(&b);
    m.P(b, a) = u[b] > 0 ? 1 : -1;
    const double off = std::acos(std::min(1.0, std::abs(u[b]))) / kDeg;
    if (off > m.worst_deg) {
      m.worst_deg = off;
      m.worst_axis = a;
    }
  }
  if (m.worst_deg > cone_deg) m.ok = false;
  for (int b = 0; b < 3; ++b)
    if (m.P.row(b).cwiseAbs().sum() != 1) m.ok = false;
  return m;
}

int det(const Eigen::Matrix3i& P) {
  return static_cast<int>(std::lround(P.cast<double>().determinant()));
}

// "x reads as +y, y reads as +x" for the columns that are not the identity.
std::string mapping_words(const Eigen::Matrix3i& P) {
  std::string s;
  for (int a = 0; a < 3; ++a) {
    int b = 0;
    P.col(a).cwiseAbs().maxCoeff(&b);
    if (b == a && P(b, a) == 1) continue;
    if (!s.empty()) s += ", ";
    s += std::string(kAxisName[a]) + " reads as " + (P(b, a) > 0 ? "+" : "-") + kAxisName[b];
  }
  return s;
}

bool swaps(const Eigen::Matrix3i& P) {
  return P.cwiseAbs() != Eigen::Matrix3i::Identity();
}

// Names what the two axis maps say, or nothing when both are the identity.
void name_axis_mistakes(const AxisMap& t, const AxisMap* r, const std::string& mount, std::vector<CalibrationMistake>& out) {
  const Eigen::Matrix3i I = Eigen::Matrix3i::Identity();
  if (t.P == I && (!r || r->P == I)) return;
  if (!r) {  // rotations unusable (another mistake): judge positions alone
    out.push_back({swaps(t.P) ? "swapped_axes" : "sign_flip",
                   "positions: " + mapping_words(t.P) + " (against mount revision " + mount + ")"});
    return;
  }
  const int d = det(t.P);
  if (r->P == d * t.P) {  // one consistent frame, other than the mount's
    if (swaps(t.P))
      out.push_back({"swapped_axes", "device axes swapped: " + mapping_words(t.P) + ", positions and rotations alike" +
                                         (d < 0 ? " (so the frame reads as left-handed)"
                                                : " (a 90-degree turn from mount revision " + mount + ")")});
    else if (d < 0)
      out.push_back(
          {"left_handed",
           "left-handed device frame (determinant -1): " + mapping_words(t.P) +
               " in positions and rotations alike; set mapper.handedness = \"left\" if the device is left-handed by design"});
    else
      out.push_back({"sign_flip", "sign flips: " + mapping_words(t.P) +
                                      ", positions and rotations alike (a 180-degree turn from mount revision " + mount + ")"});
    return;
  }
  if (r->P == I)
    out.push_back(
        {swaps(t.P) ? "swapped_axes" : "sign_flip",
         "position axes: " + mapping_words(t.P) + " while rotations are as expected (a driver bug in the position stream)"});
  else if (t.P == I)
    out.push_back(
        {swaps(r->P) ? "swapped_axes" : "sign_flip",
         "rotation axes: " + mapping_words(r->P) + " while positions are as expected (a driver bug in the orientation stream)"});
  else
    out.push_back({"axes_inconsistent", "positions map " + mapping_words(t.P) + " but rotations map " + mapping_words(r->P)});
}

bool angles_ok(const std::vector<Relative>& rel, double tol_deg) {
  for (const auto& r : rel)
    if (r.step->kind == RehearsalStep::Kind::kRotate && std::abs(r.w.norm() - std::abs(r.step->amount)) > tol_deg * kDeg)
      return false;
  return true;
}

// The device stored degrees as radians: each rotation step turns by the prompt's angle x 57.3
// radians (wrapped to [0, pi]) about some axis.
bool looks_like_degrees_as_radians(const std::vector<Relative>& rel, double tol_deg) {
  int n = 0;
  for (const auto& r : rel) {
    if (r.step->kind != RehearsalStep::Kind::kRotate) continue;
    ++n;
    const double hyp = std::abs(std::remainder(std::abs(r.step->amount) / kDeg, 2 * M_PI));
    if (std::abs(r.w.norm() - hyp) > tol_deg * kDeg) return false;
  }
  return n > 0;
}

double median(std::vector<double> v) {
  if (v.empty()) return 0;
  std::nth_element(v.begin(), v.begin() + v.size() / 2, v.end());
  return v[v.size() / 2];
}

std::string fmt(const char* f, double a, double b = 0, double c = 0) {
  char buf[256];
  std::snprintf(buf, sizeof buf, f, a, b, c);
  return buf;
}

void umeyama_fit(const Eigen::Matrix3Xd& src, const Eigen::Matrix3Xd& dst, Eigen::Isometry3d& T) {
  const Eigen::Matrix4d M = Eigen::umeyama(src, dst, false);
  T = Eigen::Isometry3d(M);
}

}  // namespace

RunFit fit_run(const RehearsalPlan& plan, const RehearsalRun& run, bool xyzw, bool left, const FitTolerances& tol) {
  RunFit f;
  f.run = run.name;
  for (const auto& c : run.captures) f.samples += c.samples;
  const auto rel = relatives(plan, run, xyzw, left);
  if (!run.complete || rel.empty()) {
    f.mistakes.push_back({"incomplete", "run " + run.name + " has " + std::to_string(run.captures.size()) + " of " +
                                            std::to_string(plan.steps.size()) + " captures"});
    return f;
  }
  // 1. Units: how long the translations measured against how long the prompt asked.
  std::vector<double> ratios;
  for (const auto& r : rel)
    if (r.step->kind == RehearsalStep::Kind::kTranslate) ratios.push_back(r.dp.norm() / std::abs(r.step->amount));
  const double scale = median(ratios);
  bool scale_ok = std::abs(scale - 1) <= tol.scale_tolerance;
  if (!scale_ok) {
    const std::string m = fmt("translations measure %.3g x the prompted length", scale);
    if (std::abs(scale / 100 - 1) < 0.2)
      f.mistakes.push_back({"centimetres_as_metres", m + ": the device reports centimetres, read as metres"});
    else if (std::abs(scale / 1000 - 1) < 0.2)
      f.mistakes.push_back({"millimetres_as_metres", m + ": the device reports millimetres, read as metres"});
    else if (std::abs(scale * 100 - 1) < 0.2)
      f.mistakes.push_back({"metres_as_centimetres", m + ": metres were scaled as if centimetres"});
    else
      f.mistakes.push_back({"translation_scale", m + ": a scale or unit mistake, or the operator moved short"});
  }
  // 2. Axes: which device axis each step really moved along / turned about.
  const AxisMap t = axis_map(per_axis(rel, RehearsalStep::Kind::kTranslate), tol.axis_cone_deg);
  // Rotations agree with the positions when every angle is the prompt's and the rotation axes
  // map the way a frame with those position axes would (axial vectors: det(P) P).
  auto rotations_agree = [&](const std::vector<Relative>& rr, AxisMap& m) {
    m = axis_map(per_axis(rr, RehearsalStep::Kind::kRotate), tol.axis_cone_deg);
    return angles_ok(rr, tol.rotation_error_max_deg) && m.ok && t.ok && m.P == det(t.P) * t.P;
  };
  AxisMap r, r_other;
  const bool rot_ok = rotations_agree(rel, r);
  // 3. Rotations that disagree: the quaternion order (angles survive it, axes do not), degrees
  // stored as radians, or plainly wrong angles. Axis mistakes are named separately below.
  bool rot_usable = angles_ok(rel, tol.rotation_error_max_deg) && r.ok;
  if (!rot_ok && rotations_agree(relatives(plan, run, !xyzw, left), r_other)) {
    f.mistakes.push_back(
        {xyzw ? "wxyz_as_xyzw" : "xyzw_as_wxyz",
         xyzw ? "rotations are right only when the quaternion is read w, x, y, z: the device writes wxyz, the reader takes xyzw"
              : "rotations are right only when the quaternion is read x, y, z, w: the device writes xyzw, the reader takes wxyz "
                "(set mapper.quaternion_order = \"xyzw\" or fix the driver)"});
    r = r_other;
  } else if (!angles_ok(rel, tol.rotation_error_max_deg)) {
    rot_usable = false;
    if (looks_like_degrees_as_radians(rel, tol.rotation_error_max_deg)) {
      f.mistakes.push_back(
          {"degrees_as_radians",
           fmt("each %.0f-degree turn reads as %.0f radians (wrapped): the device gives degrees, read as radians",
               plan.rotation_rad / kDeg, plan.rotation_rad / kDeg)});
    } else {
      double worst = 0;
      std::string name;
      for (const auto& x : rel)
        if (x.step->kind == RehearsalStep::Kind::kRotate && std::abs(x.w.norm() - std::abs(x.step->amount)) > worst) {
          worst = std::abs(x.w.norm() - std::abs(x.step->amount));
          name = x.step->name + fmt(" measured %.1f deg", x.w.norm() / kDeg);
        }
      f.mistakes.push_back({"rotation_angle", name + ": rotations do not match the prompts"});
    }
  }
  if (!t.ok)
    f.mistakes.push_back(
        {"mount_mismatch", std::string("translations along device ") + kAxisName[t.worst_axis] +
                               fmt(" moved %.0f deg away from every device axis: not mount revision ", t.worst_deg) +
                               plan.mount_revision + ", or not this device"});
  else
    name_axis_mistakes(t, rot_usable ? &r : nullptr, plan.mount_revision, f.mistakes);
  // 4. The tool frame: during a turn about the grip, the reported point must stay put.
  for (const auto& x : rel)
    if (x.step->kind == RehearsalStep::Kind::kRotate) {
      const double pivot_m = x.dp.norm();
      if (scale_ok && pivot_m > tol.pivot_max_m) {
        // Pivot calibration (least squares): p_i + R_i o = c for every capture at the mark.
        std::vector<const Capture*> at_mark;
        for (const auto& c : run.captures)
          if (plan.steps[c.step].kind != RehearsalStep::Kind::kTranslate) at_mark.push_back(&c);
        Eigen::MatrixXd A(3 * at_mark.size(), 6);
        Eigen::VectorXd b(3 * at_mark.size());
        for (size_t i = 0; i < at_mark.size(); ++i) {
          const Eigen::Isometry3d T = device_pose_as_read(at_mark[i]->raw_mean, xyzw, left);
          A.block<3, 3>(3 * i, 0) = T.linear();
          A.block<3, 3>(3 * i, 3) = -Eigen::Matrix3d::Identity();
          b.segment<3>(3 * i) = -T.translation();
        }
        const Eigen::VectorXd x6 = A.colPivHouseholderQr().solve(b);
        f.mistakes.push_back(
            {"tool_offset",
             fmt("the reported point moves %.0f mm while the device turns about its grip: ", pivot_m * 1e3) +
                 fmt("the device's point is (%.3f, %.3f, %.3f) m from the grip (device body frame); ", -x6[0], -x6[1], -x6[2]) +
                 "the tool frame only looks right in one pose"});
        break;
      }
    }
  if (!f.mistakes.empty()) return f;

  // 5. The fit: every capture's position against where the prompt put the grip in the base.
  f.device_points.resize(3, static_cast<Eigen::Index>(run.captures.size()));
  f.base_points.resize(3, static_cast<Eigen::Index>(run.captures.size()));
  for (size_t i = 0; i < run.captures.size(); ++i) {
    f.device_points.col(static_cast<Eigen::Index>(i)) = device_pose_as_read(run.captures[i].raw_mean, xyzw, left).translation();
    f.base_points.col(static_cast<Eigen::Index>(i)) = plan.reference_in_base(plan.steps[run.captures[i].step]);
  }
  umeyama_fit(f.device_points, f.base_points, f.base_from_device);
  f.fitted = true;
  double sum2 = 0;
  std::string worst_step;
  std::vector<double> residual(run.captures.size());
  for (size_t i = 0; i < run.captures.size(); ++i) {
    const Eigen::Index k = static_cast<Eigen::Index>(i);
    const double res = (f.base_from_device * Eigen::Vector3d(f.device_points.col(k)) - f.base_points.col(k)).norm();
    residual[i] = res;
    sum2 += res * res;
    if (res > f.residual_max_m) {
      f.residual_max_m = res;
      worst_step = plan.steps[run.captures[i].step].name;
    }
  }
  f.residual_rms_m = std::sqrt(sum2 / static_cast<double>(run.captures.size()));
  for (const auto& x : rel) {
    StepEvidence e;
    e.step = x.step->name;
    const bool rot = x.step->kind == RehearsalStep::Kind::kRotate;
    e.device_motion = rot ? x.w : x.dp;
    e.residual_m = residual[x.capture];
    if (rot) {
      e.pivot_motion_m = x.dp.norm();
      const Eigen::Vector3d axis_base = f.base_from_device.linear() * x.w.normalized();
      const Eigen::Vector3d expected = plan.expected_base_motion(*x.step).normalized();
      const double axis_err = std::acos(std::clamp(axis_base.dot(expected), -1.0, 1.0)) / kDeg;
      const double angle_err = std::abs(x.w.norm() - std::abs(x.step->amount)) / kDeg;
      e.rotation_error_deg = std::max(axis_err, angle_err);
      f.rotation_error_max_deg = std::max(f.rotation_error_max_deg, e.rotation_error_deg);
    }
    f.steps.push_back(e);
  }
  f.from_nominal_deg = Eigen::AngleAxisd(f.base_from_device.linear() * plan.nominal_base_R_device.transpose()).angle() / kDeg;
  if (f.residual_max_m > tol.residual_max_m)
    f.mistakes.push_back({"residual_too_large",
                          worst_step + fmt(" is %.1f mm from where the prompt put it after the fit ", f.residual_max_m * 1e3) +
                              "(the operator left the prompt, or the device is not rigid on the hand)"});
  if (f.rotation_error_max_deg > tol.rotation_error_max_deg)
    f.mistakes.push_back(
        {"rotation_axis", fmt("a rotation step is %.1f deg off its prompt after the fit", f.rotation_error_max_deg)});
  return f;
}

CalibrationResult combine_runs(const RehearsalPlan& plan, std::vector<RunFit> runs, const FitTolerances& tol) {
  CalibrationResult r;
  r.runs = std::move(runs);
  for (const auto& f : r.runs) {
    r.samples += f.samples;
    for (const auto& m : f.mistakes) r.mistakes.push_back({m.code, "[" + f.run + "] " + m.text});
  }
  if (r.runs.empty()) r.mistakes.push_back({"incomplete", "no rehearsal run"});
  if (!r.mistakes.empty()) return r;
  // Repeats: does the frame stay put where it matters, at the mark?
  const RunFit& first = r.runs.front();
  const Eigen::Vector3d mark_dev = first.base_from_device.inverse() * plan.mark_in_base;
  for (size_t k = 1; k < r.runs.size(); ++k) {
    const RunFit& f = r.runs[k];
    const double at_mark_m = (f.base_from_device * mark_dev - plan.mark_in_base).norm();
    const double rot_deg =
        Eigen::AngleAxisd(f.base_from_device.linear() * first.base_from_device.linear().transpose()).angle() / kDeg;
    r.repeats.push_back({{"run", f.run}, {"against", first.run}, {"at_mark_m", at_mark_m}, {"rotation_deg", rot_deg}});
    if (at_mark_m > tol.repeat_position_m || rot_deg > tol.repeat_rotation_deg)
      r.mistakes.push_back(
          {"unstable_after_" + f.run,
           "after " + f.run + fmt(" the device frame moved %.1f mm at the mark and %.2f deg: ", at_mark_m * 1e3, rot_deg) +
               "a record would be wrong after every " + f.run + " (fix the device's frame, or recalibrate each time)"});
  }
  if (!r.mistakes.empty()) return r;
  Eigen::Index n = 0;
  for (const auto& f : r.runs) n += f.device_points.cols();
  Eigen::Matrix3Xd src(3, n), dst(3, n);
  Eigen::Index at = 0;
  for (const auto& f : r.runs) {
    src.middleCols(at, f.device_points.cols()) = f.device_points;
    dst.middleCols(at, f.base_points.cols()) = f.base_points;
    at += f.device_points.cols();
  }
  umeyama_fit(src, dst, r.base_from_device);
  double sum2 = 0;
  for (Eigen::Index i = 0; i < n; ++i) {
    const double res = (r.base_from_device * Eigen::Vector3d(src.col(i)) - dst.col(i)).norm();
    sum2 += res * res;
    r.residual_max_m = std::max(r.residual_max_m, res);
  }
  r.residual_rms_m = std::sqrt(sum2 / static_cast<double>(n));
  r.ok = true;
  return r;
}

CalibrationResult fit_rehearsal(const RehearsalCore& core, const FitTolerances& tol) {
  std::vector<RunFit> fits;
  for (const auto& run : core.runs())
    fits.push_back(fit_run(core.plan(), run, core.options().xyzw, core.options().left_handed, tol));
  return combine_runs(core.plan(), std::move(fits), tol);
}

nlohmann::json CalibrationResult::to_json() const {
  auto vec = [](const Eigen::Vector3d& v) { return nlohmann::json::array({v.x(), v.y(), v.z()}); };
  nlohmann::json j{{"ok", ok},
                   {"residual_rms_m", residual_rms_m},
                   {"residual_max_m", residual_max_m},
                   {"samples", samples},
                   {"repeats", repeats}};
  j["mistakes"] = nlohmann::json::array();
  for (const auto& m : mistakes) j["mistakes"].push_back({{"code", m.code}, {"text", m.text}});
  j["runs"] = nlohmann::json::array();
  for (const auto& f : runs) {
    nlohmann::json jr{{"run", f.run},
                      {"fitted", f.fitted},
                      {"residual_rms_m", f.residual_rms_m},
                      {"residual_max_m", f.residual_max_m},
                      {"rotation_error_max_deg", f.rotation_error_max_deg},
                      {"from_nominal_deg", f.from_nominal_deg},
                      {"samples", f.samples}};
    jr["steps"] = nlohmann::json::array();
    for (const auto& s : f.steps)
      jr["steps"].push_back({{"step", s.step},
                             {"device_motion", vec(s.device_motion)},
                             {"rotation_error_deg", s.rotation_error_deg},
                             {"pivot_motion_m", s.pivot_motion_m}});
    j["runs"].push_back(jr);
  }
  return j;
}

std::string CalibrationResult::to_text() const {
  std::ostringstream o;
  for (const auto& f : runs) {
    o << "run " << f.run << ": ";
    if (!f.fitted) {
      o << "not fitted\n";
      continue;
    }
    o << fmt("residual rms %.2f mm, max %.2f mm; rotation steps within %.2f deg; ", f.residual_rms_m * 1e3,
             f.residual_max_m * 1e3, f.rotation_error_max_deg)
      << fmt("%.2f deg from the nominal mount\n", f.from_nominal_deg);
  }
  if (!runs.empty() && runs.front().fitted) {
    o << "  step (run " << runs.front().run << ")        device motion [m | rad]        residual  rotation err  pivot\n";
    for (const auto& s : runs.front().steps) {
      char buf[200];
      std::snprintf(buf, sizeof buf, "  %-24s (%+.4f, %+.4f, %+.4f)  %5.2f mm  %6.2f deg  %5.2f mm\n", s.step.c_str(),
                    s.device_motion.x(), s.device_motion.y(), s.device_motion.z(), s.residual_m * 1e3, s.rotation_error_deg,
                    s.pivot_motion_m * 1e3);
      o << buf;
    }
  }
  for (const auto& rep : repeats)
    o << fmt("repeat: %.2f mm at the mark, %.3f deg", rep["at_mark_m"].get<double>() * 1e3, rep["rotation_deg"].get<double>())
      << " (" << rep["run"].get<std::string>() << " vs " << rep["against"].get<std::string>() << ")\n";
  for (const auto& m : mistakes) o << "MISTAKE " << m.code << ": " << m.text << "\n";
  if (ok) o << fmt("fit: residual rms %.2f mm, max %.2f mm over all runs\n", residual_rms_m * 1e3, residual_max_m * 1e3);
  return o.str();
}

}  // namespace tether

#include "tools/hand_report/hand_report.hpp"

#include <lcm/lcm-cpp.hpp>

#include <algorithm>
#include <cstdio>
#include <limits>
#include <sstream>
#include <stdexcept>

#include "common/channels.hpp"
#include "common/decode.hpp"
#include "common/hand/hand_model.hpp"
#include "tools/plot/plot.hpp"

#include <opencv2/imgcodecs.hpp>
#include <tether/hand_target_t.hpp>

namespace tether {
namespace {

double quantile(std::vector<double> v, double q) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  return v[std::min(v.size() - 1, static_cast<size_t>(q * (v.size() - 1) + 0.5))];
}

const char* hold_name(int8_t h) {
  switch (h) {
    case hand_target_t::HOLD_NONE:
      return "tracking";
    case hand_target_t::HOLD_FINGERS:
      return "fingers";
    case hand_target_t::HOLD_STALE:
      return "stale";
    case hand_target_t::HOLD_LOST:
      return "lost";
    case hand_target_t::HOLD_AUTHORITY:
      return "authority";
  }
  return "unknown";
}

}  // namespace

RetargetReport retarget_report(const std::string& log_path, const std::string& hand_toml) {
  const HandModel hand = HandModel::load(hand_toml);
  lcm::LogFile log(log_path, "r");
  if (!log.good()) throw std::runtime_error(log_path + ": cannot read the log");
  RetargetReport r;
  r.min_self_distance_m = std::numeric_limits<double>::infinity();
  std::vector<std::string> names;
  std::vector<std::vector<double>> values;
  std::vector<double> solve;
  hand_target_t t;
  int64_t first_us = 0;
  while (const lcm::LogEvent* e = log.readNextEvent()) {
    if (e->channel == channel::kHand) ++r.hand_samples;
    if (e->channel != channel::kHandTarget) continue;
    if (decode_and_validate(e->data, e->datalen, t)) continue;  // counted nowhere else: skipped
    ++r.targets;
    if (t.hand_seq >= 0) ++r.answered;
    if (r.t_s.empty()) first_us = t.trace.utime_mapped;
    r.t_s.push_back(1e-6 * static_cast<double>(t.trace.utime_mapped - first_us));
    r.hold.push_back(t.hold);
    r.errors.push_back(t.feature_error);
    r.positions.push_back(t.position);
    if (r.joint_names.empty()) r.joint_names = t.joint_names;
    ++r.holds[hold_name(t.hold)];
    if (names.empty()) {
      names = t.feature_names;
      values.resize(names.size());
    }
    for (size_t i = 0; i < t.feature_error.size() && i < values.size(); ++i)
      if (t.feature_error[i] >= 0) values[i].push_back(t.feature_error[i]);
    for (int j = 0; j < hand.num_joints(); ++j)
      for (int k = 0; k < t.num_joints; ++k)
        if (t.joint_names[k] == hand.joint_limits()[j].name &&
            (t.position[k] < hand.joint_limits()[j].lower - 1e-9 || t.position[k] > hand.joint_limits()[j].upper + 1e-9))
          ++r.limit_violations;
    r.min_self_distance_m = std::min(r.min_self_distance_m, t.min_self_distance_m);
    if (t.evaluations > 0) solve.push_back(t.solve_time_us);
  }
  for (size_t i = 0; i < names.size(); ++i) {
    FeatureSummary f;
    f.name = names[i];
    f.measured = static_cast<int>(values[i].size());
    f.median_m = quantile(values[i], 0.5);
    f.p95_m = quantile(values[i], 0.95);
    f.max_m = values[i].empty() ? 0 : *std::max_element(values[i].begin(), values[i].end());
    r.features.push_back(f);
  }
  r.solve_p50_us = quantile(solve, 0.5);
  r.solve_p99_us = quantile(solve, 0.99);
  if (r.targets == 0) r.min_self_distance_m = 0;
  return r;
}

std::string format_report(const RetargetReport& r) {
  std::ostringstream o;
  char b[256];
  std::snprintf(b, sizeof b, "hand samples %d, targets %d (%d answer a sample)\n", r.hand_samples, r.targets, r.answered);
  o << b << "holds:";
  for (const auto& [k, v] : r.holds) o << " " << k << " " << v;
  o << "\n";
  std::snprintf(b, sizeof b, "%-14s %8s %10s %10s %10s\n", "feature", "measured", "median mm", "p95 mm", "max mm");
  o << b;
  for (const auto& f : r.features) {
    std::snprintf(b, sizeof b, "%-14s %8d %10.1f %10.1f %10.1f\n", f.name.c_str(), f.measured, 1e3 * f.median_m, 1e3 * f.p95_m,
                  1e3 * f.max_m);
    o << b;
  }
  std::snprintf(b, sizeof b, "joint-limit violations %d, nearest self distance %.1f mm, solve p50 %.0f us p99 %.0f us\n",
                r.limit_violations, 1e3 * r.min_self_distance_m, r.solve_p50_us, r.solve_p99_us);
  o << b;
  return o.str();
}

void plot_report(const RetargetReport& r, const std::string& png_path) {
  std::vector<plot::Series> err, joints;
  for (size_t k = 0; k < r.features.size(); ++k) {
    const std::string& n = r.features[k].name;
    if (n.rfind("tip_", 0) != 0 && n != "pinch_index") continue;
    plot::Series s{n, {}, {}};
    for (size_t i = 0; i < r.t_s.size(); ++i)
      if (k < r.errors[i].size() && r.errors[i][k] >= 0) {
        s.x.push_back(r.t_s[i]);
        s.y.push_back(1e3 * r.errors[i][k]);
      }
    err.push_back(s);
  }
  for (const char* name : {"index_pip", "middle_pip", "thumb_cmc"})
    for (size_t j = 0; j < r.joint_names.size(); ++j)
      if (r.joint_names[j] == name) {
        plot::Series s{name, {}, {}};
        for (size_t i = 0; i < r.t_s.size(); ++i) {
          s.x.push_back(r.t_s[i]);
          s.y.push_back(r.positions[i][j]);
        }
        joints.push_back(s);
      }
  plot::Series held{"hold: 0.5 fingers, 1 whole hand", {}, {}};
  for (size_t i = 0; i < r.t_s.size(); ++i) {
    held.x.push_back(r.t_s[i]);
    held.y.push_back(r.hold[i] == 0 ? 0.0 : r.hold[i] == 1 ? 0.5 : 1.0);
  }
  joints.push_back(held);
  const double t_max = r.t_s.empty() ? 1 : r.t_s.back();
  cv::Mat a = plot::timeline_image("retargeting error per feature", "time [s]", "error [mm]", err, 1000, 360, false, 0, t_max);
  cv::Mat b = plot::timeline_image("hand targets and holds", "time [s]", "[rad] / hold", joints, 1000, 360, true, 0, t_max);
  cv::Mat page;
  cv::vconcat(a, b, page);
  if (!cv::imwrite(png_path, page)) throw std::runtime_error(png_path + ": cannot write the plot");
}

}  // namespace tether

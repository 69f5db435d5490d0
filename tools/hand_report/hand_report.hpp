#pragma once
// Retargeting error offline (tether-hand-report): what a recorded log's TETHER_HAND_TARGET says,
// per feature (median, p95, max of the measured values), how often and why the hand was held,
// how many human hand samples (TETHER_HAND) it answers, and a timeline plot of the errors, the
// holds and a few joints.
#include <map>
#include <string>
#include <vector>

namespace tether {

struct FeatureSummary {
  std::string name;
  int measured = 0;
  double median_m = 0, p95_m = 0, max_m = 0;
};

struct RetargetReport {
  int hand_samples = 0;              // TETHER_HAND events
  int targets = 0;                   // TETHER_HAND_TARGET events
  int answered = 0;                  // targets that answer a hand sample (hand_seq >= 0)
  std::map<std::string, int> holds;  // hold reason -> targets
  std::vector<FeatureSummary> features;
  int limit_violations = 0;  // target joints outside the hand's limits (needs the hand model)
  double min_self_distance_m = 0;
  double solve_p50_us = 0, solve_p99_us = 0;
  // Per target, for the timeline: time since the first target [s], hold code, errors (-1: not
  // measured), positions.
  std::vector<double> t_s;
  std::vector<int> hold;
  std::vector<std::vector<double>> errors, positions;
  std::vector<std::string> joint_names;
};

// Throws std::runtime_error when the log cannot be read.
RetargetReport retarget_report(const std::string& log_path, const std::string& hand_toml);
std::string format_report(const RetargetReport& r);
// Two panels: fingertip and pinch errors over time, and the index/middle PIP and thumb CMC
// targets with the holds shaded in as a step line.
void plot_report(const RetargetReport& r, const std::string& png_path);

}  // namespace tether

// tether-bench-calibrate: how well the calibration rehearsal does, as numbers. In one run:
//   - accuracy of the fitted transform against the truth as tracker noise grows (random stances
//     up to 6 degrees and 4 cm off the mount drawing), and how often a correct device is refused;
//     the same with a 0.05 s capture window beside the shipped 0.5 s one;
//   - the mistake matrix: each synthetic convention, how often it is named, and as what;
//   - the cost: the fit of a three-run rehearsal, and the capture core per device sample.
// Prints a table and, with --json, writes the figures. The rehearsals are the real ones (the
// simulated person, RehearsalCore, fit_rehearsal), without the bus.
#include <chrono>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <map>

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include "common/random.hpp"
#include "sim/operator/device_conventions.hpp"
#include "sim/operator/rehearsal_operator.hpp"
#include "sim/operator/scripted_operator.hpp"
#include "tools/calibrate/calibration_fit.hpp"

using namespace tether;

namespace {

struct Trial {
  bool ok = false;
  double t_err_mm = 0, r_err_deg = 0;
  std::string first_mistake;
};

Eigen::Isometry3d random_stance(uint64_t seed) {
  uint64_t s = seed * 7919 + 3;
  Eigen::Isometry3d T = OperatorConfig::default_base_from_device();
  const Eigen::Vector3d axis(uniform01(s) - 0.5, uniform01(s) - 0.5, 1.0);
  T.linear() = Eigen::AngleAxisd((uniform01(s) - 0.5) * 12 * M_PI / 180, axis.normalized()).toRotationMatrix() * T.linear();
  T.translation() += 0.04 * Eigen::Vector3d(uniform01(s) - 0.5, uniform01(s) - 0.5, uniform01(s) - 0.5) * 2;
  return T;
}

RehearsalPlan shipped_plan() {
  RehearsalPlan p = RehearsalPlan::standard(0.10, 30 * M_PI / 180);
  p.nominal_base_R_device = OperatorConfig::default_base_from_device().linear();
  return p;
}

Trial rehearse(const std::string& convention, double noise_m, uint64_t seed, double window_s, int runs = 1,
               double* core_ns = nullptr) {
  RehearsalOperatorConfig oc;
  oc.base_from_device = random_stance(seed);
  oc.plan = shipped_plan();
  oc.convention = convention;
  oc.position_noise_m = noise_m;
  oc.orientation_noise_rad = noise_m / 0.0003 * 0.001;  // the shipped proportion: 0.3 mm with 0.057 deg
  oc.runs = runs;
  oc.seed = seed;
  RehearsalOptions ro;
  ro.capture_window_s = window_s;
  ro.repeats = runs == 1 ? std::vector<std::string>{"initial"} : std::vector<std::string>{"initial", "recenter"};
  RehearsalCore core(oc.plan, ro);
  RehearsalOperator op(oc, 0);
  std::vector<device_sample_t> samples;
  for (Micros t = 0; t < 400'000'000 && !core.done(); t += 1'000'000 / 90) {
    samples.push_back(op.sample(t));
    core.on_sample(samples.back(), t);
  }
  if (core_ns) {  // the capture core alone, on the same samples
    RehearsalCore again(oc.plan, ro);
    const auto a = std::chrono::steady_clock::now();
    Micros t = 0;
    for (const auto& s : samples) again.on_sample(s, t += 1'000'000 / 90);
    *core_ns = std::chrono::duration<double, std::nano>(std::chrono::steady_clock::now() - a).count() /
               static_cast<double>(samples.size());
  }
  Trial tr;
  const CalibrationResult fit = fit_rehearsal(core);
  tr.ok = fit.ok;
  if (!fit.mistakes.empty()) tr.first_mistake = fit.mistakes[0].code;
  tr.t_err_mm = (fit.base_from_device.translation() - oc.base_from_device.translation()).norm() * 1e3;
  tr.r_err_deg = Eigen::AngleAxisd(fit.base_from_device.linear() * oc.base_from_device.linear().transpose()).angle() * 180 / M_PI;
  return tr;
}

double quantile(std::vector<double> v, double q) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  return v[std::min(v.size() - 1, static_cast<size_t>(q * static_cast<double>(v.size())))];
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app("Calibration rehearsal figures: accuracy against tracker noise, the mistake matrix, fit and capture cost.",
               "tether-bench-calibrate");
  int seeds = 20;
  std::string json_path;
  app.add_option("--seeds", seeds, "rehearsals per cell")->check(CLI::Range(1, 1000));
  app.add_option("--json", json_path, "write the figures here");
  CLI11_PARSE(app, argc, argv);
  nlohmann::json out;

  std::printf("accuracy against the truth (%d random stances per row, up to 6 deg / 4 cm off the drawing)\n", seeds);
  std::printf("%-10s %-8s %10s %10s %10s %10s %9s\n", "noise", "window", "t p50 mm", "t max mm", "r p50 deg", "r max deg",
              "refused");
  for (double noise_mm : {0.1, 0.3, 1.0, 3.0, 10.0})
    for (double window : {0.5, 0.05}) {
      std::vector<double> t, r;
      int refused = 0;
      for (int k = 0; k < seeds; ++k) {
        const Trial tr = rehearse("correct", noise_mm * 1e-3, 100 + k, window);
        if (!tr.ok) {
          ++refused;
          continue;
        }
        t.push_back(tr.t_err_mm);
        r.push_back(tr.r_err_deg);
      }
      if (t.empty())
        std::printf("%6.1f mm  %5.2f s %10s %10s %10s %10s %6d/%d\n", noise_mm, window, "-", "-", "-", "-", refused, seeds);
      else
        std::printf("%6.1f mm  %5.2f s %10.3f %10.3f %10.4f %10.4f %6d/%d\n", noise_mm, window, quantile(t, 0.5),
                    quantile(t, 1.0), quantile(r, 0.5), quantile(r, 1.0), refused, seeds);
      out["accuracy"].push_back({{"noise_mm", noise_mm},
                                 {"capture_window_s", window},
                                 {"translation_p50_mm", quantile(t, 0.5)},
                                 {"translation_max_mm", quantile(t, 1.0)},
                                 {"rotation_p50_deg", quantile(r, 0.5)},
                                 {"rotation_max_deg", quantile(r, 1.0)},
                                 {"refused", refused},
                                 {"trials", seeds}});
    }

  std::printf("\nmistake matrix (0.3 mm noise, %d rehearsals each): named as\n", seeds);
  for (const auto& c : kDeviceConventions) {
    std::map<std::string, int> named;
    for (int k = 0; k < seeds; ++k) {
      const Trial tr = rehearse(c, 0.0003, 500 + k, 0.5);
      ++named[tr.ok ? "accepted" : tr.first_mistake];
    }
    std::string line;
    for (const auto& [name, n] : named) line += name + " " + std::to_string(n) + "  ";
    std::printf("  %-22s %s\n", c.c_str(), line.c_str());
    out["mistakes"][c] = named;
  }

  // Cost: the fit of a two-run rehearsal (repeat compare and pooled Umeyama included) and the
  // capture core per sample.
  {
    RehearsalOperatorConfig oc;
    oc.base_from_device = random_stance(1);
    oc.plan = shipped_plan();
    oc.runs = 2;
    RehearsalOptions ro;
    ro.repeats = {"initial", "recenter"};
    RehearsalCore core(oc.plan, ro);
    RehearsalOperator op(oc, 0);
    for (Micros t = 0; t < 400'000'000 && !core.done(); t += 1'000'000 / 90) core.on_sample(op.sample(t), t);
    std::vector<double> us;
    for (int i = 0; i < 300; ++i) {
      const auto a = std::chrono::steady_clock::now();
      const auto fit = fit_rehearsal(core);
      us.push_back(std::chrono::duration<double, std::micro>(std::chrono::steady_clock::now() - a).count());
      if (!fit.ok) return 1;
    }
    double core_ns = 0;
    rehearse("correct", 0.0003, 1, 0.5, 1, &core_ns);
    std::printf(
        "\ncost: fit of a two-run rehearsal %.1f us (median of 300, p99 %.1f us); capture core %.0f ns per device sample\n",
        quantile(us, 0.5), quantile(us, 0.99), core_ns);
    out["cost"] = {{"fit_two_runs_median_us", quantile(us, 0.5)},
                   {"fit_two_runs_p99_us", quantile(us, 0.99)},
                   {"capture_core_ns_per_sample", core_ns}};
  }
  if (!json_path.empty()) std::ofstream(json_path) << out.dump(2) << "\n";
  return 0;
}

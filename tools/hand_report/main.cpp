// tether-hand-report: the retargeting error a recorded log carries (TETHER_HAND_TARGET), with a
// timeline plot, so a session's hand retargeting can be judged offline.
#include <CLI/CLI.hpp>

#include <cstdio>
#include <fstream>
#include <nlohmann/json.hpp>

#include "common/cli.hpp"
#include "tools/hand_report/hand_report.hpp"
#include "common/data_dir.hpp"

int main(int argc, char** argv) {
  CLI::App app(
      "Summarizes the hand retargeting recorded in an LCM log: per-feature error (median, p95, max), holds and their "
      "reasons, joint-limit violations, self distance and solve time; --plot draws the timeline.",
      "tether-hand-report");
  std::string log, plot_path, json_path;
  std::string hand;  // default: the shipped hand16, found once --data-dir is known
  app.add_option("--log", log, "an episode or session log (tether-logger)")->required();
  app.add_option("--hand", hand, "the robot hand's TOML (default: the shipped hand16)");
  app.add_option("--plot", plot_path, "write the timeline here (PNG)");
  app.add_option("--json", json_path, "write the summary here");
  return tether::run_main(app, argc, argv, [&] {
    if (hand.empty()) hand = tether::data_path("sim/models/hand16/hand16.toml");
    const tether::RetargetReport r = tether::retarget_report(log, hand);
    std::fputs(tether::format_report(r).c_str(), stdout);
    if (!plot_path.empty()) tether::plot_report(r, plot_path);
    if (!json_path.empty()) {
      nlohmann::json j{{"hand_samples", r.hand_samples},
                       {"targets", r.targets},
                       {"answered", r.answered},
                       {"holds", r.holds},
                       {"limit_violations", r.limit_violations},
                       {"min_self_distance_m", r.min_self_distance_m},
                       {"solve_p50_us", r.solve_p50_us},
                       {"solve_p99_us", r.solve_p99_us}};
      for (const auto& f : r.features)
        j["features"][f.name] = {{"measured", f.measured}, {"median_m", f.median_m}, {"p95_m", f.p95_m}, {"max_m", f.max_m}};
      std::ofstream(json_path) << j.dump(2) << "\n";
    }
    return 0;
  });
}

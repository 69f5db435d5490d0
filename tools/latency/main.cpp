// tether-latency: per-stage latency, rates and gaps from recorded episodes.
#include <filesystem>
#include <iostream>

#include "common/cli.hpp"
#include "tools/latency/latency.hpp"
#include "tools/plot/plot.hpp"

int main(int argc, char** argv) {
  CLI::App app(
      "Per-stage latency (acquire->mapped->command->state, from the trace stamps), effective rates, jitter and gaps "
      "from LCM logs or episode folders; text, --json and --png plots.",
      "tether-latency");
  std::vector<std::string> paths;
  bool json = false;
  std::string png;
  app.add_option("paths", paths, "LCM log files or folders (every *.lcmlog below)")->required();
  app.add_flag("--json", json, "print JSON instead of the table");
  app.add_option("--png", png, "write latency_histogram.png and latency_timeline.png into this folder");
  app.set_version_flag("--version", std::string(tether::software_version()));
  return tether::run_main(app, argc, argv, [&] {
    tether::LatencyAnalyzer a;
    for (const auto& p : paths) a.add_path(p);
    const auto& r = a.report();
    if (json)
      std::cout << r.to_json().dump(2) << "\n";
    else
      std::cout << r.to_text();
    if (!png.empty()) {
      std::filesystem::create_directories(png);
      std::vector<tether::plot::Series> hist;
      double p99_ms = 1.0;
      for (const auto& [stage, segs] : r.stages) {
        hist.push_back({stage, {}, a.samples_ms(stage)});
        p99_ms = std::max(p99_ms, segs.at("all").p99() * 1e-3);
      }
      // Up to 1.5x the largest p99: the bulk stays readable, the tail is in the text and JSON.
      tether::plot::histogram_png(png + "/latency_histogram.png", "Stage latency (all samples)", "latency [ms]", hist, 60,
                                  1.5 * p99_ms);
      tether::plot::timeline_png(png + "/latency_timeline.png", "Device to follower state latency over the run", "time [s]",
                                 "latency [ms]", {{"acquire->state", r.e2e_t_s, r.e2e_ms}});
      std::cerr << "tether-latency: wrote " << png << "/latency_histogram.png and latency_timeline.png\n";
    }
    return 0;
  });
}

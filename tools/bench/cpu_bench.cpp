// tether-bench-cpu: each service's CPU share at default rates, and the whole stack's: the
// supervised session (deploy/sim-teleop.toml, cameras off unless --cameras) runs its episodes
// for --seconds while this program averages the supervisor's TETHER_PROCESS_V2 cpu_percent per
// service after a warm-up. The same run's recorded episodes then give the process session's
// latency at default rates (tools/latency: first-effect latencies and ages), side by side.
#include <filesystem>
#include <iostream>
#include <map>

#include "common/channels.hpp"
#include "common/cli.hpp"
#include "common/decode.hpp"
#include "common/runtime.hpp"
#include "tools/bench/bench_util.hpp"
#include "tools/latency/latency.hpp"

namespace {
struct Cpu {
  std::map<std::string, tether::StreamingStats> percent;
  std::map<std::string, int64_t> rss;
  bool measuring = false;
  void on(const lcm::ReceiveBuffer* rb, const std::string&) {
    tether::process_status_v2_t p;
    if (tether::decode_only(rb->data, rb->data_size, p) || !measuring) return;
    if (p.state != tether::process_status_t::STATE_RUNNING || p.cpu_percent <= 0) return;
    percent[p.service].add(p.cpu_percent);
    rss[p.service] = p.rss_bytes;
  }
};
}  // namespace

int main(int argc, char** argv) {
  CLI::App app("CPU share of every service at default rates, and of the whole stack.", "tether-bench-cpu");
  double seconds = 30;
  bool cameras = false;
  std::string json;
  app.add_option("--seconds", seconds, "measuring time (after 5 s of warm-up)");
  app.add_flag("--cameras", cameras, "with the follower's two cameras at 15 Hz");
  app.add_option("--json", json, "write the results here");
  return tether::run_main(app, argc, argv, [&]() -> int {
    using namespace tether;
    namespace fs = std::filesystem;
    const std::string url = "udpm://239.255.76.67:7750?ttl=0";
    const fs::path dir = fs::temp_directory_path() / ("tether-bench-cpu-" + std::to_string(getpid()));
    std::vector<std::string> args = {bench::binary("tether-supervisor"),
                                     "run",
                                     bench::services_data_dir() + "/deploy/sim-teleop.toml",
                                     "--lcm-url",
                                     url,
                                     "--log-dir",
                                     dir.string(),
                                     "--socket",
                                     (dir.string() + ".sock"),
                                     "--quiet",
                                     "--var",
                                     "episodes=1000"};
    if (!cameras) args.insert(args.end(), {"--var", "cameras=--no-cameras"});
    const pid_t sup = bench::spawn(args, dir.string() + ".out");
    auto lcm = open_lcm(url);
    Cpu c;
    lcm->subscribe(channel::kProcessV2, &Cpu::on, &c)->setQueueCapacity(10000);
    SystemClock clock;
    const Micros t0 = clock.now_us(), start = t0 + 5 * kMicrosPerSecond, end = start + from_seconds(seconds);
    Micros progress = t0;
    while (clock.now_us() < end) {
      lcm->handleTimeout(50);
      c.measuring = clock.now_us() >= start;
      if (clock.now_us() - progress > 10 * kMicrosPerSecond) {
        std::cerr << "cpu bench: " << to_seconds(clock.now_us() - t0) << "/" << 5 + seconds << " s\n";
        progress = clock.now_us();
      }
    }
    bench::stop(sup, 20000);
    LatencyAnalyzer latency;
    if (fs::exists(dir)) latency.add_path(dir.string());
    const nlohmann::json latency_json = latency.report().to_json();
    fs::remove_all(dir);
    nlohmann::json out = {
        {"benchmark", "cpu"}, {"cameras", cameras}, {"seconds", seconds}, {"services", nlohmann::json::object()}};
    double total = 0;
    std::printf("CPU share at default rates (%s, %.0f s; %% of one core, mean of 1 s samples)\n",
                cameras ? "cameras on" : "cameras off", seconds);
    for (const auto& [svc, s] : c.percent) {
      if (svc == "episodes") continue;  // the episode director is not part of the stack
      total += s.mean();
      out["services"][svc] = {
          {"cpu_percent_mean", s.mean()}, {"cpu_percent_p95", s.quantile(0.95)}, {"rss_mb", c.rss[svc] / 1e6}};
      std::printf("  %-14s %6.1f %%  (p95 %5.1f %%, RSS %5.1f MB)\n", svc.c_str(), s.mean(), s.quantile(0.95), c.rss[svc] / 1e6);
    }
    out["stack_cpu_percent"] = total;
    std::printf("  %-14s %6.1f %%  (target <= 35 %% with cameras off)\n", "whole stack", total);
    out["latency"] = latency_json;
    std::printf("Latency of the same session, from its recorded episodes (all samples):\n");
    for (const char* stage : {"acquire->first command", "acquire->first state", "mapped->command", "acquire->state"}) {
      if (!latency_json["stages"].contains(stage)) continue;
      const auto& a = latency_json["stages"][stage]["all"];
      std::printf("  %-24s p50 %6.3f ms  p99 %6.3f ms  (n %lld)\n", stage, a["median_us"].get<double>() / 1e3,
                  a["p99_us"].get<double>() / 1e3, a["count"].get<long long>());
    }
    bench::write_json(json, out);
    return 0;
  });
}

// tether-bench-cpu: each service's CPU share at default rates, and the whole stack's: the
// supervised session (deploy/sim-teleop.toml, cameras off unless --cameras) runs its episodes
// for --seconds while this program averages the supervisor's TETHER_PROCESS_V2 cpu_percent per
// service after a warm-up. The same run's recorded episodes then give the process session's
// latency at default rates (tools/latency: first-effect latencies and ages), side by side. Then
// (unless --no-lcm-reference) the same session with the services on LCM's own receive thread
// (TETHER_TRANSPORT=lcm): what the direct transport (common/transport/udpm_bus.hpp) saves.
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

namespace {
// One supervised session on the given transport: each service's CPU share and the latency of its
// recorded episodes. lcm_transport: the services receive through LCM's own thread
// (TETHER_TRANSPORT=lcm, inherited by the supervisor's children).
nlohmann::json measure(double seconds, bool cameras, bool lcm_transport, const std::string& label, bool print) {
  using namespace tether;
  namespace fs = std::filesystem;
  const std::string url = "udpm://239.255.76.67:7750?ttl=0";
  const fs::path dir = fs::temp_directory_path() / ("tether-bench-cpu-" + std::to_string(getpid()) + "-" + label);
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
  if (lcm_transport) setenv("TETHER_TRANSPORT", "lcm", 1);
  const pid_t sup = bench::spawn(args, dir.string() + ".out");
  unsetenv("TETHER_TRANSPORT");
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
      std::cerr << "cpu bench (" << label << "): " << to_seconds(clock.now_us() - t0) << "/" << 5 + seconds << " s\n";
      progress = clock.now_us();
    }
  }
  bench::stop(sup, 20000);
  LatencyAnalyzer latency;
  if (fs::exists(dir)) latency.add_path(dir.string());
  const nlohmann::json latency_json = latency.report().to_json();
  fs::remove_all(dir);
  nlohmann::json out = {{"transport", label}, {"services", nlohmann::json::object()}};
  double total = 0;
  if (print)
    std::printf("CPU share at default rates (%s, %.0f s, transport %s; %% of one core, mean of 1 s samples)\n",
                cameras ? "cameras on" : "cameras off", seconds, label.c_str());
  for (const auto& [svc, st] : c.percent) {
    if (svc == "episodes") continue;  // the episode director is not part of the stack
    total += st.mean();
    out["services"][svc] = {
        {"cpu_percent_mean", st.mean()}, {"cpu_percent_p95", st.quantile(0.95)}, {"rss_mb", c.rss[svc] / 1e6}};
    if (print)
      std::printf("  %-14s %6.1f %%  (p95 %5.1f %%, RSS %5.1f MB)\n", svc.c_str(), st.mean(), st.quantile(0.95),
                  c.rss[svc] / 1e6);
  }
  out["stack_cpu_percent"] = total;
  out["latency"] = latency_json;
  if (print) {
    std::printf("  %-14s %6.1f %%  (target <= 35 %% with cameras off)\n", "whole stack", total);
    std::printf("Latency of the same session, from its recorded episodes (all samples):\n");
    for (const char* stage : {"acquire->first command", "acquire->first state", "mapped->command", "acquire->state"}) {
      if (!latency_json["stages"].contains(stage)) continue;
      const auto& a = latency_json["stages"][stage]["all"];
      std::printf("  %-24s p50 %6.3f ms  p99 %6.3f ms  (n %lld)\n", stage, a["median_us"].get<double>() / 1e3,
                  a["p99_us"].get<double>() / 1e3, a["count"].get<long long>());
    }
  }
  return out;
}
}  // namespace

int main(int argc, char** argv) {
  CLI::App app("CPU share of every service at default rates, and of the whole stack.", "tether-bench-cpu");
  double seconds = 30;
  bool cameras = false, lcm_reference = true;
  std::string json;
  app.add_option("--seconds", seconds, "measuring time per session (after 5 s of warm-up)");
  app.add_flag("--cameras", cameras, "with the follower's two cameras at 15 Hz");
  app.add_flag("--lcm-reference,!--no-lcm-reference", lcm_reference,
               "then the same session with the services on LCM's own receive thread (TETHER_TRANSPORT=lcm), side by side");
  app.add_option("--json", json, "write the results here");
  return tether::run_main(app, argc, argv, [&]() -> int {
    using namespace tether;
    nlohmann::json out = measure(seconds, cameras, false, "direct", true);
    out["benchmark"] = "cpu";
    out["cameras"] = cameras;
    out["seconds"] = seconds;
    if (lcm_reference) {
      nlohmann::json ref = measure(seconds, cameras, true, "lcm", false);
      std::printf("Reference, the same session on LCM's receive thread (TETHER_TRANSPORT=lcm): whole stack %.1f %%",
                  ref["stack_cpu_percent"].get<double>());
      if (ref["latency"]["stages"].contains("acquire->first command"))
        std::printf(", acquire->first command p50 %.3f ms",
                    ref["latency"]["stages"]["acquire->first command"]["all"]["median_us"].get<double>() / 1e3);
      std::printf("\n");
      out["lcm_reference"] = ref;
    }
    bench::write_json(json, out);
    return 0;
  });
}

// tether-bench-seal-loop: what sealing costs the whole loop in CPU, without the host's load
// swamping it. The lockstep loop (device-sim, mapper, authority, servo, MuJoCo follower in one
// process, the same nodes and runtime as live, logger off) runs the same seeds sealed and with
// --unsealed-bus, alternating, --pairs times; each run's process CPU time (user + system, not
// wall) per simulated second is the loop's compute for one second of live traffic. The median
// difference of the pairs, x 100, is sealing's cost in points of one core. Every node seals
// what it sends and opens what it receives in lockstep too, so the count of MACs is the live
// loop's; the logger's opens and the kernel's copies are not in it (docs/safety.md, "The sealed bus").
#include <time.h>

#include <algorithm>
#include <cstdio>
#include <iostream>

#include "common/cli.hpp"
#include "common/robot/robot_description.hpp"
#include "tools/bench/bench_util.hpp"
#include "session/lockstep_session.hpp"

namespace {

double process_cpu_s() {
  timespec ts{};
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
  return static_cast<double>(ts.tv_sec) + 1e-9 * static_cast<double>(ts.tv_nsec);
}

double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  const size_t n = v.size();
  return n == 0 ? 0 : (n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]));
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app("Sealing's CPU cost on the lockstep loop: sealed and unsealed runs of the same seeds, alternating.",
               "tether-bench-seal-loop");
  std::string robot = "arm7", json;
  int episodes = 4, pairs = 5, seed = 3;
  tether::add_robot_option(app, robot);
  app.add_option("--episodes", episodes, "episodes per run (seeds seed .. seed + episodes - 1)")->check(CLI::Range(1, 1000));
  app.add_option("--pairs", pairs, "sealed/unsealed pairs, alternating which runs first")->check(CLI::Range(1, 1000));
  app.add_option("--seed", seed, "first seed");
  app.add_option("--json", json, "write the results here");
  return tether::run_main(app, argc, argv, [&]() -> int {
    using namespace tether;
    Config cfg;
    auto run = [&](bool sealed) {
      SessionOptions so = SessionOptions::from(cfg, ".", robot);
      so.sealed_bus = sealed;
      LockstepSession session(so);
      double sim_s = 0;
      const double cpu0 = process_cpu_s();
      for (int k = 0; k < episodes; ++k) sim_s += session.run_episode(seed + k).duration_s;
      return std::pair{process_cpu_s() - cpu0, sim_s};
    };
    std::vector<double> sealed_cpu, unsealed_cpu, diff_points;
    double sim_s = 0;
    for (int p = 0; p < pairs; ++p) {
      double cpu[2] = {0, 0};  // [0] unsealed, [1] sealed
      for (int i = 0; i < 2; ++i) {
        const bool sealed = (p % 2 == 0) == (i == 0);  // sealed first in even pairs
        const auto [c, s] = run(sealed);
        cpu[sealed] = c / s;
        sim_s = s;
      }
      unsealed_cpu.push_back(cpu[0]);
      sealed_cpu.push_back(cpu[1]);
      diff_points.push_back(100.0 * (cpu[1] - cpu[0]));
      std::cerr << "seal-loop: pair " << p + 1 << "/" << pairs << ": " << 1e3 * cpu[0] << " vs " << 1e3 * cpu[1]
                << " ms CPU per simulated s (" << diff_points.back() << " points)\n";
    }
    const double d = median(diff_points), u = median(unsealed_cpu), s = median(sealed_cpu);
    std::printf("sealing's CPU on the lockstep loop (%s, %d episodes = %.1f s simulated per run, %d alternating pairs)\n",
                robot.c_str(), episodes, sim_s, pairs);
    std::printf("  unsealed  %7.2f ms CPU per simulated s (median)\n", 1e3 * u);
    std::printf("  sealed    %7.2f ms CPU per simulated s (median)\n", 1e3 * s);
    std::printf("  sealing   %+7.2f points of one core (median of pair differences; range %+.2f .. %+.2f), %+.1f %%\n", d,
                *std::min_element(diff_points.begin(), diff_points.end()),
                *std::max_element(diff_points.begin(), diff_points.end()), u > 0 ? 100.0 * (s - u) / u : 0.0);
    std::printf("  target: within +3 points of one core\n");
    bench::write_json(json, {{"benchmark", "seal_loop"},
                             {"robot", robot},
                             {"episodes", episodes},
                             {"simulated_s_per_run", sim_s},
                             {"pairs", pairs},
                             {"unsealed_cpu_s_per_sim_s", unsealed_cpu},
                             {"sealed_cpu_s_per_sim_s", sealed_cpu},
                             {"sealing_points", diff_points},
                             {"sealing_points_median", d}});
    return 0;
  });
}

// tether-bench-lockstep: the real-time factor of the whole loop in lockstep (device-sim,
// mapper, authority, servo, MuJoCo follower, logger off), with cameras off and on, beside bare
// mj_step of the same scene model in the same run, and cameras off again on LCM's memq:// bus
// (TETHER_LOCKSTEP_BUS=memq) for what the in-process bus saves. Real-time factor = simulated s /
// wall s.
#include <mujoco/mujoco.h>

#include <chrono>
#include <iostream>

#include "common/cli.hpp"
#include "tools/bench/bench_util.hpp"
#include "session/lockstep_session.hpp"

using Steady = std::chrono::steady_clock;

int main(int argc, char** argv) {
  CLI::App app("Lockstep real-time factor, cameras off and on, beside bare mj_step of the same model.", "tether-bench-lockstep");
  std::string robot = "arm7", json;
  int episodes = 3;
  app.add_option("--robot", robot)->check(CLI::IsMember({"arm7", "arm6"}));
  app.add_option("--episodes", episodes, "episodes per configuration");
  app.add_option("--json", json, "write the results here");
  return tether::run_main(app, argc, argv, [&]() -> int {
    using namespace tether;
    nlohmann::json out = {{"benchmark", "lockstep"}, {"robot", robot}};
    auto session_rtf = [&](bool cameras, bool memq = false) {
      if (memq) setenv("TETHER_LOCKSTEP_BUS", "memq", 1);
      Config cfg;
      SessionOptions so = SessionOptions::from(cfg, ".", robot);
      if (cameras) so.follower.cameras = {"front", "wrist"};
      LockstepSession session(so);
      unsetenv("TETHER_LOCKSTEP_BUS");
      double sim_s = 0;
      int ok = 0;
      const auto t0 = Steady::now();
      for (int k = 0; k < episodes; ++k) {
        const EpisodeResult r = session.run_episode(k + 1);
        sim_s += r.duration_s;
        ok += r.outcome == "success";
        std::cerr << "lockstep cameras " << (cameras ? "on" : "off") << (memq ? " (memq)" : "") << ": episode " << k + 1 << "/"
                  << episodes << " " << r.outcome << "\n";
      }
      const double wall = std::chrono::duration<double>(Steady::now() - t0).count();
      return nlohmann::json{{"simulated_s", sim_s},
                            {"wall_s", wall},
                            {"real_time_factor", sim_s / wall},
                            {"episodes", episodes},
                            {"successes", ok}};
    };
    out["cameras_off"] = session_rtf(false);
    out["cameras_on"] = session_rtf(true);
    out["cameras_off_memq"] = session_rtf(false, true);
    // Bare physics of the same scene: mj_step only, for as long as the cameras-off run simulated.
    char err[1000] = "";
    mjModel* m = mj_loadXML(shipped_scene(robot).c_str(), nullptr, err, sizeof err);
    if (!m) throw std::runtime_error(err);
    mjData* d = mj_makeData(m);
    const double sim_s = out["cameras_off"]["simulated_s"].get<double>();
    const int64_t steps = static_cast<int64_t>(sim_s / m->opt.timestep);
    const auto t0 = Steady::now();
    for (int64_t i = 0; i < steps; ++i) mj_step(m, d);
    const double wall = std::chrono::duration<double>(Steady::now() - t0).count();
    out["bare_mj_step"] = {
        {"simulated_s", sim_s}, {"wall_s", wall}, {"real_time_factor", sim_s / wall}, {"timestep_s", m->opt.timestep}};
    mj_deleteData(d);
    mj_deleteModel(m);
    std::printf("lockstep real-time factor (%s, %d episodes each)\n", robot.c_str(), episodes);
    for (const char* k : {"cameras_off", "cameras_on", "bare_mj_step", "cameras_off_memq"})
      std::printf("  %-14s %8.1f x  (%.1f s simulated in %.2f s)\n", k, out[k]["real_time_factor"].get<double>(),
                  out[k]["simulated_s"].get<double>(), out[k]["wall_s"].get<double>());
    std::printf("  target: cameras off >= 20 x\n");
    bench::write_json(json, out);
    return 0;
  });
}

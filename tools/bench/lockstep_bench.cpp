// tether-bench-lockstep: the real-time factor of the whole loop in lockstep (device-sim,
// mapper, authority, servo, MuJoCo follower, logger off), with cameras off and on, beside bare
// mj_step of the same scene model in the same run, and cameras off again on LCM's memq:// bus
// (TETHER_LOCKSTEP_BUS=memq) for what the in-process bus saves. Real-time factor = simulated s /
// wall s.
// Two bare references, each run right after every cameras-off episode: the scene at rest
// (mj_step from the model's initial state), and the physics of the very episodes the loop ran:
// every control and applied force is recorded before each mj_step and replayed bare from a copy
// of the data at each reset, and the replay must reach the loop's state bit for bit. Grasping
// costs the solver about 1.3x what the resting scene does, so only the replay says what share of
// the loop is physics.
#include <mujoco/mujoco.h>

#include <chrono>
#include <cstring>
#include <iostream>
#include <memory>
#include <vector>

#include "common/cli.hpp"
#include "common/robot/robot_description.hpp"
#include "tools/bench/bench_util.hpp"
#include "session/lockstep_session.hpp"

using Steady = std::chrono::steady_clock;

namespace {

// The inputs of every physics step of a run, per segment between resets, to replay bare.
struct PhysicsRecording {
  struct Segment {
    mjData* start = nullptr;           // the data just before the segment's first step
    std::vector<double> inputs;        // per step: ctrl (nu), qfrc_applied (nv)
    std::vector<double> qpos_at_last;  // the loop's qpos before the segment's last step
  };
  mjModel* model = nullptr;  // a copy: the session's model goes with the session
  std::vector<Segment> segments;
  ~PhysicsRecording() {
    for (auto& s : segments) mj_deleteData(s.start);
    if (model) mj_deleteModel(model);
  }
  void observe(const mjModel* m, const mjData* d, bool first_step_after_reset) {
    if (!model) model = mj_copyModel(nullptr, m);
    if (first_step_after_reset || segments.empty()) {
      segments.push_back({});
      segments.back().start = mj_makeData(model);
      mj_copyData(segments.back().start, model, d);
    }
    Segment& s = segments.back();
    s.inputs.insert(s.inputs.end(), d->ctrl, d->ctrl + model->nu);
    s.inputs.insert(s.inputs.end(), d->qfrc_applied, d->qfrc_applied + model->nv);
    s.qpos_at_last.assign(d->qpos, d->qpos + model->nq);
  }
  // Steps the physics recorded so far bare and forgets it; wall seconds of the stepping alone.
  // Adds the steps to *steps; clears *identical if a segment did not reach the loop's state exactly.
  double replay_and_clear(int64_t* steps, bool* identical) {
    if (segments.empty()) return 0;
    mjData* d = mj_makeData(model);
    const int nu = model->nu, nv = model->nv, nq = model->nq, stride = nu + nv;
    double wall = 0;
    for (const Segment& s : segments) {
      mj_copyData(d, model, s.start);
      const size_t n = s.inputs.size() / static_cast<size_t>(stride);
      const auto t0 = Steady::now();
      for (size_t k = 0; k < n; ++k) {
        const double* in = s.inputs.data() + k * static_cast<size_t>(stride);
        std::memcpy(d->ctrl, in, sizeof(double) * static_cast<size_t>(nu));
        std::memcpy(d->qfrc_applied, in + nu, sizeof(double) * static_cast<size_t>(nv));
        if (k + 1 == n && std::memcmp(d->qpos, s.qpos_at_last.data(), sizeof(double) * static_cast<size_t>(nq)) != 0)
          *identical = false;
        mj_step(model, d);
      }
      wall += std::chrono::duration<double>(Steady::now() - t0).count();
      *steps += static_cast<int64_t>(n);
    }
    mj_deleteData(d);
    for (auto& s : segments) mj_deleteData(s.start);
    segments.clear();
    return wall;
  }
};

// mj_step of the scene from its initial state (the arm settling, then at rest, the cube on the
// table) for as long as sim_s; wall seconds.
double at_rest_physics(const mjModel* m, double sim_s) {
  mjData* d = mj_makeData(m);
  const int64_t steps = static_cast<int64_t>(sim_s / m->opt.timestep);
  const auto t0 = Steady::now();
  for (int64_t i = 0; i < steps; ++i) mj_step(m, d);
  const double wall = std::chrono::duration<double>(Steady::now() - t0).count();
  mj_deleteData(d);
  return wall;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app("Lockstep real-time factor, cameras off and on, beside bare mj_step of the same model.", "tether-bench-lockstep");
  std::string robot = "arm7", json;
  int episodes = 3;
  tether::add_robot_option(app, robot);
  app.add_option("--episodes", episodes, "episodes per configuration");
  app.add_option("--json", json, "write the results here");
  return tether::run_main(app, argc, argv, [&]() -> int {
    using namespace tether;
    nlohmann::json out = {{"benchmark", "lockstep"}, {"robot", robot}};
    char err[1000] = "";
    mjModel* scene = mj_loadXML(robot_files(robot).scene.c_str(), nullptr, err, sizeof err);
    if (!scene) throw std::runtime_error(err);
    // The host is shared and its speed drifts over seconds: the bare references run right after
    // each cameras-off episode, so loop and bare see the same machine.
    struct Bare {
      double same_episodes_s = 0, at_rest_s = 0;
      int64_t steps = 0;
      bool identical = true;
    } bare;
    PhysicsRecording recording;
    auto session_rtf = [&](bool cameras, bool memq = false, bool with_bare = false) {
      if (memq) setenv("TETHER_LOCKSTEP_BUS", "memq", 1);
      Config cfg;
      SessionOptions so = SessionOptions::from(cfg, ".", robot);
      if (cameras) so.follower.cameras = {"front", "wrist"};
      LockstepSession session(so);
      unsetenv("TETHER_LOCKSTEP_BUS");
      MujocoFollower& follower = session.follower().core();
      if (with_bare)
        follower.set_step_observer(
            [&recording, &follower](const mjModel* m, const mjData* d) { recording.observe(m, d, follower.steps() == 0); });
      const double physics0 = follower.mj_step_seconds();
      double sim_s = 0, wall = 0;
      int ok = 0;
      for (int k = 0; k < episodes; ++k) {
        const auto t0 = Steady::now();
        const EpisodeResult r = session.run_episode(k + 1);
        wall += std::chrono::duration<double>(Steady::now() - t0).count();
        sim_s += r.duration_s;
        ok += r.outcome == "success";
        std::cerr << "lockstep cameras " << (cameras ? "on" : "off") << (memq ? " (memq)" : "") << ": episode " << k + 1 << "/"
                  << episodes << " " << r.outcome << "\n";
        if (with_bare) {
          bare.same_episodes_s += recording.replay_and_clear(&bare.steps, &bare.identical);
          bare.at_rest_s += at_rest_physics(scene, r.duration_s);
        }
      }
      const double physics = follower.mj_step_seconds() - physics0;
      return nlohmann::json{{"simulated_s", sim_s},         {"wall_s", wall},       {"real_time_factor", sim_s / wall},
                            {"mj_step_in_loop_s", physics}, {"episodes", episodes}, {"successes", ok}};
    };
    // The recording is on in the cameras-off run: its appends (ctrl, qfrc_applied and qpos, about
    // 40 doubles a step; not timed apart) count as loop time, which only makes the ratio harder.
    out["cameras_off"] = session_rtf(false, false, true);
    out["cameras_on"] = session_rtf(true);
    out["cameras_off_memq"] = session_rtf(false, true);
    const double sim_s = out["cameras_off"]["simulated_s"].get<double>();
    // Bare physics of the same episodes: the recorded inputs replayed, mj_step only.
    out["bare_mj_step_same_episodes"] = {{"simulated_s", sim_s},
                                         {"wall_s", bare.same_episodes_s},
                                         {"real_time_factor", sim_s / bare.same_episodes_s},
                                         {"steps", bare.steps},
                                         {"identical_to_loop", bare.identical}};
    if (!bare.identical) std::cerr << "tether-bench-lockstep: the bare replay did not reach the loop's state\n";
    // Bare physics of the scene at rest, for as long as each cameras-off episode simulated.
    out["bare_mj_step"] = {{"simulated_s", sim_s},
                           {"wall_s", bare.at_rest_s},
                           {"real_time_factor", sim_s / bare.at_rest_s},
                           {"timestep_s", scene->opt.timestep}};
    mj_deleteModel(scene);
    std::printf("lockstep real-time factor (%s, %d episodes each)\n", robot.c_str(), episodes);
    for (const char* k : {"cameras_off", "cameras_on", "bare_mj_step_same_episodes", "bare_mj_step", "cameras_off_memq"})
      std::printf("  %-27s %8.1f x  (%.1f s simulated in %.2f s)\n", k, out[k]["real_time_factor"].get<double>(),
                  out[k]["simulated_s"].get<double>(), out[k]["wall_s"].get<double>());
    const double off = out["cameras_off"]["real_time_factor"].get<double>();
    std::printf("  cameras off / bare same episodes %.2f (target >= 0.5), / scene at rest %.2f; replay %s the loop's state\n",
                off / out["bare_mj_step_same_episodes"]["real_time_factor"].get<double>(),
                off / out["bare_mj_step"]["real_time_factor"].get<double>(),
                out["bare_mj_step_same_episodes"]["identical_to_loop"].get<bool>() ? "reached" : "DID NOT reach");
    std::printf("  mj_step inside the loop: %.2f s of the cameras-off run's %.2f s\n",
                out["cameras_off"]["mj_step_in_loop_s"].get<double>(), out["cameras_off"]["wall_s"].get<double>());
    std::printf("  target: cameras off >= 20 x\n");
    bench::write_json(json, out);
    return 0;
  });
}

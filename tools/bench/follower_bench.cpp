// tether-bench-follower: figures for the MuJoCo follower, measured side by side in one run:
//  - physics: raw mj_step on the scene vs the follower core's step (gate, gravity compensation,
//    stale check, task predicate), in steps per second of wall time;
//  - rendering at WxH: render only, render + readback + JPEG encode, frames per second;
//  - CPU share of tether-follower-sim at its default rates, with and without cameras, from
//    /proc/<pid>/stat over a window of real-time running.
// Prints a table and, with --json, one JSON object.
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <fstream>
#include <iostream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <thread>

#include "common/cli.hpp"
#include "common/robot/robot_description.hpp"
#include "sim/follower/follower.hpp"
#include "sim/render/offscreen_renderer.hpp"
#include "common/data_dir.hpp"
#include "common/process_spawn.hpp"

using Clock = std::chrono::steady_clock;

namespace {

double seconds_since(Clock::time_point t0) {
  return std::chrono::duration<double>(Clock::now() - t0).count();
}

double process_cpu_seconds(pid_t pid) {
  std::ifstream in("/proc/" + std::to_string(pid) + "/stat");
  std::string s((std::istreambuf_iterator<char>(in)), {});
  std::istringstream fields(s.substr(s.rfind(')') + 2));
  std::string f;
  long utime = 0, stime = 0;
  for (int i = 3; i <= 15 && fields >> f; ++i) {
    if (i == 14) utime = std::stol(f);
    if (i == 15) stime = std::stol(f);
  }
  return static_cast<double>(utime + stime) / static_cast<double>(sysconf(_SC_CLK_TCK));
}

double cpu_share(const std::string& bin, bool cameras, double seconds, int port) {
  std::vector<std::string> args = {bin, "--lcm-url", "udpm://239.255.76.67:" + std::to_string(port) + "?ttl=0"};
  if (!cameras) args.push_back("--no-cameras");
  const pid_t pid = tether::spawn_process(args);
  std::this_thread::sleep_for(std::chrono::milliseconds(1500));  // start-up (model load, EGL) not counted
  const double c0 = process_cpu_seconds(pid);
  const auto t0 = Clock::now();
  std::this_thread::sleep_for(std::chrono::duration<double>(seconds));
  const double share = (process_cpu_seconds(pid) - c0) / seconds_since(t0);
  kill(pid, SIGTERM);
  waitpid(pid, nullptr, 0);
  return share;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app("Follower figures: physics steps/s, render fps, CPU share of tether-follower-sim.", "tether-bench-follower");
  std::string robot = "arm7", follower_bin;
  int width = 320, height = 240, frames = 60;
  double physics_seconds = 2.0, cpu_seconds = 5.0;
  bool json = false, skip_cpu = false;
  tether::add_robot_option(app, robot);
  app.add_option("--width", width);
  app.add_option("--height", height);
  app.add_option("--frames", frames, "frames per render figure");
  app.add_option("--physics-seconds", physics_seconds, "wall time per physics figure");
  app.add_option("--cpu-seconds", cpu_seconds, "real-time window per CPU-share figure");
  app.add_option("--follower-bin", follower_bin, "tether-follower-sim to measure")->default_str(TETHER_FOLLOWER_SIM_BIN);
  app.add_flag("--skip-cpu", skip_cpu, "do not run the real-time CPU-share figures");
  app.add_flag("--json", json, "print one JSON object instead of the table");
  app.set_version_flag("--version", std::string(tether::software_version()));
  return tether::run_main(app, argc, argv, [&] {
    if (follower_bin.empty()) follower_bin = TETHER_FOLLOWER_SIM_BIN;
    tether::FollowerConfig cfg;
    cfg.robot_config = tether::robot_files(robot).config;
    cfg.scene = tether::robot_files(robot).scene;
    nlohmann::json out;
    out["robot"] = robot;
    auto progress = [&](const std::string& what) {
      if (!json) std::cerr << "bench: " << what << "...\n";
    };

    progress("physics");
    tether::MujocoFollower f(cfg);
    mjData* raw = mj_makeData(f.model());
    mj_copyData(raw, f.model(), f.data());
    auto t0 = Clock::now();
    int64_t raw_steps = 0;
    while (seconds_since(t0) < physics_seconds) {
      for (int i = 0; i < 1000; ++i) mj_step(f.model(), raw);
      raw_steps += 1000;
    }
    const double raw_rate = static_cast<double>(raw_steps) / seconds_since(t0);
    mj_deleteData(raw);
    t0 = Clock::now();
    tether::Micros now = 0;
    while (seconds_since(t0) < physics_seconds) {
      now += 1'000'000;
      f.advance_to(now);
    }
    const double core_rate = static_cast<double>(f.steps()) / seconds_since(t0);
    out["physics_steps_per_s"] = {{"raw_mj_step", raw_rate}, {"follower_core", core_rate}};

    progress("rendering");
    tether::OffscreenRenderer r(f.model(), width, height);
    tether::RenderedImage img;
    r.render(f.model(), f.data(), "front", img);  // warm-up
    t0 = Clock::now();
    for (int i = 0; i < frames; ++i) r.render(f.model(), f.data(), "front", img);
    const double render_fps = frames / seconds_since(t0);
    size_t jpeg_bytes = 0;
    t0 = Clock::now();
    for (int i = 0; i < frames; ++i) {
      r.render(f.model(), f.data(), "front", img);
      jpeg_bytes = tether::encode_image(img, "jpeg", 85).size();
    }
    const double jpeg_fps = frames / seconds_since(t0);
    out["render"] = {{"width", width},
                     {"height", height},
                     {"render_readback_fps", render_fps},
                     {"render_readback_jpeg_fps", jpeg_fps},
                     {"jpeg_bytes", jpeg_bytes}};

    if (!skip_cpu) {
      progress("CPU share of tether-follower-sim, cameras off");
      const double off = cpu_share(follower_bin, false, cpu_seconds, 7696);
      progress("CPU share of tether-follower-sim, 2 cameras at 15 Hz");
      const double on = cpu_share(follower_bin, true, cpu_seconds, 7697);
      out["cpu_share_of_one_core"] = {
          {"no_cameras", off}, {"two_cameras_15hz", on}, {"rates", "state 500 Hz, task 50 Hz, physics 1 kHz"}};
    }
    if (json) {
      std::cout << out.dump(2) << "\n";
      return 0;
    }
    std::printf("follower bench (%s scene, one run, same machine)\n", robot.c_str());
    std::printf("  physics   raw mj_step         %10.0f steps/s\n", raw_rate);
    std::printf("  physics   follower core step  %10.0f steps/s  (%.1fx real time at 1 kHz)\n", core_rate, core_rate / 1000);
    std::printf("  render    %dx%d readback      %10.1f fps\n", width, height, render_fps);
    std::printf("  render    + JPEG q85          %10.1f fps  (%zu bytes/frame)\n", jpeg_fps, jpeg_bytes);
    if (!skip_cpu) {
      std::printf("  CPU       follower-sim, no cameras   %5.1f %% of one core\n",
                  100 * out["cpu_share_of_one_core"]["no_cameras"].get<double>());
      std::printf("  CPU       follower-sim, 2 cams 15 Hz %5.1f %% of one core\n",
                  100 * out["cpu_share_of_one_core"]["two_cameras_15hz"].get<double>());
    }
    return 0;
  });
}

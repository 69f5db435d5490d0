// tether-bench-step: what makes the follower slow to reach a step of the target. The step rig
// (session/step_rig.hpp: a TCP step through the servo and the MuJoCo follower in lockstep) runs
// with the shipped servo, then with one limit relaxed at a time, then with all of them relaxed;
// per run the 50 % / 90 % times of the servo's commanded TCP and of the follower's TCP, the
// follower's lag behind its command, and the share of the step's commands each limit bit was set
// in. The limit whose relaxation shortens the command's 90 % time most is what shapes the step.
#include <iostream>

#include "common/cli.hpp"
#include "session/step_rig.hpp"
#include "tools/bench/bench_util.hpp"
#include "tools/plot/plot.hpp"

namespace {

struct Variant {
  std::string name, what;
  std::function<void(tether::SessionOptions&)> tweak;
};

std::vector<Variant> variants() {
  using tether::SessionOptions;
  auto gains = [](SessionOptions& o) {
    o.servo.servo.linear_gain *= 4;
    o.servo.servo.angular_gain *= 4;
  };
  auto caps = [](SessionOptions& o) {
    o.servo.servo.max_linear_m_s *= 4;
    o.servo.servo.max_angular_rad_s *= 4;
  };
  auto accel = [](SessionOptions& o) { o.servo.servo.max_joint_accel_rad_s2 *= 10; };
  auto no_collision = [](SessionOptions& o) {
    o.servo.scene = "";
    o.servo.self_collision = false;
  };
  return {
      {"shipped", "the shipped servo", {}},
      {"gain_x4", "servo.linear_gain / angular_gain x4 (32 /s)", gains},
      {"tcp_speed_x4", "servo.max_linear_m_s / max_angular_rad_s x4 (2 m/s)", caps},
      {"accel_x10", "servo.max_joint_accel_rad_s2 x10 (100 rad/s^2)", accel},
      {"no_ramp", "servo.ramp_time_s = 0 (the step starts after the ramp anyway)",
       [](SessionOptions& o) { o.servo.servo.ramp_time_s = 0; }},
      {"no_collision", "no scene, no self-collision", no_collision},
      {"gain_and_speed", "gain x4 and TCP speed x4", [=](SessionOptions& o) { gains(o), caps(o); }},
      {"all_relaxed",
       "gain x4, TCP speed x4, acceleration x10, no collision: what is left is the joint velocity "
       "limits and the follower",
       [=](SessionOptions& o) { gains(o), caps(o), accel(o), no_collision(o); }},
  };
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app("The step response broken down by limit: one limit relaxed at a time.", "tether-bench-step");
  std::string robot = "arm7", json, png;
  double step_m = 0.08, rate_hz = 90;
  app.add_option("--robot", robot, "arm7 or arm6");
  app.add_option("--step-m", step_m, "the step along the base y axis [m]");
  app.add_option("--rate-hz", rate_hz, "target rate [Hz]");
  app.add_option("--json", json, "write the results here");
  app.add_option("--png", png, "plot the progress curves (shipped and all relaxed) here");
  return tether::run_main(app, argc, argv, [&]() -> int {
    using namespace tether;
    nlohmann::json out = {{"benchmark", "step"}, {"robot", robot}, {"step_m", step_m}, {"rate_hz", rate_hz}, {"runs", {}}};
    std::printf("%.0f mm step along y, %s, targets at %.0f Hz: 50 %% / 90 %% times [ms]\n", step_m * 1e3, robot.c_str(), rate_hz);
    std::printf("%-16s %15s %15s %9s  %s\n", "variant", "command 50/90", "follower 50/90", "lag 90",
                "limits set (share of the step's commands)");
    std::vector<plot::Series> curves;
    for (const auto& v : variants()) {
      StepRigOptions o;
      o.robot = robot;
      o.device_rate_hz = rate_hz;
      o.step = Eigen::Vector3d(0, step_m, 0);
      o.tweak = v.tweak;
      const StepResponse r = run_target_step(o);
      std::string limits;
      nlohmann::json shares = nlohmann::json::object();
      for (int bit = 0; bit < 10; ++bit) {
        const double share = r.limit_share[static_cast<size_t>(bit)];
        shares[limit_bit_name(bit)] = share;
        if (share >= 0.01)
          limits +=
              std::string(limits.empty() ? "" : ", ") + limit_bit_name(bit) + " " + std::to_string(int(share * 100 + 0.5)) + " %";
      }
      std::printf("%-16s %7.0f / %5.0f %7.0f / %5.0f %9.0f  %s\n", v.name.c_str(), r.command_t50_s * 1e3, r.command_t90_s * 1e3,
                  r.state_t50_s * 1e3, r.state_t90_s * 1e3, (r.state_t90_s - r.command_t90_s) * 1e3,
                  limits.empty() ? "none" : limits.c_str());
      out["runs"].push_back({{"variant", v.name},
                             {"what", v.what},
                             {"command_t50_ms", r.command_t50_s * 1e3},
                             {"command_t90_ms", r.command_t90_s * 1e3},
                             {"state_t50_ms", r.state_t50_s * 1e3},
                             {"state_t90_ms", r.state_t90_s * 1e3},
                             {"follower_lag_t90_ms", (r.state_t90_s - r.command_t90_s) * 1e3},
                             {"overshoot_mm", r.overshoot_m * 1e3},
                             {"final_error_mm", r.final_error_m * 1e3},
                             {"limit_share", shares},
                             {"collision_pair", r.collision_pair},
                             {"collision_min_distance_mm", r.collision_min_distance_m * 1e3}});
      if (!r.collision_pair.empty())
        std::printf("%-16s collision slowed for %s (closest %.1f mm)\n", "", r.collision_pair.c_str(),
                    r.collision_min_distance_m * 1e3);
      if (v.name == "shipped" || v.name == "all_relaxed") {
        curves.push_back({v.name + ": command", r.command.t_s, r.command.progress});
        curves.push_back({v.name + ": follower", r.state.t_s, r.state.progress});
      }
    }
    if (!png.empty()) {
      plot::timeline_png(png,
                         "Step response: progress along an " + std::to_string(int(step_m * 1e3)) + " mm step (" + robot + ")",
                         "time since the step [s]", "progress (1 = goal)", curves);
      std::printf("plot: %s\n", png.c_str());
    }
    bench::write_json(json, out);
    return 0;
  });
}

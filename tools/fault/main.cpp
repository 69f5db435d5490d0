// tether-fault: runs a fault scenario (deploy/faults/*.toml) and prints PASS/FAIL per check.
//   tether-fault run deploy/faults/authority-drill.toml                 # lockstep (deterministic)
//   tether-fault run deploy/faults/authority-drill.toml --live --deploy deploy/drill.toml
//   tether-fault list
//   tether-fault flood --channel TETHER_COMMAND --rate 20000 --seconds 1 [--seal wrong_key|none] [--lcm-url U]
#include <chrono>
#include <filesystem>
#include <thread>
#include <fstream>
#include <iostream>

#include "common/channels.hpp"
#include "common/cli.hpp"
#include "common/robot/robot_description.hpp"
#include "common/runtime.hpp"
#include "common/seal.hpp"
#include "services/supervisor/deploy_file.hpp"
#include "tools/fault/run.hpp"
#include "common/data_dir.hpp"

namespace fs = std::filesystem;

namespace {
// A forger in its own process: copies of a plausible 7-joint command, each sealed with a key
// that is not the bus key (or sent plain), at a fixed rate. The live bad-MAC drill runs it
// beside a scenario so the drill's own relay and judge are not the ones flooded.
int flood(const std::string& url, const std::string& channel, double rate_hz, double seconds, const std::string& seal) {
  auto lcm = tether::open_lcm(url.empty() ? tether::default_lcm_url() : url);
  tether::joint_command_t c{};
  c.owner = "servo@forger";
  c.mode = tether::joint_command_t::MODE_POSITION;
  c.authority_state = tether::authority_t::STATE_ACTIVE;
  c.num_joints = 7;
  for (int i = 0; i < 7; ++i) c.joint_names.push_back("joint" + std::to_string(i + 1));
  c.position.assign(7, 0.3);
  c.velocity.assign(7, 0.0);
  std::vector<uint8_t> inner, wire;
  tether::SystemClock clock;
  tether::Sealer forger(tether::Keyring::from_keys({tether::random_bus_key(1)}), "servo@forger", 1);
  const auto period = std::chrono::nanoseconds(static_cast<int64_t>(1e9 / rate_hz));
  const auto start = std::chrono::steady_clock::now();
  const auto end = start + std::chrono::duration_cast<std::chrono::nanoseconds>(std::chrono::duration<double>(seconds));
  int64_t sent = 0;
  for (auto next = start; next < end; next += period) {
    std::this_thread::sleep_until(next);
    c.seq = ++sent;
    c.trace.utime_command = clock.now_us();
    tether::encode_into(c, inner);
    if (seal == "none") {
      lcm->publish(channel, inner.data(), static_cast<unsigned>(inner.size()));
    } else {
      forger.seal(channel, inner.data(), inner.size(), clock.now_us(), wire);
      lcm->publish(channel, wire.data(), static_cast<unsigned>(wire.size()));
    }
  }
  const double took = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  std::cout << "flood: " << sent << " messages on " << channel << " in " << took << " s (" << sent / took << " msg/s, seal "
            << seal << ")\n";
  return 0;
}
}  // namespace

int main(int argc, char** argv) {
  CLI::App app("Fault drills: timed faults against the running loop, with expected authority transitions.", "tether-fault");
  app.require_subcommand(1);
  std::string scenario, json_out, deploy_file, socket, lcm_url, log_dir, dir;
  bool live = false;
  auto* run = app.add_subcommand("run", "run one scenario; exit 1 on any FAIL");
  run->add_option("scenario", scenario, "a scenario file, or the name of a shipped one (tether-fault list)")->required();
  run->add_flag("--live", live, "against a running supervised deploy over UDP (default: lockstep, in this process)");
  run->add_option("--deploy", deploy_file, "live: the supervisor's deploy file (for its control socket)");
  run->add_option("--socket", socket, "live: the supervisor's control socket");
  run->add_option("--lcm-url", lcm_url, "live: the bus (default: $TETHER_LCM_URL or the Tether bus)");
  run->add_option("--log-dir", log_dir, "lockstep: record the drill there with tether-logger");
  run->add_option("--json", json_out, "write the report as JSON");
  std::string robot;
  tether::add_robot_option(*run, robot, "lockstep: the robot instead of the scenario's scenario.robot");
  std::string flood_channel = tether::channel::kCommand, seal = "wrong_key";
  double rate_hz = 20000, seconds = 1;
  auto* fl = app.add_subcommand("flood", "live: forged commands at a rate from this process (the bad-MAC drill's forger)");
  fl->add_option("--channel", flood_channel, "channel to flood");
  fl->add_option("--rate", rate_hz, "messages per second")->check(CLI::Range(1.0, 1e6));
  fl->add_option("--seconds", seconds, "how long")->check(CLI::Range(0.01, 600.0));
  fl->add_option("--seal", seal, "wrong_key: sealed with a key that is not the bus key; none: plain")
      ->check(CLI::IsMember({"wrong_key", "none"}));
  fl->add_option("--lcm-url", lcm_url, "the bus (default: $TETHER_LCM_URL or the Tether bus)");
  auto* list = app.add_subcommand("list", "list the shipped scenarios");
  list->add_option("dir", dir, "folder of scenarios (default: the shipped ones, <data>/deploy/faults)");
  return tether::run_main(app, argc, argv, [&]() -> int {
    if (*fl) return flood(lcm_url, flood_channel, rate_hz, seconds, seal);
    if (dir.empty()) dir = tether::data_path("deploy/faults");
    // A shipped scenario by name: "operator-stop" is <data>/deploy/faults/operator-stop.toml.
    if (*run && !fs::exists(scenario) && scenario.find('/') == std::string::npos) {
      const fs::path shipped = fs::path(dir) / (fs::path(scenario).extension() == ".toml" ? scenario : scenario + ".toml");
      if (fs::exists(shipped)) scenario = shipped.string();
    }
    if (*run && !fs::exists(scenario))
      throw std::runtime_error(scenario + ": no such scenario file or shipped scenario (tether-fault list)");
    if (*list) {
      std::vector<fs::path> files;
      for (const auto& e : fs::directory_iterator(dir))
        if (e.path().extension() == ".toml") files.push_back(e.path());
      std::sort(files.begin(), files.end());
      for (const auto& f : files) {
        tether::Config cfg = tether::Config::load_file(f.string());
        const tether::Scenario sc = tether::load_scenario(cfg);
        std::cout << f.filename().string() << ": " << sc.description << " (" << sc.steps.size() << " steps, " << sc.duration_s
                  << " s)\n";
      }
      return 0;
    }
    if (live && socket.empty() && !deploy_file.empty()) {
      tether::DeployOverrides ov;
      ov.log_dir = "/tmp/unused";
      socket = tether::load_deploy_file(deploy_file, ov).control_socket;
    }
    tether::LockstepRunOptions lo;
    lo.log_dir = log_dir;
    lo.robot = robot;
    if (live && !robot.empty())
      throw std::runtime_error("--robot is for lockstep runs: live, the deploy file's services name the robot");
    const tether::FaultReport rep =
        live ? tether::run_scenario_live(scenario, {lcm_url, socket}) : tether::run_scenario_lockstep(scenario, lo);
    std::cout << rep.table();
    if (!json_out.empty()) std::ofstream(json_out) << rep.json() << "\n";
    return rep.pass() ? 0 : 1;
  });
}

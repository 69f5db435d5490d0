// tether-fault: runs a fault scenario (deploy/faults/*.toml) and prints PASS/FAIL per check.
//   tether-fault run deploy/faults/authority-drill.toml                 # lockstep (deterministic)
//   tether-fault run deploy/faults/authority-drill.toml --live --deploy deploy/drill.toml
//   tether-fault list
#include <filesystem>
#include <fstream>
#include <iostream>

#include "common/channels.hpp"
#include "common/cli.hpp"
#include "common/runtime.hpp"
#include "services/supervisor/deploy_file.hpp"
#include "tools/fault/run.hpp"

namespace fs = std::filesystem;

int main(int argc, char** argv) {
  CLI::App app("Fault drills: timed faults against the running loop, with expected authority transitions.", "tether-fault");
  app.require_subcommand(1);
  std::string scenario, json_out, deploy_file, socket, lcm_url, log_dir, dir = std::string(TETHER_SOURCE_DIR) + "/deploy/faults";
  bool live = false;
  auto* run = app.add_subcommand("run", "run one scenario; exit 1 on any FAIL");
  run->add_option("scenario", scenario, "deploy/faults/*.toml")->required()->check(CLI::ExistingFile);
  run->add_flag("--live", live, "against a running supervised deploy over UDP (default: lockstep, in this process)");
  run->add_option("--deploy", deploy_file, "live: the supervisor's deploy file (for its control socket)");
  run->add_option("--socket", socket, "live: the supervisor's control socket");
  run->add_option("--lcm-url", lcm_url, "live: the bus (default: $TETHER_LCM_URL or the Tether bus)");
  run->add_option("--log-dir", log_dir, "lockstep: record the drill there with tether-logger");
  run->add_option("--json", json_out, "write the report as JSON");
  auto* list = app.add_subcommand("list", "list the shipped scenarios");
  list->add_option("dir", dir, "folder of scenarios");
  return tether::run_main(app, argc, argv, [&]() -> int {
    if (*list) {
      std::vector<fs::path> files;
      for (const auto& e : fs::directory_iterator(dir))
        if (e.path().extension() == ".toml") files.push_back(e.path());
      std::sort(files.begin(), files.end());
      for (const auto& f : files) {
        tether::Config cfg = tether::Config::load_file(f.string());
        const tether::Scenario sc = tether::load_scenario(cfg);
        std::cout << f.filename().string() << ": " << sc.description << " (" << sc.steps.size() << " steps, " << sc.duration_s << " s)\n";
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
    const tether::FaultReport rep = live ? tether::run_scenario_live(scenario, {lcm_url, socket}) : tether::run_scenario_lockstep(scenario, lo);
    std::cout << rep.table();
    if (!json_out.empty()) std::ofstream(json_out) << rep.json() << "\n";
    return rep.pass() ? 0 : 1;
  });
}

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
#include "tools/fault/process_control.hpp"

namespace fs = std::filesystem;

namespace {

std::vector<std::string> kSessionSections = {"authority", "mapper", "servo", "follower_sim", "device_sim", "operator", "logger", "session"};

tether::FaultReport run_lockstep(const std::string& path, const std::string& log_dir) {
  tether::Config cfg = tether::Config::load_file(path);
  tether::Scenario sc = tether::load_scenario(cfg);
  tether::SessionOptions so = tether::SessionOptions::from(cfg, fs::path(path).parent_path().string(), sc.robot);
  tether::accept_other_service_sections(cfg, {"scenario", "step", "expect"});
  cfg.finish();
  so.device.channel = tether::channel::kDeviceUpstream;  // through the relay
  so.log_dir = log_dir;
  so.session_id = "fault-" + sc.name;
  tether::LockstepProcessControl pc;
  tether::FaultRunner runner(sc, pc);
  tether::LockstepSession session(so, {&runner});
  pc.attach(session);
  session.lockstep().run_for(tether::from_seconds(sc.duration_s + 1));
  session.sync_log();
  return tether::judge(sc, runner.observations(), 0, "lockstep");
}

tether::FaultReport run_live(const std::string& path, const std::string& url, const std::string& socket) {
  tether::Config cfg = tether::Config::load_file(path);
  tether::Scenario sc = tether::load_scenario(cfg);
  // Service sections configure the lockstep session only; live, the deploy's config rules.
  tether::accept_other_service_sections(cfg, {"scenario", "step", "expect"});
  cfg.finish();
  tether::LiveProcessControl pc(socket);
  tether::FaultRunner runner(sc, pc);
  runner.set_wait_for_loop(true);
  tether::RealtimeOptions rt;
  if (!url.empty()) rt.lcm_url = url;
  const int rc = tether::run_realtime(runner, rt);
  if (!runner.started()) throw std::runtime_error("the scenario never started (exit " + std::to_string(rc) + ")");
  return tether::judge(sc, runner.observations(), 50'000, "live");
}

}  // namespace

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
    const tether::FaultReport rep = live ? run_live(scenario, lcm_url, socket) : run_lockstep(scenario, log_dir);
    std::cout << rep.table();
    if (!json_out.empty()) std::ofstream(json_out) << rep.json() << "\n";
    return rep.pass() ? 0 : 1;
  });
}

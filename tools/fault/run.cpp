#include "tools/fault/run.hpp"

#include <filesystem>

#include "common/channels.hpp"
#include "common/config.hpp"
#include "common/runtime.hpp"
#include "tools/fault/process_control.hpp"

namespace tether {

FaultReport run_scenario_lockstep(const std::string& path, const LockstepRunOptions& options) {
  Config cfg = Config::load_file(path);
  Scenario sc = load_scenario(cfg);
  if (!options.robot.empty()) sc.robot = options.robot;
  SessionOptions so = SessionOptions::from(cfg, std::filesystem::path(path).parent_path().string(), sc.robot);
  accept_other_service_sections(cfg, {"scenario", "step", "expect"});
  cfg.finish();
  so.device.channel = channel::kDeviceUpstream;  // through the relay
  so.log_dir = options.log_dir;
  so.session_id = "fault-" + sc.name;
  if (options.customize) options.customize(so);
  LockstepProcessControl pc;
  FaultRunner runner(sc, pc);
  LockstepSession session(so, {&runner});
  pc.attach(session);
  session.lockstep().run_for(from_seconds(sc.duration_s + 1));
  session.sync_log();
  return judge(sc, runner.observations(), 0, "lockstep");
}

FaultReport run_scenario_live(const std::string& path, const LiveRunOptions& options) {
  Config cfg = Config::load_file(path);
  Scenario sc = load_scenario(cfg);
  // Service sections configure the lockstep session only; live, the deploy's config rules.
  accept_other_service_sections(cfg, {"scenario", "step", "expect"});
  cfg.finish();
  LiveProcessControl pc(options.control_socket);
  FaultRunner runner(sc, pc);
  runner.set_wait_for_loop(true);
  RealtimeOptions rt;
  if (!options.lcm_url.empty()) rt.lcm_url = options.lcm_url;
  const int rc = run_realtime(runner, rt);
  if (!runner.started()) throw std::runtime_error("the scenario never started (exit " + std::to_string(rc) + ")");
  // 50 ms for a revoke to reach the servo over the bus; 50 ms more for every time budget (a
  // device fault crosses the bus four times: fault event, upstream sample, relayed sample,
  // watchdog event).
  return judge(sc, runner.observations(), 50'000, "live", 50'000);
}

}  // namespace tether

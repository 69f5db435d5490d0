#pragma once
// Running a scenario file: in lockstep (the whole loop in this process, deterministic) or live
// (against a supervised deploy on a UDP bus). Both judge with the same rules.
#include <functional>
#include <string>

#include "tools/fault/fault_runner.hpp"
#include "session/lockstep_session.hpp"

namespace tether {

struct LockstepRunOptions {
  std::string log_dir;                             // record the drill with tether-logger ("" = no)
  std::string robot;                               // the robot ("" = the scenario's scenario.robot)
  std::function<void(SessionOptions&)> customize;  // tests: e.g. a broken watchdog
};
FaultReport run_scenario_lockstep(const std::string& path, const LockstepRunOptions& options = {});

struct LiveRunOptions {
  std::string lcm_url;         // "" = default_lcm_url()
  std::string control_socket;  // the supervisor's (for restart_service)
};
FaultReport run_scenario_live(const std::string& path, const LiveRunOptions& options);

}  // namespace tether

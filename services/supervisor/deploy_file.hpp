#pragma once
// A deploy file (deploy/*.toml): the services tether-supervisor runs, in start order, with how to
// start, watch, restart and stop each. Every key, its default and unit is in services/supervisor/README.md
// ("tether-supervisor"). ${name} in strings expands from [vars], the command line (--var) and
// the built-ins build, source, deploy_dir, log_dir, lcm_url; an argument that expands to ""
// is dropped (so a var can switch a flag off).
#include <csignal>
#include <map>
#include <string>
#include <vector>

namespace tether {

enum class RestartPolicy { kNever, kOnFailure, kAlways };
const char* restart_policy_name(RestartPolicy p);

struct ServiceSpec {
  std::string name;
  std::string command;  // executable path (after ${} expansion)
  std::vector<std::string> args;
  std::map<std::string, std::string> env;  // added to the supervisor's environment
  std::vector<std::string> depends_on;     // started only once these are ready
  std::string readiness = "heartbeat";     // heartbeat (first TETHER_HEARTBEAT) | started
  std::string heartbeat_service;           // the name in its heartbeats (default: name)
  RestartPolicy restart = RestartPolicy::kOnFailure;
  double backoff_s = 0.5;            // [s] first restart delay, doubled per restart in the window
  double backoff_max_s = 8;          // [s]
  int max_restarts = 5;              // restarts allowed within restart_window_s; then FAILED
  double restart_window_s = 60;      // [s]
  double heartbeat_timeout_s = 2.0;  // [s] silent this long after readiness: hung, SIGKILL (0 = off)
  double ready_timeout_s = 15;       // [s] no first heartbeat this long after start: hung
  int stop_signal = SIGINT;
  double stop_timeout_s = 5;         // [s] after stop_signal, then SIGKILL
  bool required_for_motion = false;  // losing it revokes motion (tether-authority)
  bool job = false;                  // a finite task; with stop_when = "jobs_done" the run ends with it
};

struct DeployFile {
  std::string path, dir, name;
  std::string log_dir;               // service logs (<service>.log) and anything ${log_dir} names
  std::string control_socket;        // Unix socket for `tether-supervisor ctl`
  std::string stop_when = "signal";  // signal | jobs_done
  double status_period_s = 1.0;      // [s] TETHER_PROCESS period (and on every change)
  std::vector<ServiceSpec> services;
  std::map<std::string, std::string> vars;  // after expansion, for the record

  const ServiceSpec* find(const std::string& name) const;
};

struct DeployOverrides {
  std::map<std::string, std::string> vars;  // --var name=value
  std::string build_dir, log_dir, lcm_url, control_socket;
};

// Throws ConfigError with file:line and key on anything wrong: unknown keys, a missing command,
// an unknown dependency or a dependency cycle, duplicate names, an unknown ${var}, a motion-path
// stage that is not required_for_motion.
DeployFile load_deploy_file(const std::string& path, const DeployOverrides& overrides);

// Whether a command runs a stage between the device and the follower (or the authority): such a
// service must be required_for_motion, so its restart revokes and needs a new ACK. A deploy file
// that lists one without it is refused.
bool is_motion_path_binary(const std::string& command);

// "SIGINT" / "INT" / "2" -> the number; throws std::invalid_argument.
int parse_signal(const std::string& s);
std::string signal_name(int sig);

// Default control socket for a deploy name: $XDG_RUNTIME_DIR or /tmp, per user.
std::string default_control_socket(const std::string& deploy_name);

}  // namespace tether

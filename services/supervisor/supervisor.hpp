#pragma once
// The supervisor core: the life of every service of a deploy file, decided from events (spawned,
// exited, heartbeat seen, operator command) and time. Pure: it never forks, signals or reads a
// clock; it returns the actions for the host (supervisor_host) to carry out.
//
//   STOPPED --(wanted, dependencies ready)--> STARTING --(first heartbeat / started)--> RUNNING
//   RUNNING/STARTING --(exit)--> RESTARTING (backoff) | EXITED (clean, or policy never) | FAILED (limit)
//   RUNNING --(no heartbeat for heartbeat_timeout_s: hung)--> SIGKILL, then as an exit
//   any --(stop)--> stop_signal, SIGKILL after stop_timeout_s --> STOPPED
// Stopping everything goes in reverse start order, one service at a time.
#include <sys/types.h>

#include <cstdint>
#include <deque>
#include <string>
#include <vector>

#include <tether/all_types.hpp>

#include "common/clock.hpp"
#include "common/wire_names.hpp"
#include "services/supervisor/deploy_file.hpp"

namespace tether {

struct SupervisorAction {
  enum class Kind { kStart, kSignal };
  Kind kind;
  std::string service;
  int signal = 0;  // kSignal
};

struct ServiceStatus {
  const ServiceSpec* spec = nullptr;
  int8_t state = process_status_t::STATE_STOPPED;
  std::string reason = "not started";
  pid_t pid = 0;
  bool ready = false;
  int32_t restarts = 0;
  int32_t exit_code = 0;
  Micros started_us = 0, last_heartbeat_us = -1;
  std::string instance;  // from its heartbeats
};

// TETHER_PROCESS_V2 for a service at `now` (seq left 0; CPU and RSS are the host's to fill).
// STARTING or RUNNING: a process exists for the service.
bool process_is_up(int8_t state);

process_status_v2_t status_message(const ServiceStatus& s, Micros now, const std::string& log_path);
// The same as a TETHER_PROCESS (v1) message.
process_status_t status_v1(const process_status_v2_t& v2);

class Supervisor {
 public:
  explicit Supervisor(const DeployFile& deploy);

  void start_all(Micros now);
  // Stops everything in reverse order (also what SIGINT/SIGTERM and a finished job do).
  void stop_all(Micros now, const std::string& why);
  // list | start S | stop S | restart S | stop-all -> a reply (first line "ok ..." or "error ...").
  std::string command(const std::string& line, Micros now);

  void on_spawned(const std::string& service, pid_t pid, Micros now);
  void on_spawn_failed(const std::string& service, const std::string& why, Micros now);
  // exit_code: the code, or -signal when killed. Unknown pids are ignored.
  void on_exit(pid_t pid, int exit_code, Micros now);
  // A heartbeat from a process of ours (pid must match a running service; 0 in tests = any).
  // A service started through a wrapper that forks (tether-timens) heartbeats with the child's
  // pid: the node passes the parent's when the child's is not one of ours (spawned()).
  bool spawned(pid_t pid) const {
    for (const auto& s : services_)
      if (pid > 0 && s.pid == pid) return true;
    return false;
  }
  void on_heartbeat(const std::string& heartbeat_service, const std::string& instance, int32_t pid, Micros now);

  // What to do now: starts whose time has come, kills of hung services, stop escalation.
  std::vector<SupervisorAction> poll(Micros now);

  const std::vector<ServiceStatus>& services() const { return services_; }
  const ServiceStatus* find(const std::string& name) const;
  // Anything whose state changed since the last call (for TETHER_PROCESS "on change").
  std::vector<std::string> take_changed();
  // One line per event ("servo exited (code -9): restarting in 0.50 s").
  std::vector<std::string> take_events();

  bool stopping() const { return stopping_all_; }
  const std::string& stop_reason() const { return stop_reason_; }  // what stop_all was given
  bool all_down() const;
  // With jobs: all of them have exited; *code is the first non-zero exit (or 0).
  bool jobs_done(int* code) const;
  std::string table(Micros now) const;  // the live status table

 private:
  struct Runtime {
    bool wanted = false;  // should be up
    bool stop_sent = false, kill_sent = false, hang_kill = false;
    Micros stop_deadline = 0, restart_at = -1;
    std::deque<Micros> recent_restarts;
  };
  ServiceStatus* lookup(const std::string& name);
  void set_state(size_t i, int8_t state, const std::string& reason);
  void request_stop(size_t i, Micros now, std::vector<SupervisorAction>& out);
  bool deps_ready(size_t i) const;

  std::vector<ServiceStatus> services_;
  std::vector<Runtime> rt_;
  std::vector<std::string> changed_, events_;
  bool stopping_all_ = false;
  std::string stop_reason_;
  std::vector<std::string> restart_after_stop_;  // "restart S" = stop, then start again
};

}  // namespace tether

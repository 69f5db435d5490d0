#pragma once
// The one way Tether starts a process: the supervisor's services, the benchmarks' stacks and the
// tests' binaries all go through spawn_process (posix_spawn). A child never inherits a descriptor
// of its parent beyond stdin/stdout/stderr: LCM opens its sockets without CLOEXEC, and a child
// holding the parent's receive socket would share its queue and any socket filter on it.
#include <sys/types.h>

#include <optional>
#include <string>
#include <vector>

namespace tether {

struct SpawnOptions {
  std::string log_path;                                 // stdout and stderr appended here; "" = inherited
  bool stdin_from_dev_null = false;                     // else inherited
  std::optional<std::vector<std::string>> environment;  // "KEY=value" entries; nullopt = the parent's
  bool own_process_group = false;                       // the child leads a new group (signal it as -pid)
  bool default_signals = false;  // SIGINT, SIGTERM, SIGPIPE, SIGCHLD, SIGHUP at their defaults, nothing blocked
};

// Starts argv[0] (a path) with argv; throws std::runtime_error("<argv[0]>: <reason>").
pid_t spawn_process(const std::vector<std::string>& argv, const SpawnOptions& options = {});

// Waits up to timeout_ms: the exit code, or -signal when it was killed by one; after the timeout
// the process is killed with SIGKILL and reaped, and kTimedOut returned.
inline constexpr int kTimedOut = -1000;
int wait_exit(pid_t pid, int timeout_ms);

// Sends sig, then waits as wait_exit does; a process that had to be killed returns -SIGKILL.
int stop_process(pid_t pid, int timeout_ms, int sig);

}  // namespace tether

#pragma once
// The supervisor's hands: spawning a service in its own process group with its output in a log
// file, signalling it, reaping exits, and reading its CPU time and memory from /proc. Plus the
// control socket (`tether-supervisor ctl`): one line in, a reply out, per connection.
#include <sys/types.h>

#include <cstdint>
#include <map>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "services/supervisor/deploy_file.hpp"

namespace tether {

class ProcessHost {
 public:
  // Starts spec.command with spec.args; stdout and stderr appended to log_path; stdin /dev/null;
  // its own process group (a terminal's Ctrl-C reaches only the supervisor, which stops the
  // services in order); TETHER_LCM_URL set when lcm_url is not empty. Throws std::runtime_error.
  // TETHER_BUS_KEY is set to key_file when it is not empty (the supervisor hands every service
  // the bus key path; a service's own env entry still wins).
  pid_t spawn(const ServiceSpec& spec, const std::string& log_path, const std::string& lcm_url, const std::string& key_file = {});
  // Signals the service's whole process group (a shell wrapper and its child alike).
  void signal(pid_t pid, int sig);
  // Every child that exited since the last call: (pid, code or -signal).
  std::vector<std::pair<pid_t, int>> reap();

  struct Usage {
    double cpu_s = 0;  // user + system CPU time so far
    int64_t rss_bytes = 0;
  };
  static std::optional<Usage> usage(pid_t pid);
  // The parent of pid (/proc/PID/stat), or 0 when it cannot be read.
  static pid_t parent(pid_t pid);
};

class ControlServer {
 public:
  explicit ControlServer(const std::string& path);  // throws when the socket cannot be bound
  ~ControlServer();
  ControlServer(const ControlServer&) = delete;
  ControlServer& operator=(const ControlServer&) = delete;
  int fd() const { return fd_; }
  // Accepts pending connections; for each, reads one line and writes handler(line) back.
  template <class F>
  void serve(F&& handler) {
    std::string line;
    while (int c = accept_line(line)) {
      if (c < 0) continue;
      reply(handler(line));
    }
  }
  const std::string& path() const { return path_; }

 private:
  int accept_line(std::string& line);  // 0: nothing pending; -1: bad connection; 1: line read
  void reply(const std::string& text);
  std::string path_;
  int fd_ = -1, client_ = -1;
};

// Sends one command to a running supervisor and returns its reply; throws when none answers.
std::string control_request(const std::string& socket_path, const std::string& line, int timeout_ms = 5000);

}  // namespace tether

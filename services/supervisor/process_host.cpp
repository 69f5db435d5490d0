#include "services/supervisor/process_host.hpp"

#include "common/process_spawn.hpp"

#include <poll.h>
#include <signal.h>
#include <sys/socket.h>
#include <sys/un.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <fstream>
#include <sstream>
#include <stdexcept>

extern char** environ;

namespace tether {

pid_t ProcessHost::spawn(const ServiceSpec& spec, const std::string& log_path, const std::string& lcm_url,
                         const std::string& key_file) {
  std::vector<std::string> env_strings;
  for (char** e = environ; *e; ++e) {
    const std::string kv = *e;
    const std::string key = kv.substr(0, kv.find('='));
    if (spec.env.count(key) || (!lcm_url.empty() && key == "TETHER_LCM_URL") || (!key_file.empty() && key == "TETHER_BUS_KEY"))
      continue;
    env_strings.push_back(kv);
  }
  for (const auto& [k, v] : spec.env) env_strings.push_back(k + "=" + v);
  if (!lcm_url.empty()) env_strings.push_back("TETHER_LCM_URL=" + lcm_url);
  if (!key_file.empty()) env_strings.push_back("TETHER_BUS_KEY=" + key_file);
  std::vector<std::string> args = spec.args;
  args.insert(args.begin(), spec.command);
  SpawnOptions o;
  o.log_path = log_path;
  o.stdin_from_dev_null = true;
  o.environment = std::move(env_strings);
  o.own_process_group = true;  // stop and kill reach the service's children too
  o.default_signals = true;    // the supervisor's own signal handling is not the service's
  return spawn_process(args, o);
}

void ProcessHost::signal(pid_t pid, int sig) {
  if (pid <= 0) return;
  if (::kill(-pid, sig) != 0) ::kill(pid, sig);  // not (yet) a group leader: the process alone
  if (sig == SIGKILL) ::kill(-pid, SIGCONT);     // a stopped group member must see the kill too
}

std::vector<std::pair<pid_t, int>> ProcessHost::reap() {
  std::vector<std::pair<pid_t, int>> out;
  for (;;) {
    int status = 0;
    const pid_t p = waitpid(-1, &status, WNOHANG);
    if (p <= 0) break;
    if (WIFEXITED(status))
      out.emplace_back(p, WEXITSTATUS(status));
    else if (WIFSIGNALED(status))
      out.emplace_back(p, -WTERMSIG(status));
  }
  return out;
}

namespace {
// The fields of /proc/PID/stat from field 3 (state) on: after the ")" that closes the command
// name, which may hold spaces. Empty when the process is gone.
std::vector<std::string> stat_fields(pid_t pid) {
  std::ifstream f("/proc/" + std::to_string(pid) + "/stat");
  std::string text;
  if (!f || !std::getline(f, text)) return {};
  const size_t close = text.rfind(')');
  if (close == std::string::npos || close + 2 > text.size()) return {};
  std::istringstream in(text.substr(close + 2));
  std::vector<std::string> fields;
  for (std::string w; in >> w;) fields.push_back(w);
  return fields;
}
}  // namespace

pid_t ProcessHost::parent(pid_t pid) {
  const auto fields = stat_fields(pid);
  return fields.size() > 1 ? static_cast<pid_t>(std::stol(fields[1])) : 0;  // field 4: ppid
}

std::optional<ProcessHost::Usage> ProcessHost::usage(pid_t pid) {
  const auto fields = stat_fields(pid);
  // fields[0] is field 3 (state): utime = field 14, stime = 15, rss = 24 (pages).
  if (fields.size() < 22) return std::nullopt;
  const double ticks = static_cast<double>(sysconf(_SC_CLK_TCK));
  Usage u;
  u.cpu_s = (std::stod(fields[11]) + std::stod(fields[12])) / ticks;
  u.rss_bytes = std::stoll(fields[21]) * sysconf(_SC_PAGESIZE);
  return u;
}

namespace {
sockaddr_un socket_address(const std::string& path) {
  sockaddr_un a{};
  a.sun_family = AF_UNIX;
  if (path.size() >= sizeof a.sun_path) throw std::runtime_error(path + ": control socket path too long");
  std::memcpy(a.sun_path, path.c_str(), path.size() + 1);
  return a;
}
}  // namespace

ControlServer::ControlServer(const std::string& path) : path_(path) {
  sockaddr_un a = socket_address(path);
  // A socket left by a supervisor that died is stale: remove it, unless one still answers.
  try {
    control_request(path, "list", 200);
    throw std::runtime_error(path + ": another supervisor is running with this control socket");
  } catch (const std::runtime_error& e) {
    if (std::string(e.what()).find("another supervisor") != std::string::npos) throw;
  }
  ::unlink(path.c_str());
  fd_ = ::socket(AF_UNIX, SOCK_STREAM | SOCK_NONBLOCK | SOCK_CLOEXEC, 0);
  if (fd_ < 0 || ::bind(fd_, reinterpret_cast<sockaddr*>(&a), sizeof a) != 0 || ::listen(fd_, 8) != 0)
    throw std::runtime_error(path + ": cannot listen: " + std::strerror(errno));
}

ControlServer::~ControlServer() {
  if (fd_ >= 0) ::close(fd_);
  ::unlink(path_.c_str());
}

int ControlServer::accept_line(std::string& line) {
  client_ = ::accept4(fd_, nullptr, nullptr, SOCK_CLOEXEC);
  if (client_ < 0) return 0;
  line.clear();
  char buf[256];
  for (int waited = 0; waited < 1000 && line.find('\n') == std::string::npos;) {
    pollfd p{client_, POLLIN, 0};
    if (::poll(&p, 1, 50) <= 0) {
      waited += 50;
      continue;
    }
    const ssize_t n = ::read(client_, buf, sizeof buf);
    if (n <= 0) break;
    line.append(buf, static_cast<size_t>(n));
  }
  if (line.empty()) {
    ::close(client_);
    client_ = -1;
    return -1;
  }
  if (auto nl = line.find('\n'); nl != std::string::npos) line.resize(nl);
  return 1;
}

void ControlServer::reply(const std::string& text) {
  size_t off = 0;
  while (off < text.size()) {
    const ssize_t n = ::send(client_, text.data() + off, text.size() - off, MSG_NOSIGNAL);
    if (n <= 0) break;
    off += static_cast<size_t>(n);
  }
  ::close(client_);
  client_ = -1;
}

std::string control_request(const std::string& path, const std::string& line, int timeout_ms) {
  sockaddr_un a = socket_address(path);
  const int fd = ::socket(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0);
  if (fd < 0) throw std::runtime_error("socket: " + std::string(std::strerror(errno)));
  if (::connect(fd, reinterpret_cast<sockaddr*>(&a), sizeof a) != 0) {
    const int e = errno;
    ::close(fd);
    throw std::runtime_error(path + ": no supervisor answers (" + std::strerror(e) + ")");
  }
  const std::string msg = line + "\n";
  if (::send(fd, msg.data(), msg.size(), MSG_NOSIGNAL) < 0) {
    ::close(fd);
    throw std::runtime_error(path + ": cannot send the command");
  }
  std::string out;
  char buf[4096];
  for (int waited = 0; waited < timeout_ms;) {
    pollfd p{fd, POLLIN, 0};
    const int r = ::poll(&p, 1, 50);
    if (r <= 0) {
      waited += 50;
      continue;
    }
    const ssize_t n = ::read(fd, buf, sizeof buf);
    if (n <= 0) break;
    out.append(buf, static_cast<size_t>(n));
  }
  ::close(fd);
  if (out.empty()) throw std::runtime_error(path + ": the supervisor did not reply");
  return out;
}

}  // namespace tether

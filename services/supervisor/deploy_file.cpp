#include "services/supervisor/deploy_file.hpp"

#include <unistd.h>

#include <algorithm>
#include <cstdlib>
#include <ctime>
#include <filesystem>
#include <functional>
#include <set>

#include "common/clock.hpp"
#include "common/config.hpp"
#include "common/data_dir.hpp"

namespace tether {

const char* restart_policy_name(RestartPolicy p) {
  switch (p) {
    case RestartPolicy::kNever:
      return "never";
    case RestartPolicy::kOnFailure:
      return "on-failure";
    case RestartPolicy::kAlways:
      return "always";
  }
  return "?";
}

const ServiceSpec* DeployFile::find(const std::string& name) const {
  for (const auto& s : services)
    if (s.name == name) return &s;
  return nullptr;
}

namespace {

const std::map<std::string, int>& signal_table() {
  static const std::map<std::string, int> t = {{"INT", SIGINT},   {"TERM", SIGTERM}, {"KILL", SIGKILL},
                                               {"HUP", SIGHUP},   {"QUIT", SIGQUIT}, {"USR1", SIGUSR1},
                                               {"USR2", SIGUSR2}, {"STOP", SIGSTOP}, {"CONT", SIGCONT}};
  return t;
}

// Like the logger's session ids: the UTC time with ':' made file-name safe.
std::string utc_stamp() {
  std::string t = wall_clock_iso8601();
  std::replace(t.begin(), t.end(), ':', '-');
  return t;
}

// ${name} expansion; an unknown name is an error naming the key.
std::string expand(const std::string& in, const std::map<std::string, std::string>& vars, const std::string& where) {
  std::string out;
  for (size_t i = 0; i < in.size();) {
    if (in.compare(i, 2, "${") == 0) {
      const size_t end = in.find('}', i + 2);
      if (end == std::string::npos) throw ConfigError(where + ": unterminated ${ in \"" + in + "\"");
      const std::string name = in.substr(i + 2, end - i - 2);
      auto it = vars.find(name);
      if (it == vars.end()) throw ConfigError(where + ": unknown variable ${" + name + "} (define it in [vars] or with --var)");
      out += it->second;
      i = end + 1;
    } else {
      out += in[i++];
    }
  }
  return out;
}

}  // namespace

int parse_signal(const std::string& s) {
  std::string n = s;
  if (n.rfind("SIG", 0) == 0) n = n.substr(3);
  if (auto it = signal_table().find(n); it != signal_table().end()) return it->second;
  try {
    size_t used = 0;
    const int v = std::stoi(s, &used);
    if (used == s.size() && v > 0 && v < 65) return v;
  } catch (const std::exception&) {
  }
  throw std::invalid_argument("unknown signal \"" + s + "\"");
}

std::string signal_name(int sig) {
  for (const auto& [n, v] : signal_table())
    if (v == sig) return "SIG" + n;
  return std::to_string(sig);
}

std::string default_control_socket(const std::string& deploy_name) {
  const char* runtime = std::getenv("XDG_RUNTIME_DIR");
  const std::string dir = runtime && *runtime ? runtime : "/tmp";
  return dir + "/tether-supervisor-" + deploy_name + "-" + std::to_string(getuid()) + ".sock";
}

bool is_motion_path_binary(const std::string& command) {
  static const std::set<std::string> kMotionPath = {"tether-authority",    "tether-mapper",   "tether-leader",
                                                    "tether-policy",       "tether-retarget", "tether-servo",
                                                    "tether-follower-sim", "tether-hand-sim"};
  return kMotionPath.count(std::filesystem::path(command).filename().string()) > 0;
}

DeployFile load_deploy_file(const std::string& path, const DeployOverrides& ov) {
  Config cfg = Config::load_file(path);
  DeployFile d;
  d.path = std::filesystem::absolute(path).lexically_normal().string();
  d.dir = std::filesystem::path(d.path).parent_path().string();
  d.name = cfg.get_string("supervisor.name", std::filesystem::path(path).stem().string());
  if (d.name.empty() || d.name.find('/') != std::string::npos) throw ConfigError(path + ": supervisor.name must be a plain word");

  // Variables: built-ins, then [vars], then --var (the command line wins).
  std::map<std::string, std::string> vars;
  // ${build}: the Tether tree whose bin/ holds the services (a build tree or an install prefix;
  // by default the one this supervisor runs from); ${bin} its bin/; ${data} its data folder.
  const char* env_build = std::getenv("TETHER_BUILD_DIR");
  vars["build"] = !ov.build_dir.empty()     ? ov.build_dir
                  : env_build && *env_build ? env_build
                                            : std::filesystem::path(executable_dir()).parent_path().string();
  vars["bin"] = vars["build"] + "/bin";
  vars["data"] = data_dir();
  vars["deploy_dir"] = d.dir;
  vars["lcm_url"] = ov.lcm_url;
  for (const auto& k : cfg.table_keys("vars")) vars[k] = cfg.get_string("vars." + k, "");
  for (const auto& [k, v] : ov.vars) {
    if (!vars.count(k)) throw ConfigError(path + ": --var " + k + ": no such variable in [vars]");
    vars[k] = v;
  }
  const std::string log_default = std::string(std::getenv("TMPDIR") ? std::getenv("TMPDIR") : "/tmp") + "/tether-" + d.name +
                                  "-" + utc_stamp() + "-" + std::to_string(getpid());
  d.log_dir = !ov.log_dir.empty()
                  ? ov.log_dir
                  : expand(cfg.get_string("supervisor.log_dir", log_default), vars, path + ": supervisor.log_dir");
  d.log_dir = resolve_path(d.log_dir, std::filesystem::current_path().string());
  vars["log_dir"] = d.log_dir;
  // Vars may name each other (config = "${deploy_dir}/session.toml"): expand to a fixed point.
  for (int pass = 0; pass < 4; ++pass) {
    for (auto& [k, v] : vars) {
      if (v.find("${") == std::string::npos) continue;
      try {
        v = expand(v, vars, path + ": vars." + k);
      } catch (const ConfigError&) {
        if (pass == 3) throw;
      }
    }
  }
  d.control_socket = !ov.control_socket.empty()
                         ? ov.control_socket
                         : expand(cfg.get_string("supervisor.control_socket", default_control_socket(d.name)), vars,
                                  path + ": supervisor.control_socket");
  d.stop_when = cfg.get_choice("supervisor.stop_when", d.stop_when, {"signal", "jobs_done"});
  d.status_period_s = cfg.get_double("supervisor.status_period_s", d.status_period_s, 0.05, 60);

  // [defaults] apply to every [[service]] that does not say otherwise.
  ServiceSpec defaults;
  auto read_policy = [&](const std::string& prefix, ServiceSpec& s) {
    const std::string p = cfg.get_choice(prefix + "restart", restart_policy_name(s.restart), {"never", "on-failure", "always"});
    s.restart = p == "never" ? RestartPolicy::kNever : p == "always" ? RestartPolicy::kAlways : RestartPolicy::kOnFailure;
    s.backoff_s = cfg.get_double(prefix + "backoff_s", s.backoff_s, 0, 3600);
    s.backoff_max_s = cfg.get_double(prefix + "backoff_max_s", s.backoff_max_s, 0, 3600);
    s.max_restarts = static_cast<int>(cfg.get_int(prefix + "max_restarts", s.max_restarts, 0, 1000000));
    s.restart_window_s = cfg.get_double(prefix + "restart_window_s", s.restart_window_s, 0, 1e6);
    s.heartbeat_timeout_s = cfg.get_double(prefix + "heartbeat_timeout_s", s.heartbeat_timeout_s, 0, 3600);
    s.ready_timeout_s = cfg.get_double(prefix + "ready_timeout_s", s.ready_timeout_s, 0.1, 3600);
    s.stop_timeout_s = cfg.get_double(prefix + "stop_timeout_s", s.stop_timeout_s, 0, 3600);
    const std::string sig = cfg.get_string(prefix + "stop_signal", signal_name(s.stop_signal));
    try {
      s.stop_signal = parse_signal(sig);
    } catch (const std::invalid_argument& e) {
      throw ConfigError(path + ": " + prefix + "stop_signal: " + e.what());
    }
    s.readiness = cfg.get_choice(prefix + "readiness", s.readiness, {"heartbeat", "started"});
  };
  read_policy("defaults.", defaults);

  const size_t n = cfg.array_size("service");
  if (n == 0) throw ConfigError(path + ": no [[service]] entries");
  std::set<std::string> names;
  for (size_t i = 0; i < n; ++i) {
    const std::string prefix = "service[" + std::to_string(i) + "].";
    ServiceSpec s = defaults;
    s.name = cfg.get_string(prefix + "name", "");
    // append(), not "#" + std::string&&: GCC 12 flags that with a false -Wrestrict once inlined.
    const std::string label =
        s.name.empty() ? std::string("#").append(std::to_string(i + 1)) : std::string("\"").append(s.name).append("\"");
    const std::string where = path + ": service " + label;
    if (s.name.empty()) throw ConfigError(where + ": name is missing");
    if (!names.insert(s.name).second) throw ConfigError(where + ": a second service with this name");
    s.command = expand(cfg.get_string(prefix + "command", ""), vars, where + ": command");
    if (s.command.empty()) throw ConfigError(where + ": command is missing");
    for (const auto& a : cfg.get_strings(prefix + "args", {})) {
      std::string e = expand(a, vars, where + ": args");
      if (!e.empty()) s.args.push_back(std::move(e));
    }
    for (const auto& k : cfg.table_keys(prefix + "env"))
      s.env[k] = expand(cfg.get_string(prefix + "env." + k, ""), vars, where + ": env");
    s.depends_on = cfg.get_strings(prefix + "depends_on", {});
    s.heartbeat_service = cfg.get_string(prefix + "heartbeat_service", s.name);
    s.required_for_motion = cfg.get_bool(prefix + "required_for_motion", false);
    s.job = cfg.get_bool(prefix + "job", false);
    if (s.job) s.restart = RestartPolicy::kNever;  // a job's exit is its result (a [defaults] policy does not apply)
    read_policy(prefix, s);
    if (s.job && s.restart != RestartPolicy::kNever) throw ConfigError(where + ": a job cannot restart (restart = \"never\")");
    for (const auto& dep : s.depends_on)
      if (!names.count(dep)) throw ConfigError(where + ": depends_on \"" + dep + "\" is not a service listed before it");
    if (is_motion_path_binary(s.command) && !s.required_for_motion)
      throw ConfigError(where + ": " + std::filesystem::path(s.command).filename().string() +
                        " is on the motion path: set required_for_motion = true (a restart of it must revoke "
                        "and need a new ACK)");
    d.services.push_back(std::move(s));
  }
  cfg.finish();
  d.vars = vars;
  return d;
}

}  // namespace tether

// tether-supervisor: runs the services of a deploy file (deploy/*.toml) as separate processes:
// start order and readiness, restarts with backoff and a limit, hang detection from heartbeats,
// ordered stop, per-service log files, TETHER_PROCESS status and a control socket.
//   tether-supervisor run deploy/sim-teleop.toml [--var episodes=10] [--log-dir D] [--lcm-url U]
//   tether-supervisor ctl deploy/sim-teleop.toml list | start S | stop S | restart S | stop-all
//   tether-supervisor check deploy/sim-teleop.toml
#include <filesystem>
#include <iostream>

#include "common/cli.hpp"
#include "common/runtime.hpp"
#include "services/supervisor/process_host.hpp"
#include "services/supervisor/supervisor_node.hpp"

int main(int argc, char** argv) {
  CLI::App app("Runs the services of a deploy file as supervised processes.", "tether-supervisor");
  app.require_subcommand(1);
  std::string file, socket, build_dir, log_dir, lcm_url, key_file = tether::bus_key_path_from_env();
  std::vector<std::string> vars, words;
  bool quiet = false;
  auto* run_cmd = app.add_subcommand("run", "start the services and keep them running until SIGINT/SIGTERM (or the jobs finish)");
  run_cmd->add_option("deploy_file", file, "deploy/*.toml")->required()->check(CLI::ExistingFile);
  run_cmd->add_option("--var", vars, "name=value: override a [vars] entry (repeatable)");
  run_cmd->add_option("--log-dir", log_dir,
                      "service logs and episodes (default: supervisor.log_dir or /tmp/tether-<name>-<time>-<pid>)");
  run_cmd->add_option("--build-dir", build_dir,
                      "the Tether tree whose bin/ holds the services, a build tree or an install prefix (default: "
                      "$TETHER_BUILD_DIR or the tree this supervisor runs from)");
  run_cmd->add_option("--lcm-url", lcm_url, "bus for the services and the status (default: $TETHER_LCM_URL or the Tether bus)");
  run_cmd->add_option("--socket", socket, "control socket path (default: per deploy name and user)");
  run_cmd->add_option("--key-file", key_file,
                      "bus key file handed to every service (default: $TETHER_BUS_KEY; tether-keys generate)");
  run_cmd->add_flag("--quiet", quiet, "no event lines or tables on stdout");
  auto* ctl_cmd = app.add_subcommand("ctl", "talk to a running supervisor: list | start S | stop S | restart S | stop-all");
  ctl_cmd->add_option("--socket", socket, "control socket path (default: from the deploy file)");
  ctl_cmd->add_option("words", words, "[deploy_file] command [service]")->required();
  auto* check_cmd = app.add_subcommand("check", "load a deploy file and print the plan");
  check_cmd->add_option("deploy_file", file, "deploy/*.toml")->required()->check(CLI::ExistingFile);
  check_cmd->add_option("--var", vars, "name=value");
  return tether::run_main(app, argc, argv, [&]() -> int {
    tether::DeployOverrides ov;
    for (const auto& v : vars) {
      const size_t eq = v.find('=');
      if (eq == std::string::npos || eq == 0) throw std::invalid_argument("--var " + v + ": expected name=value");
      ov.vars[v.substr(0, eq)] = v.substr(eq + 1);
    }
    ov.build_dir = build_dir;
    ov.log_dir = log_dir;
    ov.control_socket = socket;
    if (*ctl_cmd) {
      if (!words.empty() && words[0].size() > 5 && words[0].substr(words[0].size() - 5) == ".toml") {
        if (socket.empty()) socket = tether::load_deploy_file(words[0], ov).control_socket;
        words.erase(words.begin());
      }
      if (socket.empty()) throw std::invalid_argument("ctl: give the deploy file or --socket");
      if (words.empty()) throw std::invalid_argument("ctl: no command (list, start S, stop S, restart S, stop-all)");
      std::string line;
      for (const auto& w : words) line += (line.empty() ? "" : " ") + w;
      const std::string reply = tether::control_request(socket, line);
      std::cout << reply;
      return reply.rfind("ok", 0) == 0 ? 0 : 1;
    }
    ov.lcm_url = lcm_url.empty() ? tether::default_lcm_url() : lcm_url;
    const tether::DeployFile deploy = tether::load_deploy_file(file, ov);
    if (*check_cmd) {
      std::cout << deploy.name << ": " << deploy.services.size() << " services, stop_when " << deploy.stop_when << "\n";
      for (const auto& s : deploy.services) {
        std::cout << "  " << s.name << (s.job ? " (job)" : "") << (s.required_for_motion ? " [motion]" : "") << ": " << s.command;
        for (const auto& a : s.args) std::cout << " " << a;
        std::cout << "\n    restart " << tether::restart_policy_name(s.restart) << ", readiness " << s.readiness;
        if (!s.depends_on.empty()) {
          std::cout << ", after";
          for (const auto& d : s.depends_on) std::cout << " " << d;
        }
        std::cout << "\n";
      }
      return 0;
    }
    // The supervisor is a node like its services (services/supervisor/supervisor_node.hpp): the
    // key file is refused before any service starts, and SIGINT/SIGTERM stop them in order.
    tether::SupervisorNodeOptions options;
    options.lcm_url = ov.lcm_url;
    options.key_path = std::filesystem::absolute(key_file).string();
    options.quiet = quiet;
    tether::SupervisorNode node(deploy, options);
    tether::RealtimeOptions realtime;
    realtime.lcm_url = ov.lcm_url;
    realtime.key_file = key_file;
    return tether::run_realtime(node, realtime);
  });
}

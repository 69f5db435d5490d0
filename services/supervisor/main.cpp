// tether-supervisor: runs the services of a deploy file (deploy/*.toml) as separate processes:
// start order and readiness, restarts with backoff and a limit, hang detection from heartbeats,
// ordered stop, per-service log files, TETHER_PROCESS status and a control socket.
//   tether-supervisor run deploy/sim-teleop.toml [--var episodes=10] [--log-dir D] [--lcm-url U]
//   tether-supervisor ctl deploy/sim-teleop.toml list | start S | stop S | restart S | stop-all
//   tether-supervisor check deploy/sim-teleop.toml
#include <signal.h>
#include <unistd.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>

#include "common/channels.hpp"
#include "common/cli.hpp"
#include "common/decode.hpp"
#include "common/bus_filter.hpp"
#include "common/runtime.hpp"
#include "services/supervisor/process_host.hpp"
#include "services/supervisor/supervisor.hpp"

namespace {

volatile sig_atomic_t g_stop_signal = 0;
void on_signal(int sig) {
  g_stop_signal = sig;
}

// Heartbeats decide liveness (and hang detection), so they are opened like any sealed input: a
// forged or replayed heartbeat never keeps a dead service "alive".
struct HeartbeatInbox {
  struct Seen {
    std::string service, instance;
    int32_t pid;
  };
  tether::BusClient* bus = nullptr;
  std::vector<Seen> seen;
  std::map<std::string, int64_t> refused;  // by reason
  void on_heartbeat(const lcm::ReceiveBuffer* rb, const std::string& channel) {
    tether::heartbeat_t h;
    if (auto r = bus->receive(channel, rb->data, rb->data_size, h)) {
      if (refused[r->code]++ == 0) std::cerr << "supervisor: refused a heartbeat (" << r->code << "): " << r->text << "\n";
      return;
    }
    if (h.status == tether::heartbeat_t::STATUS_STOPPING) return;
    seen.push_back({h.service, h.instance, h.pid});
  }
};

std::vector<std::string> tail_lines(const std::string& path, size_t n) {
  std::ifstream f(path);
  std::vector<std::string> lines;
  for (std::string l; std::getline(f, l);) {
    lines.push_back(l);
    if (lines.size() > n) lines.erase(lines.begin());
  }
  return lines;
}

struct CpuSample {
  double cpu_s = 0;
  tether::Micros at = 0;
  double percent = 0;
};

int run(const tether::DeployFile& deploy, const std::string& lcm_url, const std::string& key_file, bool quiet) {
  namespace fs = std::filesystem;
  auto keys = tether::load_bus_keys(key_file);  // refused at start, one line, before any child runs
  const std::string key_path = fs::absolute(key_file).string();
  fs::create_directories(deploy.log_dir);
  const auto inherited = tether::bus_sockets(lcm_url);  // a parent's sockets are not ours to filter
  auto lcm = tether::open_lcm(lcm_url);
  tether::SystemClock clock;
  tether::BusClient bus(*lcm, clock, keys, tether::process_instance_name("supervisor", clock.now_us()));
  HeartbeatInbox inbox;
  inbox.bus = &bus;
  lcm->subscribe(tether::channel::kHeartbeat, &HeartbeatInbox::on_heartbeat, &inbox)->setQueueCapacity(10000);
  // The supervisor reads heartbeats only: the kernel drops the rest of the bus for it
  // (common/bus_filter.hpp), so a flood on another channel does not reach its loop.
  lcm->getFileno();
  std::string filter_note;
  tether::apply_bus_filter(lcm_url, std::vector<std::string>{tether::channel::kHeartbeat}, &filter_note, inherited);
  tether::ControlServer control(deploy.control_socket);
  tether::Supervisor sup(deploy);
  tether::ProcessHost host;

  struct sigaction sa {};
  sa.sa_handler = on_signal;
  sigemptyset(&sa.sa_mask);
  sigaction(SIGINT, &sa, nullptr);
  sigaction(SIGTERM, &sa, nullptr);
  signal(SIGPIPE, SIG_IGN);

  std::cout << "supervisor: " << deploy.name << " (" << deploy.path << "), " << deploy.services.size() << " services\n"
            << "supervisor: logs in " << deploy.log_dir << "\n"
            << "supervisor: bus " << lcm_url << ", sealed with key id " << keys->current().id << " from " << key_path
            << "; control: tether-supervisor ctl --socket " << deploy.control_socket << " list\n"
            << "supervisor: " << filter_note << "\n"
            << std::flush;
  int64_t seq = 0;
  std::map<std::string, CpuSample> cpu;
  auto publish_status = [&](const tether::ServiceStatus& s, tether::Micros now) {
    tether::process_status_v2_t v2 = tether::status_message(s, now, deploy.log_dir + "/" + s.spec->name + ".log");
    v2.seq = seq++;
    if (v2.pid > 0) {
      if (auto u = tether::ProcessHost::usage(s.pid)) {
        auto& c = cpu[s.spec->name];
        if (c.at > 0 && now > c.at && u->cpu_s >= c.cpu_s)
          c.percent = 100.0 * (u->cpu_s - c.cpu_s) / tether::to_seconds(now - c.at);
        c.cpu_s = u->cpu_s;
        c.at = now;
        v2.cpu_percent = c.percent;
        v2.rss_bytes = u->rss_bytes;
      }
    } else {
      cpu.erase(s.spec->name);
    }
    bus.publish(tether::channel::kProcess, tether::status_v1(v2));
    bus.publish(tether::channel::kProcessV2, v2);
  };

  sup.start_all(clock.now_us());
  tether::Micros next_status = 0, next_table = clock.now_us() + 10 * tether::kMicrosPerSecond;
  const bool tty = isatty(1);
  int job_code = 0;
  bool ended_by_jobs = false;
  for (;;) {
    lcm->handleTimeout(20);
    const tether::Micros now = clock.now_us();
    for (const auto& h : inbox.seen) sup.on_heartbeat(h.service, h.instance, h.pid, now);
    inbox.seen.clear();
    for (const auto& [pid, code] : host.reap()) sup.on_exit(pid, code, now);
    control.serve([&](const std::string& line) { return sup.command(line, now); });
    if (g_stop_signal && !sup.stopping()) sup.stop_all(now, "received " + tether::signal_name(g_stop_signal));
    if (deploy.stop_when == "jobs_done" && !sup.stopping() && sup.jobs_done(&job_code)) {
      ended_by_jobs = true;
      sup.stop_all(now, "every job has finished");
    }
    for (const auto& a : sup.poll(now)) {
      const tether::ServiceSpec* spec = deploy.find(a.service);
      if (a.kind == tether::SupervisorAction::Kind::kStart) {
        try {
          const pid_t pid = host.spawn(*spec, deploy.log_dir + "/" + spec->name + ".log", lcm_url, key_path);
          sup.on_spawned(spec->name, pid, now);
        } catch (const std::exception& e) {
          sup.on_spawn_failed(spec->name, e.what(), now);
        }
      } else if (const auto* s = sup.find(a.service)) {
        host.signal(s->pid, a.signal);
      }
    }
    for (const auto& e : sup.take_events())
      if (!quiet) std::cout << "supervisor: " << e << "\n" << std::flush;
    const auto changed = sup.take_changed();
    for (const auto& name : changed) {
      const tether::ServiceStatus& st = *sup.find(name);
      publish_status(st, now);
      // A job's result is its last lines: show them here, not only in its log.
      if (st.spec->job && st.state != tether::process_status_t::STATE_RUNNING &&
          st.state != tether::process_status_t::STATE_STARTING)
        for (const auto& line : tail_lines(deploy.log_dir + "/" + name + ".log", 5)) std::cout << name << "| " << line << "\n";
    }
    if (now >= next_status) {
      for (const auto& s : sup.services()) publish_status(s, now);
      next_status = now + tether::from_seconds(deploy.status_period_s);
    }
    if (tty && !quiet && now >= next_table) {
      std::cout << sup.table(now) << std::flush;
      next_table = now + 10 * tether::kMicrosPerSecond;
    }
    if (sup.stopping() && sup.all_down()) break;
  }
  for (const auto& s : sup.services()) publish_status(s, clock.now_us());
  if (!quiet) std::cout << sup.table(clock.now_us()) << std::flush;
  if (ended_by_jobs) {
    std::cout << "supervisor: jobs finished with exit code " << job_code << "\n";
    return job_code;
  }
  return 0;
}

}  // namespace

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
    return run(deploy, ov.lcm_url, key_file, quiet);
  });
}

#include "services/supervisor/supervisor_node.hpp"

#include <signal.h>
#include <unistd.h>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <thread>

#include "common/channels.hpp"

namespace tether {

namespace {

std::vector<std::string> tail_lines(const std::string& path, size_t n) {
  std::ifstream f(path);
  std::vector<std::string> lines;
  for (std::string l; std::getline(f, l);) {
    lines.push_back(l);
    if (lines.size() > n) lines.erase(lines.begin());
  }
  return lines;
}

}  // namespace

SupervisorNode::SupervisorNode(const DeployFile& deploy, SupervisorNodeOptions options)
    : deploy_(deploy), options_(std::move(options)), core_(deploy) {}

SupervisorNode::~SupervisorNode() = default;

void SupervisorNode::setup(NodeContext& ctx) {
  std::filesystem::create_directories(deploy_.log_dir);
  control_ = std::make_unique<ControlServer>(deploy_.control_socket);
  signal(SIGPIPE, SIG_IGN);  // a ctl client that hangs up before the reply
  // Heartbeats decide liveness and hang detection, so they come through the sealed subscription
  // like any input: a forged or replayed heartbeat never keeps a dead service "alive".
  ctx.subscribe<heartbeat_t>(
      channel::kHeartbeat,
      [this, &ctx](const heartbeat_t& h, const ReceiveInfo& i) {
        if (h.status == heartbeat_t::STATUS_STOPPING) return;
        // Through a forking wrapper (tether-timens) the process we spawned is the sender's parent.
        // Only this host's pids are ours to look up: another host's pid names another process.
        int32_t pid = h.pid;
        if (pid > 0 && !core_.spawned(pid) && !ctx.from_other_host(i))
          if (const pid_t p = ProcessHost::parent(pid); core_.spawned(p)) pid = p;
        core_.on_heartbeat(h.service, h.instance, pid, i.now_us);
      },
      10000);
  ctx.add_timer("supervise", options_.tick_us, [this, &ctx](Micros now) { tick(ctx, now); });
  ctx.add_timer("status", from_seconds(deploy_.status_period_s), [this, &ctx](Micros now) {
    for (const auto& s : core_.services()) publish_status(ctx, s, now);
  });
  if (isatty(1) && !options_.quiet)
    ctx.add_timer(
        "table", 10 * kMicrosPerSecond, [this](Micros now) { std::cout << core_.table(now) << std::flush; },
        10 * kMicrosPerSecond);
  std::cout << "supervisor: " << deploy_.name << " (" << deploy_.path << "), " << deploy_.services.size() << " services\n"
            << "supervisor: logs in " << deploy_.log_dir << "\n"
            << "supervisor: bus " << options_.lcm_url << ", sealed with the key file " << options_.key_path
            << "; control: tether-supervisor ctl --socket " << deploy_.control_socket << " list\n"
            << std::flush;
  core_.start_all(ctx.now_us());
}

bool SupervisorNode::on_stop_signal(NodeContext& ctx, int sig) {
  if (!core_.stopping()) core_.stop_all(ctx.now_us(), "received " + signal_name(sig));
  return true;
}

void SupervisorNode::tick(NodeContext& ctx, Micros now) {
  for (const auto& [pid, code] : host_.reap()) {
    ctx.counters().add("exited");
    core_.on_exit(pid, code, now);
  }
  control_->serve([&](const std::string& line) {
    ctx.counters().add("control.requests");
    return core_.command(line, now);
  });
  if (deploy_.stop_when == "jobs_done" && !core_.stopping() && core_.jobs_done(&job_code_)) {
    ended_by_jobs_ = true;
    core_.stop_all(now, "every job has finished");
  }
  for (const auto& a : core_.poll(now)) act(ctx, a, now);
  for (const auto& e : core_.take_events())
    if (!options_.quiet) std::cout << "supervisor: " << e << "\n" << std::flush;
  for (const auto& name : core_.take_changed()) {
    const ServiceStatus& st = *core_.find(name);
    publish_status(ctx, st, now);
    // A job's result is its last lines: show them here, not only in its log.
    if (st.spec->job && !process_is_up(st.state))
      for (const auto& line : tail_lines(log_path(name), 5)) std::cout << name << "| " << line << "\n";
  }
  int64_t restarts = 0;
  for (const auto& s : core_.services()) restarts += s.restarts;
  ctx.counters().add("restarts", restarts - ctx.counters().get("restarts"));

  if (core_.stopping() && core_.all_down()) {
    for (const auto& s : core_.services()) publish_status(ctx, s, now);
    if (!options_.quiet) std::cout << core_.table(now) << std::flush;
    if (ended_by_jobs_) {
      std::cout << "supervisor: jobs finished with exit code " << job_code_ << "\n" << std::flush;
      ctx.request_stop(job_code_, "every job has finished; every service stopped");
    } else {
      ctx.request_stop(0, "every service stopped (" + core_.stop_reason() + ")");
    }
  }
}

void SupervisorNode::act(NodeContext& ctx, const SupervisorAction& a, Micros now) {
  const ServiceSpec* spec = deploy_.find(a.service);
  if (a.kind == SupervisorAction::Kind::kStart) {
    try {
      const pid_t pid = host_.spawn(*spec, log_path(spec->name), options_.lcm_url, options_.key_path);
      ctx.counters().add("spawned");
      core_.on_spawned(spec->name, pid, now);
    } catch (const std::exception& e) {
      ctx.counters().add("spawn_failed");
      core_.on_spawn_failed(spec->name, e.what(), now);
    }
    return;
  }
  const ServiceStatus* s = core_.find(a.service);
  if (!s) return;
  ctx.counters().add(a.signal == SIGKILL ? "signals.kill" : "signals.stop");
  host_.signal(s->pid, a.signal);
}

void SupervisorNode::publish_status(NodeContext& ctx, const ServiceStatus& s, Micros now) {
  process_status_v2_t v2 = status_message(s, now, log_path(s.spec->name));
  v2.seq = status_seq_++;
  if (v2.pid > 0) {
    if (auto u = ProcessHost::usage(s.pid)) {
      auto& c = cpu_[s.spec->name];
      if (c.at > 0 && now > c.at && u->cpu_s >= c.cpu_s) c.percent = 100.0 * (u->cpu_s - c.cpu_s) / to_seconds(now - c.at);
      c.cpu_s = u->cpu_s;
      c.at = now;
      v2.cpu_percent = c.percent;
      v2.rss_bytes = u->rss_bytes;
    }
  } else {
    cpu_.erase(s.spec->name);
  }
  ctx.publish(channel::kProcess, status_v1(v2));
  ctx.publish(channel::kProcessV2, v2);
}

Health SupervisorNode::health() const {
  int running = 0;
  std::string failed, down;
  for (const auto& s : core_.services()) {
    if (s.state == process_status_t::STATE_RUNNING) {
      ++running;
      continue;
    }
    if (s.spec->job && s.state == process_status_t::STATE_EXITED) continue;  // a job that finished is not down
    std::string& list = s.spec->required_for_motion && s.state == process_status_t::STATE_FAILED ? failed : down;
    list += (list.empty() ? "" : ", ") + s.spec->name + " " + process_state_name(s.state);
  }
  const std::string count = std::to_string(running) + " of " + std::to_string(core_.services().size()) + " running";
  if (core_.stopping()) return {heartbeat_t::STATUS_WARN, "stopping; " + count};
  if (!failed.empty()) return {heartbeat_t::STATUS_ERROR, failed + (down.empty() ? "" : "; " + down) + "; " + count};
  if (!down.empty()) return {heartbeat_t::STATUS_WARN, down + "; " + count};
  return {heartbeat_t::STATUS_OK, count};
}

// The last resort, when the runtime's loop ended before the ordered stop did: every service still
// up gets its stop signal (last started first), then SIGKILL after its stop timeout.
void SupervisorNode::stop_everything_now(NodeContext& ctx) {
  using Clock = std::chrono::steady_clock;
  const auto& services = core_.services();
  for (size_t k = services.size(); k-- > 0;) {
    const ServiceStatus& s = services[k];
    const pid_t pid = s.pid;
    if (!process_is_up(s.state) || pid <= 0) continue;
    host_.signal(pid, s.spec->stop_signal);
    const auto deadline = Clock::now() + std::chrono::duration<double>(s.spec->stop_timeout_s);
    bool exited = false;
    while (!exited && Clock::now() < deadline) {
      for (const auto& [gone, code] : host_.reap()) {
        core_.on_exit(gone, code, ctx.now_us());
        exited = exited || gone == pid;
      }
      if (!exited) std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
    if (!exited) host_.signal(pid, SIGKILL);
  }
  std::this_thread::sleep_for(std::chrono::milliseconds(50));
  for (const auto& [pid, code] : host_.reap()) core_.on_exit(pid, code, ctx.now_us());
}

void SupervisorNode::on_shutdown(NodeContext& ctx) {
  if (core_.all_down()) return;
  core_.stop_all(ctx.now_us(), "the supervisor's loop ended");
  stop_everything_now(ctx);
  for (const auto& s : core_.services()) publish_status(ctx, s, ctx.now_us());
}

}  // namespace tether

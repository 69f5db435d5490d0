#include "services/supervisor/supervisor.hpp"

#include <algorithm>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <sstream>

namespace tether {

using P = process_status_t;

bool process_is_up(int8_t state) {
  return state == P::STATE_STARTING || state == P::STATE_RUNNING;
}

namespace {
std::string fmt_s(double s) {
  char b[32];
  std::snprintf(b, sizeof b, "%.2f s", s);
  return b;
}
std::string exit_text(int code) {
  return code < 0 ? "killed by " + signal_name(-code) : "code " + std::to_string(code);
}
}  // namespace

process_status_v2_t status_message(const ServiceStatus& s, Micros now, const std::string& log_path) {
  process_status_v2_t m{};
  const bool up = process_is_up(s.state);
  m.utime = now;
  m.service = s.spec->name;
  m.pid = up ? s.pid : 0;
  m.state = s.state;
  m.exit_code = s.exit_code;
  m.restarts = s.restarts;
  m.reason = s.reason;
  m.ready = s.ready;
  m.required_for_motion = s.spec->required_for_motion;
  m.uptime_s = up ? to_seconds(now - s.started_us) : 0;
  m.heartbeat_age_s = up && s.last_heartbeat_us >= 0 ? to_seconds(now - s.last_heartbeat_us) : -1;
  m.log_path = log_path;
  return m;
}

process_status_t status_v1(const process_status_v2_t& v2) {
  process_status_t m{};
  m.seq = v2.seq;
  m.utime = v2.utime;
  m.service = v2.service;
  m.pid = v2.pid;
  m.state = v2.state;
  m.exit_code = v2.exit_code;
  m.restarts = v2.restarts;
  m.reason = v2.reason;
  return m;
}

Supervisor::Supervisor(const DeployFile& deploy) {
  for (const auto& s : deploy.services) {
    ServiceStatus st;
    st.spec = &s;
    services_.push_back(st);
  }
  rt_.resize(services_.size());
}

ServiceStatus* Supervisor::lookup(const std::string& name) {
  for (auto& s : services_)
    if (s.spec->name == name) return &s;
  return nullptr;
}

const ServiceStatus* Supervisor::find(const std::string& name) const {
  for (const auto& s : services_)
    if (s.spec->name == name) return &s;
  return nullptr;
}

void Supervisor::set_state(size_t i, int8_t state, const std::string& reason) {
  auto& s = services_[i];
  if (s.state == state && s.reason == reason) return;
  s.state = state;
  s.reason = reason;
  changed_.push_back(s.spec->name);
  events_.push_back(s.spec->name + ": " + process_state_name(state) + " (" + reason + ")");
}

void Supervisor::start_all(Micros) {
  stopping_all_ = false;
  for (auto& r : rt_) r.wanted = true;
}

void Supervisor::stop_all(Micros, const std::string& why) {
  if (stopping_all_) return;
  stopping_all_ = true;
  stop_reason_ = why;
  events_.push_back("stopping every service (" + why + ")");
  for (auto& r : rt_) r.wanted = false;
  restart_after_stop_.clear();
}

bool Supervisor::deps_ready(size_t i) const {
  for (const auto& d : services_[i].spec->depends_on) {
    const ServiceStatus* s = find(d);
    if (!s || s->state != P::STATE_RUNNING) return false;
  }
  return true;
}

void Supervisor::request_stop(size_t i, Micros now, std::vector<SupervisorAction>& out) {
  auto& s = services_[i];
  auto& r = rt_[i];
  if (!process_is_up(s.state)) {
    if (s.state == P::STATE_RESTARTING) set_state(i, P::STATE_STOPPED, "stopped while waiting to restart");
    return;
  }
  if (r.stop_sent) return;
  r.stop_sent = true;
  r.stop_deadline = now + from_seconds(s.spec->stop_timeout_s);
  out.push_back({SupervisorAction::Kind::kSignal, s.spec->name, s.spec->stop_signal});
  events_.push_back(s.spec->name + ": sent " + signal_name(s.spec->stop_signal));
}

std::string Supervisor::command(const std::string& line, Micros now) {
  std::istringstream in(line);
  std::string verb, name;
  in >> verb >> name;
  if (verb == "list") return "ok\n" + table(now);
  if (verb == "stop-all") {
    stop_all(now, "operator command");
    return "ok stopping every service\n";
  }
  if (verb != "start" && verb != "stop" && verb != "restart")
    return "error unknown command \"" + verb + "\" (list, start S, stop S, restart S, stop-all)\n";
  ServiceStatus* s = lookup(name);
  if (!s) return "error no service \"" + name + "\"\n";
  if (stopping_all_) return "error the supervisor is stopping\n";
  const size_t i = static_cast<size_t>(s - services_.data());
  if (verb == "stop") {
    rt_[i].wanted = false;
    events_.push_back(name + ": stop requested");
    return "ok stopping " + name + "\n";
  }
  if (verb == "start") {
    if (process_is_up(s->state)) return "ok " + name + " is already " + process_state_name(s->state) + "\n";
    rt_[i].wanted = true;
    rt_[i].recent_restarts.clear();  // an operator start is a fresh budget
    if (s->state == P::STATE_FAILED || s->state == P::STATE_EXITED) set_state(i, P::STATE_STOPPED, "start requested");
    return "ok starting " + name + "\n";
  }
  // restart: stop (if up), then start once it is down.
  rt_[i].recent_restarts.clear();
  if (process_is_up(s->state)) {
    rt_[i].wanted = false;
    restart_after_stop_.push_back(name);
  } else {
    rt_[i].wanted = true;
    if (s->state != P::STATE_STOPPED) set_state(i, P::STATE_STOPPED, "restart requested");
  }
  return "ok restarting " + name + "\n";
}

void Supervisor::on_spawned(const std::string& name, pid_t pid, Micros now) {
  ServiceStatus* s = lookup(name);
  if (!s) return;
  const size_t i = static_cast<size_t>(s - services_.data());
  s->pid = pid;
  s->started_us = now;
  s->last_heartbeat_us = -1;
  s->ready = false;
  s->instance.clear();
  rt_[i].stop_sent = rt_[i].kill_sent = rt_[i].hang_kill = false;
  if (s->spec->readiness == "started") {
    s->ready = true;
    set_state(i, P::STATE_RUNNING, "started (pid " + std::to_string(pid) + ")");
  } else {
    set_state(i, P::STATE_STARTING, "pid " + std::to_string(pid) + ", waiting for its first heartbeat");
  }
}

void Supervisor::on_spawn_failed(const std::string& name, const std::string& why, Micros now) {
  ServiceStatus* s = lookup(name);
  if (!s) return;
  const size_t i = static_cast<size_t>(s - services_.data());
  s->pid = 0;
  rt_[i].wanted = false;  // a command that cannot start will not start on retry either
  set_state(i, P::STATE_FAILED, "cannot start: " + why);
  (void)now;
}

void Supervisor::on_exit(pid_t pid, int code, Micros now) {
  size_t i = 0;
  for (; i < services_.size(); ++i)
    if (services_[i].pid == pid && pid > 0) break;
  if (i == services_.size()) return;
  auto& s = services_[i];
  auto& r = rt_[i];
  s.pid = 0;
  s.ready = false;
  s.exit_code = code;
  const bool hang = r.hang_kill;
  const bool clean = code == 0 && !hang;
  const std::string what = hang ? "hung (no heartbeat), killed" : "exited (" + exit_text(code) + ")";
  if (r.stop_sent || !r.wanted) {
    set_state(i, P::STATE_STOPPED, "stopped: " + what);
    auto it = std::find(restart_after_stop_.begin(), restart_after_stop_.end(), s.spec->name);
    if (it != restart_after_stop_.end()) {
      restart_after_stop_.erase(it);
      r.wanted = true;
      s.restarts++;
    }
    return;
  }
  const RestartPolicy p = s.spec->restart;
  if (p == RestartPolicy::kNever || (p == RestartPolicy::kOnFailure && clean)) {
    r.wanted = false;
    set_state(i, P::STATE_EXITED, what);
    return;
  }
  // Restart budget: at most max_restarts within the window.
  const Micros window = from_seconds(s.spec->restart_window_s);
  while (!r.recent_restarts.empty() && now - r.recent_restarts.front() > window) r.recent_restarts.pop_front();
  if (static_cast<int>(r.recent_restarts.size()) >= s.spec->max_restarts) {
    r.wanted = false;
    set_state(i, P::STATE_FAILED,
              what + "; restart limit reached (" + std::to_string(s.spec->max_restarts) + " in " +
                  fmt_s(s.spec->restart_window_s) + ")");
    return;
  }
  const double backoff =
      std::min(s.spec->backoff_max_s, s.spec->backoff_s * std::pow(2.0, static_cast<double>(r.recent_restarts.size())));
  r.recent_restarts.push_back(now);
  r.restart_at = now + from_seconds(backoff);
  s.restarts++;
  set_state(i, P::STATE_RESTARTING, what + "; restarting in " + fmt_s(backoff));
}

void Supervisor::on_heartbeat(const std::string& hb_service, const std::string& instance, int32_t pid, Micros now) {
  for (size_t i = 0; i < services_.size(); ++i) {
    auto& s = services_[i];
    if (s.spec->heartbeat_service != hb_service || !process_is_up(s.state)) continue;
    if (pid != 0 && pid != s.pid) continue;  // someone else's process of the same name
    s.last_heartbeat_us = now;
    s.instance = instance;
    if (!s.ready) {
      s.ready = true;
      set_state(i, P::STATE_RUNNING, "ready (first heartbeat after " + fmt_s(to_seconds(now - s.started_us)) + ")");
    }
  }
}

std::vector<SupervisorAction> Supervisor::poll(Micros now) {
  std::vector<SupervisorAction> out;
  // Escalation and hang detection first: they concern processes that exist.
  for (size_t i = 0; i < services_.size(); ++i) {
    auto& s = services_[i];
    auto& r = rt_[i];
    if (!process_is_up(s.state)) continue;
    if (r.stop_sent && !r.kill_sent && now >= r.stop_deadline) {
      r.kill_sent = true;
      out.push_back({SupervisorAction::Kind::kSignal, s.spec->name, SIGKILL});
      events_.push_back(s.spec->name + ": did not stop within " + fmt_s(s.spec->stop_timeout_s) + ", sent SIGKILL");
      continue;
    }
    // While everything stops, a service waiting its turn is not judged for silence.
    if (stopping_all_ || r.stop_sent || r.hang_kill || s.spec->readiness != "heartbeat") continue;
    const bool silent =
        s.ready && s.spec->heartbeat_timeout_s > 0 && now - s.last_heartbeat_us > from_seconds(s.spec->heartbeat_timeout_s);
    const bool never_ready = !s.ready && now - s.started_us > from_seconds(s.spec->ready_timeout_s);
    if (silent || never_ready) {
      r.hang_kill = true;
      out.push_back({SupervisorAction::Kind::kSignal, s.spec->name, SIGKILL});
      events_.push_back(s.spec->name +
                        (silent ? ": no heartbeat for " + fmt_s(to_seconds(now - s.last_heartbeat_us))
                                : ": no first heartbeat within " + fmt_s(s.spec->ready_timeout_s)) +
                        ", hung: sent SIGKILL");
    }
  }
  if (stopping_all_) {
    // Reverse order, one at a time: the last started goes first; wait until it is down.
    for (size_t k = services_.size(); k-- > 0;) {
      if (process_is_up(services_[k].state)) {
        request_stop(k, now, out);
        break;
      }
      if (services_[k].state == P::STATE_RESTARTING) set_state(k, P::STATE_STOPPED, "stopped while waiting to restart");
    }
    return out;
  }
  for (size_t i = 0; i < services_.size(); ++i) {
    auto& s = services_[i];
    auto& r = rt_[i];
    if (!r.wanted && process_is_up(s.state)) {
      request_stop(i, now, out);
      continue;
    }
    if (!r.wanted) {
      if (s.state == P::STATE_RESTARTING) set_state(i, P::STATE_STOPPED, "stop requested");
      continue;
    }
    const bool may_start = s.state == P::STATE_STOPPED || (s.state == P::STATE_RESTARTING && now >= r.restart_at);
    if (!may_start) continue;
    if (!deps_ready(i)) {
      std::string waiting;
      for (const auto& d : s.spec->depends_on)
        if (find(d)->state != P::STATE_RUNNING) waiting += (waiting.empty() ? "" : ", ") + d;
      // A status change, not an event line: it changes with every dependency that comes up.
      if (s.state == P::STATE_STOPPED && s.reason != "waiting for " + waiting) {
        s.reason = "waiting for " + waiting;
        changed_.push_back(s.spec->name);
      }
      continue;
    }
    out.push_back({SupervisorAction::Kind::kStart, s.spec->name, 0});
  }
  return out;
}

std::vector<std::string> Supervisor::take_changed() {
  std::vector<std::string> c;
  c.swap(changed_);
  std::sort(c.begin(), c.end());
  c.erase(std::unique(c.begin(), c.end()), c.end());
  return c;
}

std::vector<std::string> Supervisor::take_events() {
  std::vector<std::string> e;
  e.swap(events_);
  return e;
}

bool Supervisor::all_down() const {
  for (const auto& s : services_)
    if (process_is_up(s.state)) return false;
  return true;
}

bool Supervisor::jobs_done(int* code) const {
  bool any = false;
  int first = 0;
  for (const auto& s : services_) {
    if (!s.spec->job) continue;
    any = true;
    if (s.state != P::STATE_EXITED && s.state != P::STATE_FAILED) return false;
    if (first == 0 && s.state == P::STATE_FAILED) first = 127;
    if (first == 0 && s.exit_code != 0) first = s.exit_code < 0 ? 128 - s.exit_code : s.exit_code;
  }
  if (code) *code = first;
  return any;
}

std::string Supervisor::table(Micros now) const {
  std::ostringstream t;
  char line[256];
  std::snprintf(line, sizeof line, "%-14s %-10s %7s %4s %8s %6s  %s\n", "SERVICE", "STATE", "PID", "RST", "UPTIME", "HB-AGE",
                "REASON");
  t << line;
  for (const auto& s : services_) {
    const bool up = process_is_up(s.state);
    char hb[16] = "-";
    if (up && s.last_heartbeat_us >= 0) std::snprintf(hb, sizeof hb, "%.2f", to_seconds(now - s.last_heartbeat_us));
    std::snprintf(line, sizeof line, "%-14s %-10s %7d %4d %7.1fs %6s  %s%s\n", s.spec->name.c_str(), process_state_name(s.state),
                  up ? s.pid : 0, s.restarts, up ? to_seconds(now - s.started_us) : 0.0, hb, s.reason.c_str(),
                  s.spec->required_for_motion ? " [motion]" : "");
    t << line;
  }
  return t.str();
}

}  // namespace tether

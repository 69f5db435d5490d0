#include "tools/fault/process_control.hpp"

#include <signal.h>

#include <cerrno>
#include <cstring>

#include "services/supervisor/process_host.hpp"

namespace tether {

namespace {
template <class F>
std::string guarded(F&& f) {
  try {
    f();
  } catch (const std::exception& e) {
    return e.what();
  }
  return "";
}
}  // namespace

std::string LockstepProcessControl::kill(const std::string& service, const FaultStep& step, Micros now) {
  return guarded([&] {
    session_->suspend_service(service);
    restart_at_[service] = now + from_seconds(step.restart_after_s);
  });
}

std::string LockstepProcessControl::stop(const std::string& service, const FaultStep& step, Micros now) {
  return guarded([&] {
    session_->suspend_service(service);
    restart_at_[service] = now + from_seconds(step.hang_timeout_s);  // the supervisor's hang kill
  });
}

std::string LockstepProcessControl::resume(const std::string& service, Micros) {
  return guarded([&] {
    if (!restart_at_.count(service)) return;  // already killed and restarted: nothing to continue
    restart_at_.erase(service);
    session_->resume_service(service);
  });
}

std::string LockstepProcessControl::restart(const std::string& service, Micros) {
  return guarded([&] {
    restart_at_.erase(service);
    session_->restart_service(service);
  });
}

void LockstepProcessControl::tick(Micros now) {
  for (auto it = restart_at_.begin(); it != restart_at_.end();) {
    if (now >= it->second) {
      session_->restart_service(it->first);
      it = restart_at_.erase(it);
    } else {
      ++it;
    }
  }
}

void LiveProcessControl::on_process(const process_status_v2_t& p) {
  if (p.state == process_status_t::STATE_RUNNING || p.state == process_status_t::STATE_STARTING) pids_[p.service] = p.pid;
}

std::string LiveProcessControl::kill(const std::string& service, const FaultStep&, Micros) {
  auto it = pids_.find(service);
  if (it == pids_.end() || it->second <= 0)
    return "no running process '" + service + "' on TETHER_PROCESS_V2 (is it supervised?)";
  if (::kill(it->second, SIGKILL) != 0) return "kill " + std::to_string(it->second) + ": " + std::strerror(errno);
  return "";
}

std::string LiveProcessControl::stop(const std::string& service, const FaultStep&, Micros) {
  auto it = pids_.find(service);
  if (it == pids_.end() || it->second <= 0)
    return "no running process '" + service + "' on TETHER_PROCESS_V2 (is it supervised?)";
  if (::kill(it->second, SIGSTOP) != 0) return "SIGSTOP " + std::to_string(it->second) + ": " + std::strerror(errno);
  stopped_[service] = it->second;
  return "";
}

std::string LiveProcessControl::resume(const std::string& service, Micros) {
  auto it = stopped_.find(service);
  if (it == stopped_.end()) return "";
  ::kill(it->second, SIGCONT);  // ESRCH: the supervisor killed it as hung already
  stopped_.erase(it);
  return "";
}

std::string LiveProcessControl::restart(const std::string& service, Micros) {
  if (socket_.empty()) return "no supervisor control socket (give --deploy or --socket)";
  return guarded([&] {
    const std::string reply = control_request(socket_, "restart " + service);
    if (reply.rfind("ok", 0) != 0) throw std::runtime_error("supervisor: " + reply.substr(0, reply.find('\n')));
  });
}

}  // namespace tether

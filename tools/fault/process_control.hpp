#pragma once
// The two ProcessControls: lockstep (node surgery in a LockstepSession, with the supervisor's
// restart emulated: a killed service is back after restart_after_s, a stopped one is killed and
// restarted after hang_timeout_s) and live (signals to the pids the supervisor publishes, and
// `restart` through its control socket).
#include <map>
#include <string>

#include "tools/fault/fault_runner.hpp"
#include "session/lockstep_session.hpp"

namespace tether {

class LockstepProcessControl final : public ProcessControl {
 public:
  void attach(LockstepSession& s) { session_ = &s; }
  std::string kill(const std::string& service, const FaultStep& step, Micros now) override;
  std::string stop(const std::string& service, const FaultStep& step, Micros now) override;
  std::string resume(const std::string& service, Micros now) override;
  std::string restart(const std::string& service, Micros now) override;
  void tick(Micros now) override;

 private:
  LockstepSession* session_ = nullptr;
  std::map<std::string, Micros> restart_at_;  // emulated supervisor restarts due
};

class LiveProcessControl final : public ProcessControl {
 public:
  explicit LiveProcessControl(std::string control_socket) : socket_(std::move(control_socket)) {}
  std::string kill(const std::string& service, const FaultStep& step, Micros now) override;
  std::string stop(const std::string& service, const FaultStep& step, Micros now) override;
  std::string resume(const std::string& service, Micros now) override;
  std::string restart(const std::string& service, Micros now) override;
  void on_process(const process_status_v2_t& p) override;

 private:
  std::string socket_;
  std::map<std::string, int32_t> pids_;
  std::map<std::string, int32_t> stopped_;  // service -> the pid we SIGSTOPped
};

}  // namespace tether

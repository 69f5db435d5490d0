#pragma once
// tether-supervisor's node: the Supervisor core (supervisor.hpp: what to start, stop, restart
// or kill, from events and time) bound to the world through the same runtime as every service
// (common/runtime.hpp): sealed heartbeats in, TETHER_PROCESS status out, its own heartbeat with
// counters and a health, the runtime's signal handling. The hands are ProcessHost (spawn, signal,
// reap) and the control socket.
#include <map>
#include <memory>
#include <string>

#include "common/node.hpp"
#include "services/supervisor/process_host.hpp"
#include "services/supervisor/supervisor.hpp"

namespace tether {

struct SupervisorNodeOptions {
  std::string lcm_url;      // handed to every service (TETHER_LCM_URL)
  std::string key_path;     // absolute; handed to every service (TETHER_BUS_KEY)
  bool quiet = false;       // no event lines or tables on stdout
  Micros tick_us = 20'000;  // how often exits, the control socket and the core are looked at
};

class SupervisorNode final : public Node {
 public:
  SupervisorNode(const DeployFile& deploy, SupervisorNodeOptions options);
  ~SupervisorNode() override;
  // "supervisor-<deploy name>": two deploy files on one bus (the operator's host and the
  // robot's) are two services, not a duplicate the authority would revoke for.
  std::string service_name() const override { return "supervisor-" + deploy_.name; }
  void setup(NodeContext& ctx) override;
  // Ordered stop: the services go down in reverse start order, then the runtime stops.
  bool on_stop_signal(NodeContext& ctx, int sig) override;
  // Only when the loop ended another way (a handler threw): the services are stopped here.
  void on_shutdown(NodeContext& ctx) override;
  // ERROR when a motion service failed, WARN while one is not running, else "N of N running".
  Health health() const override;

 private:
  void tick(NodeContext& ctx, Micros now);
  void act(NodeContext& ctx, const SupervisorAction& a, Micros now);
  void publish_status(NodeContext& ctx, const ServiceStatus& s, Micros now);
  void stop_everything_now(NodeContext& ctx);
  std::string log_path(const std::string& service) const { return deploy_.log_dir + "/" + service + ".log"; }

  struct CpuSample {
    double cpu_s = 0;
    Micros at = 0;
    double percent = 0;
  };
  const DeployFile& deploy_;
  SupervisorNodeOptions options_;
  Supervisor core_;
  ProcessHost host_;
  std::unique_ptr<ControlServer> control_;
  std::map<std::string, CpuSample> cpu_;
  int64_t status_seq_ = 0;
  bool ended_by_jobs_ = false;
  int job_code_ = 0;
};

}  // namespace tether

// tether-device-sim: a simulated operator device (scripted operator, trajectory file or log replay).
#include <filesystem>

#include "common/cli.hpp"
#include "common/runtime.hpp"
#include "services/device_sim/device_sim_node.hpp"

int main(int argc, char** argv) {
  CLI::App app(
      "Publishes TETHER_DEVICE like a tracked controller: scripted operator, trajectory file or log replay, "
      "with optional faults.",
      "tether-device-sim");
  tether::CommonFlags flags;
  tether::add_common_flags(app, flags);
  std::string fault;
  double fault_at = 5;
  app.add_option("--fault", fault, "inject a device fault (overrides device_sim.fault.kind)")
      ->check(CLI::IsMember(
          {"none", "frozen_stamp", "repeated_packet", "tracking_loss", "low_confidence", "nan_pose", "rate_drop", "exit"}));
  app.add_option("--fault-at", fault_at, "seconds after start to inject it");
  return tether::run_main(app, argc, argv, [&] {
    tether::Config cfg = tether::load_config_or_defaults(flags.config_path);
    const std::string base = flags.config_path.empty() ? "." : std::filesystem::path(flags.config_path).parent_path().string();
    tether::DeviceSimOptions o = tether::DeviceSimOptions::from(cfg, base);
    tether::accept_other_service_sections(cfg, {"device_sim", "operator"});
    cfg.finish();
    if (!fault.empty()) {
      o.fault.kind = fault;
      o.fault.start_s = fault_at;
    }
    tether::DeviceSimNode node(std::move(o));
    tether::RealtimeOptions rt;
    if (!flags.lcm_url.empty()) rt.lcm_url = flags.lcm_url;
    return tether::run_realtime(node, rt);
  });
}

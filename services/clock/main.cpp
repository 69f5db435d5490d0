// tether-clock: the four-timestamp clock exchange between hosts (services/clock/README.md).
#include "common/cli.hpp"
#include "common/config.hpp"
#include "common/runtime.hpp"
#include "services/clock/clock_node.hpp"

int main(int argc, char** argv) {
  CLI::App app(
      "Measures every other host's clock against this one (--role reference, on the robot's host) or answers those "
      "measurements (--role responder, on every other host). Publishes TETHER_CLOCK.",
      "tether-clock");
  tether::CommonFlags flags;
  tether::add_common_flags(app, flags);
  std::string role, record;
  app.add_option("--role", role, "reference | responder (overrides clock.role)")
      ->check(CLI::IsMember({"reference", "responder"}));
  app.add_option("--record", record, "reference: every published estimate as a JSON line in this file");
  return tether::run_main(app, argc, argv, [&] {
    tether::Config cfg = tether::load_config_or_defaults(flags.config_path);
    tether::accept_other_service_sections(cfg, {"clock"});
    tether::ClockServiceConfig c = tether::ClockServiceConfig::from(cfg);
    cfg.finish();
    if (!role.empty()) c.role = role;
    tether::ClockNode node(c, record, /*kernel_stamps=*/true);
    tether::RealtimeOptions rt;
    if (!flags.lcm_url.empty()) rt.lcm_url = flags.lcm_url;
    return tether::run_realtime(node, rt);
  });
}

// tether-authority: the stale-input watchdog that owns motion authority.
#include "common/cli.hpp"
#include "common/runtime.hpp"
#include "services/authority/authority_node.hpp"

int main(int argc, char** argv) {
  CLI::App app("Motion authority (REVOKED/HOLD/ACTIVE/DEGRADED) from the device stream, operator events and heartbeats.",
               "tether-authority");
  tether::CommonFlags flags;
  tether::add_common_flags(app, flags);
  return tether::run_main(app, argc, argv, [&] {
    tether::Config cfg = tether::load_config_or_defaults(flags.config_path);
    tether::AuthorityConfig a = tether::AuthorityConfig::from(cfg);
    tether::accept_other_service_sections(cfg, {"authority"});
    cfg.finish();
    tether::AuthorityNode node(a);
    tether::RealtimeOptions rt;
    if (!flags.lcm_url.empty()) rt.lcm_url = flags.lcm_url;
    return tether::run_realtime(node, rt);
  });
}

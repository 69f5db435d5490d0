// tether-hand-sim: the dexterous hand in MuJoCo, tracking TETHER_HAND_TARGET.
#include <filesystem>

#include "common/cli.hpp"
#include "common/runtime.hpp"
#include "services/hand_sim/hand_sim_node.hpp"
#include "common/data_dir.hpp"

int main(int argc, char** argv) {
  CLI::App app(
      "Simulates the dexterous hand (hand16, MuJoCo, palm fixed) following TETHER_HAND_TARGET and publishes its measured "
      "joints on TETHER_HAND_STATE; a target older than hand_sim.max_target_age_s is held.",
      "tether-hand-sim");
  tether::CommonFlags flags;
  tether::add_common_flags(app, flags);
  return tether::run_main(app, argc, argv, [&] {
    tether::Config cfg = tether::load_config_or_defaults(flags.config_path);
    const std::string base =
        flags.config_path.empty() ? tether::data_dir() : std::filesystem::path(flags.config_path).parent_path().string();
    const tether::HandSimNodeConfig hc =
        tether::HandSimNodeConfig::from(cfg, base, tether::data_dir() + "/sim/models/hand16/hand16.xml");
    tether::accept_other_service_sections(cfg, {"hand_sim"});
    cfg.finish();
    tether::HandSimNode node(hc);
    tether::RealtimeOptions rt;
    if (!flags.lcm_url.empty()) rt.lcm_url = flags.lcm_url;
    return tether::run_realtime(node, rt);
  });
}

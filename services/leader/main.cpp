// tether-leader: a mechanical leader arm -> a joint-space target (calibration, start gate, ramp-in).
#include <filesystem>

#include "common/cli.hpp"
#include "common/runtime.hpp"
#include "services/leader/leader_node.hpp"

int main(int argc, char** argv) {
  CLI::App app(
      "Maps a leader arm's joint readings (TETHER_DEVICE, kind leader arm) to TETHER_JOINT_TARGET: per-joint offsets and "
      "signs from the calibration file, a start gate that refuses to engage while leader and follower differ, ramp-in.",
      "tether-leader");
  tether::CommonFlags flags;
  tether::add_common_flags(app, flags);
  std::string calibration;
  app.add_option("--calibration", calibration, "the leader's joint calibration (deploy/leader/arm7-leader.toml)")->required();
  return tether::run_main(app, argc, argv, [&] {
    tether::Config cfg = tether::load_config_or_defaults(flags.config_path);
    const tether::LeaderConfig lc = tether::LeaderConfig::from(cfg);
    tether::accept_other_service_sections(cfg, {"leader"});
    cfg.finish();
    tether::LeaderNode node(tether::LeaderCalibration::load(calibration), lc);
    tether::RealtimeOptions rt;
    if (!flags.lcm_url.empty()) rt.lcm_url = flags.lcm_url;
    return tether::run_realtime(node, rt);
  });
}

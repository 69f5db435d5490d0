// tether-mapper: operator device samples -> TCP targets in the robot base frame.
#include "common/cli.hpp"
#include "common/runtime.hpp"
#include "services/mapper/mapper_node.hpp"

int main(int argc, char** argv) {
  CLI::App app("Maps device samples to TCP targets: calibration, clutch, scaling, One Euro filter, workspace, gripper.",
               "tether-mapper");
  tether::CommonFlags flags;
  tether::add_common_flags(app, flags);
  return tether::run_main(app, argc, argv, [&] {
    tether::Config cfg = tether::load_config_or_defaults(flags.config_path);
    tether::MapperConfig m = tether::MapperConfig::from(cfg);
    tether::accept_other_service_sections(cfg, {"mapper"});
    cfg.finish();
    tether::MapperNode node(m);
    tether::RealtimeOptions rt;
    if (!flags.lcm_url.empty()) rt.lcm_url = flags.lcm_url;
    return tether::run_realtime(node, rt);
  });
}

// tether-follower-sim: the MuJoCo follower as a process on the bus.
#include <filesystem>

#include "common/cli.hpp"
#include "common/robot/robot_description.hpp"
#include "common/runtime.hpp"
#include "services/follower_sim/follower_sim_node.hpp"
#include "common/data_dir.hpp"

int main(int argc, char** argv) {
  CLI::App app(
      "MuJoCo follower: applies TETHER_COMMAND from the lease owner, publishes TETHER_STATE, TETHER_TASK and "
      "camera images, holds by itself when commands go stale.",
      "tether-follower-sim");
  tether::CommonFlags flags;
  tether::add_common_flags(app, flags);
  std::string robot = "arm7";
  bool no_cameras = false;
  tether::add_robot_option(app, robot, "the robot when the config names none");
  app.add_flag("--no-cameras", no_cameras, "do not render or publish camera images");
  return tether::run_main(app, argc, argv, [&] {
    tether::Config cfg = tether::load_config_or_defaults(flags.config_path);
    const std::string base =
        flags.config_path.empty() ? tether::data_dir() : std::filesystem::path(flags.config_path).parent_path().string();
    tether::FollowerSimOptions o = tether::FollowerSimOptions::from(cfg, base);
    tether::accept_other_service_sections(cfg, {"follower", "follower_sim"});
    cfg.finish();
    tether::fill_robot_files(o.follower.robot_config, o.follower.scene, robot);
    if (no_cameras) o.cameras.clear();
    o.render_in_thread = true;  // real time: cameras must never stall the state loop
    tether::FollowerSimNode node(std::move(o));
    tether::RealtimeOptions rt;
    if (!flags.lcm_url.empty()) rt.lcm_url = flags.lcm_url;
    return tether::run_realtime(node, rt);
  });
}

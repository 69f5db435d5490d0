// tether-planner: planned global motion (home, a posture, a pre-grasp pose) through the servo.
#include <filesystem>

#include "common/cli.hpp"
#include "common/robot/robot_description.hpp"
#include "common/data_dir.hpp"
#include "common/runtime.hpp"
#include "services/planner/planner_node.hpp"
#include "sim/follower/scene_obstacles.hpp"

int main(int argc, char** argv) {
  CLI::App app("Plans collision-free joint-space motion with OMPL and executes it through the servo's joint mode.",
               "tether-planner");
  tether::CommonFlags flags;
  tether::add_common_flags(app, flags);
  std::string robot = "arm7";
  tether::add_robot_option(app, robot, "the robot when the config names none");
  return tether::run_main(app, argc, argv, [&] {
    tether::Config cfg = tether::load_config_or_defaults(flags.config_path);
    const std::string base =
        flags.config_path.empty() ? tether::data_dir() : std::filesystem::path(flags.config_path).parent_path().string();
    tether::PlannerNodeOptions o = tether::PlannerNodeOptions::from(cfg, base);
    tether::accept_other_service_sections(cfg, {"planner"});
    cfg.finish();
    tether::fill_robot_files(o.robot_config, o.scene, robot);
    tether::PlannerNode node(std::move(o), tether::read_scene_obstacles);
    tether::RealtimeOptions rt;
    if (!flags.lcm_url.empty()) rt.lcm_url = flags.lcm_url;
    return tether::run_realtime(node, rt);
  });
}

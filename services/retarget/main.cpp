// tether-retarget: a tracked human hand -> a dexterous robot hand's joint target, in task space.
#include <filesystem>

#include "common/cli.hpp"
#include "common/runtime.hpp"
#include "services/retarget/retarget_node.hpp"
#include "common/data_dir.hpp"

int main(int argc, char** argv) {
  CLI::App app(
      "Retargets a tracked human hand (TETHER_HAND: 21 keypoints with confidence, or a calibrated glove) onto a dexterous "
      "robot hand (TETHER_HAND_TARGET): per frame, NLopt SLSQP over the hand's joints matching fingertips, pinch vectors and "
      "aperture within joint limits, couplings and FCL self-collision, warm-started and smoothed; or a naive joint copy. "
      "Occluded fingers, stale input, lost tracking and missing authority hold the hand.",
      "tether-retarget");
  tether::CommonFlags flags;
  tether::add_common_flags(app, flags);
  std::string method;
  app.add_option("--method", method, "optimizer | joint_copy (overrides retarget.method)")
      ->check(CLI::IsMember({"optimizer", "joint_copy"}));
  return tether::run_main(app, argc, argv, [&] {
    tether::Config cfg = tether::load_config_or_defaults(flags.config_path);
    const std::string base =
        flags.config_path.empty() ? tether::data_dir() : std::filesystem::path(flags.config_path).parent_path().string();
    tether::RetargetNodeConfig rc = tether::RetargetNodeConfig::from(cfg, base);
    if (!method.empty()) rc.method = method;
    tether::accept_other_service_sections(cfg, {"retarget"});
    cfg.finish();
    tether::RetargetNode node(rc);
    tether::RealtimeOptions rt;
    if (!flags.lcm_url.empty()) rt.lcm_url = flags.lcm_url;
    return tether::run_realtime(node, rt);
  });
}

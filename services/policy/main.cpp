// tether-policy: a learned policy as a leader, through the same authority, watchdog and servo
// limits as a person (see policy.hpp).
#include <filesystem>

#include "common/cli.hpp"
#include "common/config.hpp"
#include "common/runtime.hpp"
#include "services/policy/policy_node.hpp"

int main(int argc, char** argv) {
  CLI::App app(
      "Runs a policy checkpoint (tether-train's, or an ONNX model) as the leader: observations from "
      "TETHER_STATE/TETHER_TASK, targets on TETHER_TARGET and its liveness on TETHER_DEVICE, only after an "
      "operator ACK grants authority.",
      "tether-policy");
  tether::CommonFlags flags;
  tether::add_common_flags(app, flags);
  std::string checkpoint;
  bool shadow = false;
  app.add_option("--checkpoint", checkpoint, "checkpoint folder or checkpoint.json (overrides policy.checkpoint)");
  app.add_flag("--shadow", shadow, "predict only: publish on TETHER_POLICY_SHADOW, never lead");
  return tether::run_main(app, argc, argv, [&] {
    tether::Config cfg = tether::load_config_or_defaults(flags.config_path);
    const std::string base = flags.config_path.empty() ? "." : std::filesystem::path(flags.config_path).parent_path().string();
    tether::PolicyNodeOptions o = tether::PolicyNodeOptions::from(cfg, base);
    if (!checkpoint.empty()) o.checkpoint = checkpoint;
    o.shadow = o.shadow || shadow;
    tether::PolicyNode node(o, &cfg);
    tether::accept_other_service_sections(cfg, {"policy", "mapper"});
    cfg.finish();
    tether::RealtimeOptions rt;
    if (!flags.lcm_url.empty()) rt.lcm_url = flags.lcm_url;
    return tether::run_realtime(node, rt);
  });
}

// tether-feedback: the operator's status line, in a plain terminal (works over SSH).
#include <unistd.h>

#include "common/cli.hpp"
#include "common/config.hpp"
#include "common/runtime.hpp"
#include "services/feedback/feedback_node.hpp"

int main(int argc, char** argv) {
  CLI::App app(
      "One live status line for the operator (authority, sample age, latency, scale, saturation, limits) "
      "and a line per authority transition.",
      "tether-feedback");
  tether::CommonFlags flags;
  tether::add_common_flags(app, flags);
  return tether::run_main(app, argc, argv, [&] {
    tether::Config cfg = tether::load_config_or_defaults(flags.config_path);  // nothing of its own yet: validated only
    tether::accept_other_service_sections(cfg, {"feedback"});
    cfg.finish();
    tether::FeedbackNode node(stdout, isatty(STDOUT_FILENO));
    tether::RealtimeOptions rt;
    if (!flags.lcm_url.empty()) rt.lcm_url = flags.lcm_url;
    return tether::run_realtime(node, rt);
  });
}

// tether-logger: every channel into LCM event logs, one file per episode, with manifests.
#include "common/cli.hpp"
#include "common/bus_filter.hpp"
#include "common/runtime.hpp"
#include "services/logger/logger_node.hpp"

int main(int argc, char** argv) {
  CLI::App app("Records the bus into LCM event-log files (one per episode, session files between) with JSON manifests.",
               "tether-logger");
  tether::CommonFlags flags;
  tether::add_common_flags(app, flags);
  std::string out, exclude;
  app.add_option("-o,--out", out, "output folder (default logger.out_dir, tether-logs)");
  app.add_option("--exclude", exclude, "regex of channels not to record (e.g. 'TETHER_CAMERA_.*')");
  return tether::run_main(app, argc, argv, [&] {
    tether::Config cfg = tether::load_config_or_defaults(flags.config_path);
    tether::LoggerOptions o = tether::LoggerOptions::from(cfg);
    tether::accept_other_service_sections(cfg, {"logger"});
    cfg.finish();
    if (!out.empty()) o.out_dir = out;
    if (!exclude.empty()) o.exclude = exclude;
    tether::LoggerNode node(o);
    tether::RealtimeOptions rt;
    if (!flags.lcm_url.empty()) rt.lcm_url = flags.lcm_url;
    // The logger hears everything: a bigger socket buffer rides out scheduling stalls that the
    // kernel default (net.core.rmem_default, often 208 KB = 50 ms at 4 MB/s) turns into loss.
    rt.lcm_url = tether::with_recv_buf_size(rt.lcm_url, o.recv_buf_bytes);
    std::fprintf(stderr, "tether-logger: recording to %s\n", node.session_dir().c_str());
    return tether::run_realtime(node, rt);
  });
}

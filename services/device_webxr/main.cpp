// tether-device-webxr: a WebXR headset's controllers, through the headset's browser, as a tracked
// 6-DoF device.
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iostream>

#include "common/cli.hpp"
#include "common/data_dir.hpp"
#include "common/runtime.hpp"
#include "services/device_webxr/tls_cert.hpp"
#include "services/device_webxr/webxr_node.hpp"

namespace {
std::string default_tls_dir() {
  const char* xdg = std::getenv("XDG_CONFIG_HOME");
  const char* home = std::getenv("HOME");
  if (xdg && *xdg) return std::string(xdg) + "/tether/webxr";
  return std::string(home && *home ? home : ".") + "/.config/tether/webxr";
}
}  // namespace

int main(int argc, char** argv) {
  CLI::App app(
      "Serves a WebXR page and a WebSocket: the headset's browser streams its controllers, which this publishes as "
      "TETHER_DEVICE samples (grip pose, squeeze = clutch, trigger = gripper) and TETHER_OPERATOR events (buttons).",
      "tether-device-webxr");
  tether::CommonFlags flags;
  tether::add_common_flags(app, flags);
  tether::WebxrServerOptions server;
  std::string tls_dir = default_tls_dir();
  std::vector<std::string> tls_names;
  bool no_tls = false;
  app.add_option("--port", server.port, "HTTPS and WebSocket port")->capture_default_str();
  app.add_option("--bind", server.bind, "address to listen on (0.0.0.0: every interface, for a headset on the LAN)")
      ->capture_default_str();
  app.add_option("--tls-dir", tls_dir, "where cert.pem and key.pem are kept (made on first use)")->capture_default_str();
  app.add_option("--tls-name", tls_names,
                 "a name or IPv4 address the certificate is for, besides localhost and 127.0.0.1 (repeat; only when the "
                 "certificate is made)");
  app.add_flag("--no-tls", no_tls, "plain HTTP (a secure context only on localhost, e.g. through adb reverse)");
  app.add_option("--www", server.www_dir, "the page's folder (default: <data>/webxr)");
  app.add_option("--pairing-code", server.pairing_code,
                 "the code a page must present (default: a new random one each start, printed)");
  std::string stats_path;
  app.add_option("--stats", stats_path, "at exit, write what the frames measured (ages, clock, rate) as JSON here");
  return tether::run_main(app, argc, argv, [&] {
    tether::Config cfg = tether::load_config_or_defaults(flags.config_path);
    tether::WebxrNodeOptions options = tether::WebxrNodeOptions::from(cfg);
    tether::accept_other_service_sections(cfg, {"webxr"});
    cfg.finish();
    if (server.www_dir.empty()) server.www_dir = tether::data_path("webxr");
    if (!std::filesystem::exists(server.www_dir + "/index.html"))
      throw tether::ConfigError("--www " + server.www_dir + ": no index.html there (the page this service serves)");
    server.tls = !no_tls;
    if (server.tls) {
      std::vector<std::string> names{"localhost", "127.0.0.1"};
      names.insert(names.end(), tls_names.begin(), tls_names.end());
      const tether::TlsFiles files = tether::ensure_self_signed(tls_dir, names);
      server.cert_pem = files.cert_pem;
      server.key_pem = files.key_pem;
      std::cerr << "tether-device-webxr: " << (files.created ? "made" : "using") << " the certificate " << files.cert_pem
                << " (SHA-256 " << tether::certificate_fingerprint(files.cert_pem) << ")\n";
    }
    tether::SystemClock clock;
    tether::WebxrServer web(server, clock);
    std::cerr << "tether-device-webxr: open " << (server.tls ? "https" : "http") << "://"
              << (server.bind == "0.0.0.0" ? "<this host's address>" : server.bind) << ":" << server.port
              << "/?pair=" << web.pairing_code() << " in the headset's browser (lead hand " << options.core.lead_hand << ")\n";
    tether::WebxrNode node(std::move(options), web);
    tether::RealtimeOptions rt;
    if (!flags.lcm_url.empty()) rt.lcm_url = flags.lcm_url;
    rt.watch.push_back({web.event_fd(), [&node](tether::NodeContext& ctx, tether::Micros) { node.on_server(ctx); }});
    const int code = tether::run_realtime(node, rt);
    if (!stats_path.empty()) {
      std::ofstream out(stats_path);
      out << node.stats_json() << "\n";
      if (!out) throw std::runtime_error("cannot write " + stats_path);
    }
    return code;
  });
}

#pragma once
// tether-device-webxr on the bus: every frame the page sends becomes a TETHER_DEVICE sample
// (stamped on receipt by the server thread) and its button edges TETHER_OPERATOR events; the
// page is pinged for its clock at clock_ping_hz and told the authority's state, its reason, the
// sample age and the follower's TCP at status_hz. No frame, no sample: a page that stops sending
// ages out through the watchdog; a page that says it is hidden, or disconnects, sends one LOST
// sample first, so the revoke names it.
#include "common/node.hpp"
#include "services/device_webxr/webxr_core.hpp"
#include "services/device_webxr/webxr_server.hpp"

namespace tether {

struct WebxrNodeOptions {
  WebxrConfig core;
  double clock_ping_hz = 20;  // [Hz] clock exchanges with the page
  double status_hz = 10;      // [Hz] the page's overlay
  static WebxrNodeOptions from(Config& cfg);
};

class WebxrNode final : public Node {
 public:
  WebxrNode(WebxrNodeOptions options, WebxrServer& server);
  std::string service_name() const override { return "device-webxr"; }
  void setup(NodeContext& ctx) override;
  Health health() const override;
  // What the server queued: run by the runtime when server.event_fd() is readable.
  void on_server(NodeContext& ctx);
  const WebxrCore& core() const { return core_; }
  // What the page's frames measured, as JSON (tether-device-webxr --stats FILE writes it at exit):
  // frames, rate, the age of each frame when its sample was published (its stamp on the host
  // clock to the publish; the point estimate, and the bound with the clock's uncertainty), the
  // clock's uncertainty and the exchanges' round trips (the WebSocket's own, in the same run).
  std::string stats_json() const;

 private:
  void publish(NodeContext& ctx, const device_sample_t& s);
  void note(NodeContext& ctx, const std::string& counter, const std::string& why);

  WebxrNodeOptions options_;
  WebxrServer& server_;
  WebxrCore core_;
  std::string last_lost_, last_refusal_;
  StreamingStats published_age_us_, age_bound_us_, uncertainty_us_;  // per sample from a frame
  Micros first_frame_us_ = 0, last_frame_us_ = 0;
};

}  // namespace tether

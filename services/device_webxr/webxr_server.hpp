#pragma once
// tether-device-webxr's server: HTTPS for the page's files and a WebSocket (subprotocol
// "tether-webxr") for its frames, with libwebsockets on a thread of its own. libwebsockets is not
// thread-safe, so the node never calls into it: what arrives is queued and an eventfd wakes the
// node (RealtimeOptions::watch); what the node sends is queued and lws_cancel_service wakes the
// server thread, which writes it. Clock pings are stamped (t1) by the server thread just before
// they are written, and each message is stamped on receipt of its last fragment, so neither the
// node's scheduling nor the queue is inside a clock exchange.
//
// Who may connect is the pairing gate's (pairing.hpp): the server's own page, with the pairing
// code, and guessing bounded. One page at a time: a second WebSocket while one is open is refused
// (two pages streaming two controllers into one device stream would interleave them: a jump at
// every frame).
#include <atomic>
#include <deque>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "common/clock.hpp"
#include "services/device_webxr/pairing.hpp"

struct lws_context;
struct lws;

namespace tether {

struct WebxrServerOptions {
  std::string bind = "127.0.0.1";  // an address (or interface) to listen on; 0.0.0.0 for a headset on the LAN
  int port = 8443;
  bool tls = true;       // WebXR needs a secure context: https, unless the page is on localhost
  std::string cert_pem;  // TLS certificate and key files (tls_cert.hpp makes them)
  std::string key_pem;
  std::string www_dir;       // the page's files
  std::string pairing_code;  // "" = a random one (pairing.hpp)
};

struct WebxrInbound {
  enum class Kind { kConnect, kMessage, kClose, kRefused };
  Kind kind = Kind::kMessage;
  std::string text;  // the message, or why it closed / was refused
  Micros recv_us = 0;
};

class WebxrServer {
 public:
  // Listens and starts the thread; throws std::runtime_error with one line when it cannot (the
  // port taken, a certificate that does not load).
  WebxrServer(WebxrServerOptions options, const Clock& clock);
  ~WebxrServer();
  WebxrServer(const WebxrServer&) = delete;
  WebxrServer& operator=(const WebxrServer&) = delete;

  int event_fd() const { return event_fd_; }  // readable while inbound messages wait
  std::vector<WebxrInbound> take();           // everything waiting, in arrival order
  void send(std::string text);                // to the connected page (dropped when none)
  void send_ping();                           // {"type":"ping","t1":<host us when written>}
  bool connected() const { return connected_.load(); }
  const std::string& pairing_code() const { return gate_.code(); }
  const WebxrServerOptions& options() const { return options_; }

  // The libwebsockets callback (a static trampoline calls it).
  int on_callback(lws* wsi, int reason, void* in, size_t len);

 private:
  void push(WebxrInbound in);
  void run();

  WebxrServerOptions options_;
  const Clock& clock_;
  std::shared_ptr<void> mount_;  // the lws_http_mount: libwebsockets keeps the pointer for the context's life
  lws_context* context_ = nullptr;
  int event_fd_ = -1;
  std::thread thread_;
  std::atomic<bool> stop_{false}, connected_{false};
  // Server thread only (after construction).
  PairingGate gate_;
  lws* page_ = nullptr;
  std::string partial_;
  // Shared, under mutex_.
  std::mutex mutex_;
  std::vector<WebxrInbound> inbound_;
  std::deque<std::string> outbound_;
  int pings_wanted_ = 0;
};

}  // namespace tether

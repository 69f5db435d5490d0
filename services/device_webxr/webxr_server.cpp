#include "services/device_webxr/webxr_server.hpp"

#include <libwebsockets.h>
#include <sys/eventfd.h>
#include <unistd.h>

#include <cstdio>
#include <cstring>
#include <stdexcept>

namespace tether {

namespace {
constexpr const char* kProtocol = "tether-webxr";
constexpr size_t kMaxMessageBytes = 64 * 1024;  // a frame is ~1 KB; anything this big is not a page of ours

int trampoline(lws* wsi, lws_callback_reasons reason, void* user, void* in, size_t len) {
  lws_context* context = lws_get_context(wsi);
  auto* self = context ? static_cast<WebxrServer*>(lws_context_user(context)) : nullptr;
  if (self) {
    const int handled = self->on_callback(wsi, static_cast<int>(reason), in, len);
    if (handled != 1) return handled;  // 1: not ours, the HTTP default below
  }
  return lws_callback_http_dummy(wsi, reason, user, in, len);
}

void log_line(int level, const char* line) {
  std::fprintf(stderr, "tether-device-webxr: libwebsockets %s: %s", level == LLL_ERR ? "error" : "warning", line);
}

const lws_protocols kProtocols[] = {
    {"http", trampoline, 0, 0, 0, nullptr, 0},
    {kProtocol, trampoline, 0, 4096, 0, nullptr, 0},
    {nullptr, nullptr, 0, 0, 0, nullptr, 0},
};
}  // namespace

WebxrServer::WebxrServer(WebxrServerOptions options, const Clock& clock)
    : options_(std::move(options)), clock_(clock), gate_(options_.pairing_code) {
  gate_.set_tls(options_.tls);
  lws_set_log_level(LLL_ERR | LLL_WARN, log_line);
  event_fd_ = eventfd(0, EFD_NONBLOCK | EFD_CLOEXEC);
  if (event_fd_ < 0) throw std::runtime_error(std::string("eventfd: ") + std::strerror(errno));

  auto* mount = new lws_http_mount;
  mount_ = std::shared_ptr<void>(mount, [](void* m) { delete static_cast<lws_http_mount*>(m); });
  std::memset(mount, 0, sizeof *mount);
  mount->mountpoint = "/";
  mount->mountpoint_len = 1;
  mount->origin = options_.www_dir.c_str();
  mount->def = "index.html";
  mount->origin_protocol = LWSMPRO_FILE;

  lws_context_creation_info info;
  std::memset(&info, 0, sizeof info);
  info.port = options_.port;
  info.iface = options_.bind.c_str();
  info.protocols = kProtocols;
  info.mounts = mount;
  info.user = this;
  info.alpn = "http/1.1";  // no HTTP/2: the WebSocket is an HTTP/1.1 upgrade
  info.options = LWS_SERVER_OPTION_VALIDATE_UTF8 | LWS_SERVER_OPTION_DISABLE_IPV6;
  if (options_.tls) {
    info.options |= LWS_SERVER_OPTION_DO_SSL_GLOBAL_INIT;
    info.ssl_cert_filepath = options_.cert_pem.c_str();
    info.ssl_private_key_filepath = options_.key_pem.c_str();
  }
  context_ = lws_create_context(&info);
  if (!context_) {
    close(event_fd_);
    throw std::runtime_error("cannot serve on " + options_.bind + ":" + std::to_string(options_.port) +
                             " (the port in use, an address this host does not have, or a certificate that does not load)");
  }
  thread_ = std::thread([this] { run(); });
}

WebxrServer::~WebxrServer() {
  stop_ = true;
  if (context_) lws_cancel_service(context_);
  if (thread_.joinable()) thread_.join();
  if (context_) lws_context_destroy(context_);
  if (event_fd_ >= 0) close(event_fd_);
}

void WebxrServer::run() {
  while (!stop_) lws_service(context_, 0);
}

void WebxrServer::push(WebxrInbound in) {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    inbound_.push_back(std::move(in));
  }
  const uint64_t one = 1;
  if (write(event_fd_, &one, sizeof one) < 0) {
    // EAGAIN: the counter is saturated, the node is woken anyway
  }
}

std::vector<WebxrInbound> WebxrServer::take() {
  uint64_t n = 0;
  if (read(event_fd_, &n, sizeof n) < 0) {
    // EAGAIN: nothing signalled since the last take
  }
  std::vector<WebxrInbound> out;
  std::lock_guard<std::mutex> lock(mutex_);
  out.swap(inbound_);
  return out;
}

void WebxrServer::send(std::string text) {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    if (!connected_) return;
    if (outbound_.size() > 64) outbound_.pop_front();  // a page that stopped reading: keep the newest
    outbound_.push_back(std::move(text));
  }
  lws_cancel_service(context_);
}

void WebxrServer::send_ping() {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    if (!connected_) return;
    pings_wanted_ = 1;  // at most one waiting: a late ping is a wide exchange, worth nothing
  }
  lws_cancel_service(context_);
}

int WebxrServer::on_callback(lws* wsi, int reason, void* in, size_t len) {
  switch (reason) {
    case LWS_CALLBACK_FILTER_PROTOCOL_CONNECTION: {
      char origin[256] = "", host[256] = "", pair[64] = "";
      lws_hdr_copy(wsi, origin, sizeof origin, WSI_TOKEN_ORIGIN);
      lws_hdr_copy(wsi, host, sizeof host, WSI_TOKEN_HOST);
      const char* code = lws_get_urlarg_by_name(wsi, "pair=", pair, sizeof pair);
      const std::string refused = gate_.admit(origin, host, code ? code : "", clock_.now_us());
      if (!refused.empty()) {
        push({WebxrInbound::Kind::kRefused, refused, clock_.now_us()});
        return -1;
      }
      if (page_) {
        push({WebxrInbound::Kind::kRefused, "a second page tried to connect while one is connected: refused", clock_.now_us()});
        return -1;
      }
      return 0;
    }
    case LWS_CALLBACK_ESTABLISHED:
      page_ = wsi;
      partial_.clear();
      connected_ = true;
      push({WebxrInbound::Kind::kConnect, "", clock_.now_us()});
      return 0;
    case LWS_CALLBACK_CLOSED:
      if (wsi != page_) return 0;
      page_ = nullptr;
      connected_ = false;
      {
        std::lock_guard<std::mutex> lock(mutex_);
        outbound_.clear();
        pings_wanted_ = 0;
      }
      push({WebxrInbound::Kind::kClose, "the WebSocket closed", clock_.now_us()});
      return 0;
    case LWS_CALLBACK_RECEIVE: {
      if (wsi != page_) return -1;
      if (lws_is_first_fragment(wsi)) partial_.clear();
      partial_.append(static_cast<const char*>(in), len);
      if (partial_.size() > kMaxMessageBytes) {
        push({WebxrInbound::Kind::kClose, "a message over 64 KB: closed", clock_.now_us()});
        return -1;
      }
      if (lws_is_final_fragment(wsi) && lws_remaining_packet_payload(wsi) == 0) {
        push({WebxrInbound::Kind::kMessage, std::move(partial_), clock_.now_us()});
        partial_.clear();
      }
      return 0;
    }
    case LWS_CALLBACK_EVENT_WAIT_CANCELLED:
      if (page_) lws_callback_on_writable(page_);
      return 0;
    case LWS_CALLBACK_SERVER_WRITEABLE: {
      if (wsi != page_) return 0;
      std::string text;
      bool more = false;
      {
        std::lock_guard<std::mutex> lock(mutex_);
        if (pings_wanted_ > 0) {
          pings_wanted_ = 0;
          text = "{\"type\":\"ping\",\"t1\":" + std::to_string(clock_.now_us()) + "}";  // t1: as it is written
        } else if (!outbound_.empty()) {
          text = std::move(outbound_.front());
          outbound_.pop_front();
        }
        more = pings_wanted_ > 0 || !outbound_.empty();
      }
      if (!text.empty()) {
        std::vector<unsigned char> buf(LWS_PRE + text.size());
        std::memcpy(buf.data() + LWS_PRE, text.data(), text.size());
        if (lws_write(wsi, buf.data() + LWS_PRE, text.size(), LWS_WRITE_TEXT) < static_cast<int>(text.size())) return -1;
      }
      if (more) lws_callback_on_writable(wsi);
      return 0;
    }
    default:
      return 1;
  }
}

}  // namespace tether

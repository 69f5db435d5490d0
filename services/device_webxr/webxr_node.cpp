#include "services/device_webxr/webxr_node.hpp"

#include <nlohmann/json.hpp>

#include "common/channels.hpp"

namespace tether {

WebxrNodeOptions WebxrNodeOptions::from(Config& cfg) {
  WebxrNodeOptions o;
  o.core = WebxrConfig::from(cfg);
  o.clock_ping_hz = cfg.get_double({"webxr.clock_ping_hz", "Hz", "clock exchanges with the page"}, o.clock_ping_hz, 1, 200);
  o.status_hz =
      cfg.get_double({"webxr.status_hz", "Hz", "authority and follower state sent to the page's overlay"}, o.status_hz, 0.5, 100);
  return o;
}

WebxrNode::WebxrNode(WebxrNodeOptions options, WebxrServer& server)
    : options_(std::move(options)), server_(server), core_(options_.core) {}

Health WebxrNode::health() const {
  if (!server_.connected()) return {heartbeat_t::STATUS_WARN, "no page connected"};
  if (!last_lost_.empty()) return {heartbeat_t::STATUS_WARN, last_lost_};
  return {};
}

void WebxrNode::setup(NodeContext& ctx) {
  ctx.subscribe<authority_t>(channel::kAuthority, [this](const authority_t& a, const ReceiveInfo&) { core_.on_authority(a); });
  ctx.subscribe_latest<follower_state_t>(channel::kState,
                                         [this](const follower_state_t& s, const ReceiveInfo&) { core_.on_state(s); });
  ctx.add_timer("clock", period_from_rate_hz(options_.clock_ping_hz), [this](Micros) { server_.send_ping(); });
  ctx.add_timer("status", period_from_rate_hz(options_.status_hz), [this](Micros now) { server_.send(core_.status_json(now)); });
}

void WebxrNode::note(NodeContext& ctx, const std::string& counter, const std::string& why) {
  ctx.counters().add(counter);
  if (why == last_refusal_) return;  // one line per new reason, not per frame
  last_refusal_ = why;
  ctx.log(why);
}

void WebxrNode::publish(NodeContext& ctx, const device_sample_t& s) {
  for (auto& e : core_.take_events()) ctx.publish(channel::kOperator, e);
  ctx.publish(channel::kDevice, s);
  if (core_.lost_reason() != last_lost_) {
    last_lost_ = core_.lost_reason();
    if (!last_lost_.empty()) {
      ctx.counters().add("tracking_lost");
      ctx.log("tracking LOST: " + last_lost_);
    } else {
      ctx.log("tracking OK");
    }
  }
}

void WebxrNode::on_server(NodeContext& ctx) {
  for (auto& in : server_.take()) {
    switch (in.kind) {
      case WebxrInbound::Kind::kConnect:
        core_.on_connect();
        ctx.counters().add("page.connected");
        ctx.log("a page connected");
        last_refusal_.clear();
        break;
      case WebxrInbound::Kind::kClose:
        ctx.counters().add("page.disconnected");
        publish(ctx, core_.on_disconnect(in.recv_us, in.text));
        break;
      case WebxrInbound::Kind::kRefused:
        note(ctx, "page.refused", in.text);
        break;
      case WebxrInbound::Kind::kMessage: {
        std::string why;
        const Micros on_host_before = core_.last_frame_on_host_us();
        if (auto s = core_.on_message(in.text, in.recv_us, &why)) {
          publish(ctx, *s);
          if (core_.last_frame_on_host_us() != on_host_before) {  // a sample from a frame, not a LOST one
            const double age = static_cast<double>(ctx.now_us() - core_.last_frame_on_host_us());
            published_age_us_.add(age);
            age_bound_us_.add(age + core_.last_uncertainty_us());
            uncertainty_us_.add(core_.last_uncertainty_us());
            if (!first_frame_us_) first_frame_us_ = in.recv_us;
            last_frame_us_ = in.recv_us;
          }
        } else if (!why.empty()) {
          note(ctx, "page.refused_messages", why);
        }
        break;
      }
    }
  }
}

namespace {
nlohmann::json quantiles(const StreamingStats& v) {  // 1 % relative error (common/stats.hpp)
  if (!v.count()) return nullptr;
  return {{"count", v.count()}, {"p50", v.p50()}, {"p99", v.p99()}, {"max", v.max()}, {"min", v.min()}};
}
}  // namespace

std::string WebxrNode::stats_json() const {
  const double span_s = to_seconds(last_frame_us_ - first_frame_us_);
  nlohmann::json counts = nlohmann::json::object();
  for (const auto& [name, n] : core_.counts().all()) counts[name] = n;
  return nlohmann::json{{"samples_from_frames", published_age_us_.count()},
                        {"rate_hz", span_s > 0 ? static_cast<double>(published_age_us_.count() - 1) / span_s : 0.0},
                        {"age_at_publish_us", quantiles(published_age_us_)},
                        {"age_bound_at_publish_us", quantiles(age_bound_us_)},
                        {"clock_uncertainty_us", quantiles(uncertainty_us_)},
                        {"exchange_round_trip_us", quantiles(core_.round_trips_us())},
                        {"counts", counts}}
      .dump(2);
}

}  // namespace tether

#include "services/device_webxr/webxr_node.hpp"

#include <algorithm>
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
          if (core_.last_frame_on_host_us() != on_host_before && published_age_us_.size() < 1'000'000) {
            published_age_us_.push_back(static_cast<double>(ctx.now_us() - core_.last_frame_on_host_us()));
            uncertainty_us_.push_back(core_.last_uncertainty_us());
            if (!first_frame_us_) first_frame_us_ = in.recv_us, exchanges_before_frames_ = core_.round_trips_us().size();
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
nlohmann::json quantiles(std::vector<double> v) {
  if (v.empty()) return nullptr;
  std::sort(v.begin(), v.end());
  auto q = [&v](double p) { return v[std::min(v.size() - 1, static_cast<size_t>(p * static_cast<double>(v.size())))]; };
  return {{"count", v.size()}, {"p50", q(0.5)}, {"p99", q(0.99)}, {"max", v.back()}, {"min", v.front()}};
}
}  // namespace

std::string WebxrNode::stats_json() const {
  std::vector<double> bound(published_age_us_.size());
  for (size_t i = 0; i < bound.size(); ++i) bound[i] = published_age_us_[i] + uncertainty_us_[i];
  const double span_s = to_seconds(last_frame_us_ - first_frame_us_);
  nlohmann::json counts = nlohmann::json::object();
  for (const auto& [name, n] : core_.counts()) counts[name] = n;
  return nlohmann::json{
      {"samples_from_frames", published_age_us_.size()},
      {"rate_hz", span_s > 0 ? static_cast<double>(published_age_us_.size() - 1) / span_s : 0.0},
      {"age_at_publish_us", quantiles(published_age_us_)},
      {"age_bound_at_publish_us", quantiles(bound)},
      {"clock_uncertainty_us", quantiles(uncertainty_us_)},
      {"exchange_round_trip_us",  // from the first frame on: the page's start-up is not the transport
       quantiles({core_.round_trips_us().begin() +
                      static_cast<std::ptrdiff_t>(std::min(exchanges_before_frames_, core_.round_trips_us().size())),
                  core_.round_trips_us().end()})},
      {"counts", counts}}
      .dump(2);
}

}  // namespace tether

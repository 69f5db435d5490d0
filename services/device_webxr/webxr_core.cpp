#include "services/device_webxr/webxr_core.hpp"

#include <cmath>
#include <nlohmann/json.hpp>

#include "common/frames.hpp"
#include "common/wire_names.hpp"

namespace tether {

namespace {
bool read_doubles(const nlohmann::json& j, const char* key, size_t n, double* out) {
  const auto it = j.find(key);
  if (it == j.end() || !it->is_array() || it->size() != n) return false;
  for (size_t i = 0; i < n; ++i) {
    if (!(*it)[i].is_number()) return false;
    out[i] = (*it)[i].get<double>();
  }
  return true;
}
std::optional<WebxrFrame> parse_frame(const nlohmann::json& j, std::string* why) {
  auto fail = [why](const std::string& w) {
    if (why) *why = w;
    return std::nullopt;
  };
  WebxrFrame f;
  if (!j.contains("t") || !j["t"].is_number()) return fail("a frame without its time t");
  const double t = j["t"].get<double>();
  if (!std::isfinite(t) || t <= 0 || t > 9e15) return fail("a frame time t that is not a clock reading");
  f.page_us = static_cast<Micros>(std::llround(t));
  if (!j.contains("controllers") || !j["controllers"].is_array()) return fail("a frame without its controllers array");
  for (const auto& c : j["controllers"]) {
    if (!c.is_object() || !c.contains("hand") || !c["hand"].is_string()) return fail("a controller without its hand");
    WebxrController k;
    k.hand = c["hand"].get<std::string>();
    if (c.contains("p") && !c["p"].is_null()) {
      if (!read_doubles(c, "p", 3, k.position) || !read_doubles(c, "q", 4, k.orientation_xyzw))
        return fail("a controller pose that is not p[3] and q[4] numbers");
      k.has_pose = true;
      k.emulated = c.value("emulated", false);
    }
    if (c.contains("buttons")) {
      if (!c["buttons"].is_array()) return fail("buttons that are not an array");
      for (const auto& b : c["buttons"]) {
        if (!b.is_number()) return fail("a button value that is not a number");
        k.buttons.push_back(b.get<double>());
      }
    }
    f.controllers.push_back(std::move(k));
  }
  return f;
}

}  // namespace

WebxrButton WebxrButton::parse(const std::string& text) {
  WebxrButton b;
  if (text == "none") return b;
  const auto colon = text.find(':');
  const std::string hand = text.substr(0, colon);
  if (colon == std::string::npos || (hand != "lead" && hand != "other" && hand != "any"))
    throw ConfigError("webxr button \"" + text + "\": write lead:N, other:N, any:N or none");
  b.hand = hand == "lead" ? Hand::kLead : hand == "other" ? Hand::kOther : Hand::kAny;
  try {
    size_t used = 0;
    b.index = std::stoi(text.substr(colon + 1), &used);
    if (used != text.size() - colon - 1 || b.index < 0 || b.index > 31) throw std::invalid_argument("range");
  } catch (const std::exception&) {
    throw ConfigError("webxr button \"" + text + "\": the index must be a gamepad button number 0..31");
  }
  return b;
}

std::string WebxrButton::text() const {
  if (index < 0) return "none";
  return std::string(hand == Hand::kLead ? "lead" : hand == Hand::kOther ? "other" : "any") + ":" + std::to_string(index);
}

WebxrConfig WebxrConfig::from(Config& cfg) {
  WebxrConfig c;
  c.lead_hand =
      cfg.get_choice({"webxr.lead_hand", "", "the controller whose grip pose drives the arm"}, c.lead_hand, {"right", "left"});
  c.device_id = cfg.get_string({"webxr.device_id", "", "TETHER_DEVICE device_id (\"\": webxr_<lead_hand>)"}, c.device_id);
  c.clutch_threshold =
      cfg.get_double({"webxr.clutch_threshold", "", "squeeze value (0..1) that holds the clutch"}, c.clutch_threshold, 0.05, 1);
  c.max_frame_age_s = cfg.get_double({"webxr.max_frame_age_s", "s",
                                      "a frame older than this on receipt (upper bound: transit + clock uncertainty) "
                                      "is refused as stale"},
                                     c.max_frame_age_s, 0.001, 1);
  auto button = [&cfg](const char* key, const char* meaning, const WebxrButton& d) {
    return WebxrButton::parse(cfg.get_string({key, "", meaning}, d.text()));
  };
  c.ack = button("webxr.buttons.ack", "ACK (lead:N, other:N, any:N or none; 4 = A/X, 5 = B/Y, 3 = stick press)", c.ack);
  c.recenter = button("webxr.buttons.recenter", "recenter", c.recenter);
  c.stop = button("webxr.buttons.stop", "stop", c.stop);
  c.episode_start = button("webxr.buttons.episode_start", "episode start", c.episode_start);
  c.episode_stop = button("webxr.buttons.episode_stop", "episode stop", c.episode_stop);
  c.clock.window_s =
      cfg.get_double({"webxr.clock.window_s", "s", "clock exchanges kept for the headset's offset"}, c.clock.window_s, 1, 600);
  c.clock.min_exchanges =
      static_cast<int>(cfg.get_int({"webxr.clock.min_exchanges", "", "exchanges before the headset's clock counts as measured"},
                                   c.clock.min_exchanges, 1, 1000));
  return c;
}

WebxrCore::WebxrCore(WebxrConfig config) : cfg_(std::move(config)), device_id_(cfg_.resolved_device_id()), clock_(cfg_.clock) {}

void WebxrCore::on_connect() {
  clock_ = ClockOffsetEstimator(cfg_.clock);  // another page, another clock origin
  ack_ = stop_ = recenter_ = ep_start_ = ep_stop_ = false;
  clutch_blocked_ = true;  // a squeeze held through a reconnection is not a clutch
  last_page_us_ = 0;
}

device_sample_t WebxrCore::blank(Micros now_us) const {
  device_sample_t s{};
  s.trace.utime_acquire = now_us;
  s.device_id = device_id_;
  s.device_kind = device_sample_t::KIND_TRACKED_CONTROLLER;
  s.pose = pose_t{{0, 0, 0}, {1, 0, 0, 0}};
  s.confidence = 1.0f;
  return s;
}

device_sample_t WebxrCore::lost(device_sample_t s, const std::string& why) {
  s.pose_valid = false;
  s.tracking = device_sample_t::TRACKING_LOST;
  s.confidence = 0.0f;
  s.buttons &= ~device_sample_t::BUTTON_CLUTCH;  // no clutch without a pose
  s.trigger = 0;
  lost_reason_ = why;
  return s;
}

bool WebxrCore::pressed(const WebxrFrame& f, const WebxrButton& b) const {
  if (b.index < 0) return false;
  for (const auto& c : f.controllers) {
    const bool lead = c.hand == cfg_.lead_hand;
    if (b.hand == WebxrButton::Hand::kLead && !lead) continue;
    if (b.hand == WebxrButton::Hand::kOther && lead) continue;
    if (static_cast<size_t>(b.index) < c.buttons.size() && c.buttons[b.index] >= 0.5) return true;
  }
  return false;
}

void WebxrCore::edge(bool now, bool& was, int8_t kind, const std::string& label, Micros now_us) {
  if (now && !was) {
    operator_event_t e{};
    e.seq = event_seq_++;
    e.utime = now_us;
    e.source = device_id_;
    e.kind = kind;
    e.label = label;
    events_.push_back(e);
  }
  was = now;
}

device_sample_t WebxrCore::from_frame(const WebxrFrame& f, Micros now_us) {
  device_sample_t s = blank(now_us);
  s.trace.utime_device = f.page_us;
  lost_reason_.clear();

  // Buttons of either hand, as bits of the sample (the authority's edges) and as events.
  const bool ack = pressed(f, cfg_.ack), stop = pressed(f, cfg_.stop), recenter = pressed(f, cfg_.recenter);
  const bool ep_start = pressed(f, cfg_.episode_start), ep_stop = pressed(f, cfg_.episode_stop);
  if (ack) s.buttons |= device_sample_t::BUTTON_ACK;
  if (stop) s.buttons |= device_sample_t::BUTTON_STOP;
  if (recenter) s.buttons |= device_sample_t::BUTTON_RECENTER;
  if (ep_start || ep_stop) s.buttons |= device_sample_t::BUTTON_EPISODE;
  edge(ack, ack_, operator_event_t::KIND_ACK, "", now_us);
  edge(stop, stop_, operator_event_t::KIND_STOP, "", now_us);
  edge(recenter, recenter_, operator_event_t::KIND_RECENTER, "", now_us);
  edge(ep_start, ep_start_, operator_event_t::KIND_EPISODE_START, "", now_us);
  edge(ep_stop, ep_stop_, operator_event_t::KIND_EPISODE_STOP, "", now_us);

  const WebxrController* lead = nullptr;
  for (const auto& c : f.controllers)
    if (c.hand == cfg_.lead_hand) lead = &c;
  if (!lead) return lost(s, "no " + cfg_.lead_hand + " controller in the frame");
  if (!lead->has_pose) return lost(s, "the " + cfg_.lead_hand + " controller has no grip pose (tracking lost)");

  // xyzw (WebXR) -> wxyz (pose_t); refuse what the wire would refuse, with its reason.
  s.pose.position[0] = lead->position[0];
  s.pose.position[1] = lead->position[1];
  s.pose.position[2] = lead->position[2];
  s.pose.orientation[0] = lead->orientation_xyzw[3];
  s.pose.orientation[1] = lead->orientation_xyzw[0];
  s.pose.orientation[2] = lead->orientation_xyzw[1];
  s.pose.orientation[3] = lead->orientation_xyzw[2];
  if (const Check bad = check_pose(s.pose, "grip pose")) {
    counts_.add("frames.bad_pose." + bad->code);
    s.pose = pose_t{{0, 0, 0}, {1, 0, 0, 0}};
    return lost(s, bad->text);
  }
  s.pose_valid = true;
  s.tracking = lead->emulated ? device_sample_t::TRACKING_LIMITED : device_sample_t::TRACKING_OK;
  const auto value = [lead](size_t i) { return i < lead->buttons.size() ? lead->buttons[i] : 0.0; };
  const bool squeeze = value(1) >= cfg_.clutch_threshold;
  if (!squeeze) clutch_blocked_ = false;
  if (squeeze && !clutch_blocked_) s.buttons |= device_sample_t::BUTTON_CLUTCH;
  const double trigger = value(0);
  s.trigger = static_cast<float>(std::isfinite(trigger) ? std::clamp(trigger, 0.0, 1.0) : 0.0);
  return s;
}

std::optional<device_sample_t> WebxrCore::on_message(const std::string& text, Micros now_us, std::string* why) {
  auto refuse = [&](const std::string& counter, const std::string& w) -> std::optional<device_sample_t> {
    counts_.add(counter);
    if (why) *why = w;
    return std::nullopt;
  };
  nlohmann::json j = nlohmann::json::parse(text, nullptr, false);
  if (j.is_discarded() || !j.is_object() || !j.contains("type") || !j["type"].is_string())
    return refuse("frames.malformed", "a message that is not a JSON object with a type");
  const std::string type = j["type"].get<std::string>();
  if (type == "pong") {
    ClockExchange x;
    double t1 = 0, t2 = 0, t3 = 0;
    if (!j.contains("t1") || !j["t1"].is_number() || !j.contains("t2") || !j["t2"].is_number() || !j.contains("t3") ||
        !j["t3"].is_number())
      return refuse("pongs.malformed", "a pong without t1, t2 and t3");
    t1 = j["t1"].get<double>(), t2 = j["t2"].get<double>(), t3 = j["t3"].get<double>();
    x.t1 = static_cast<Micros>(std::llround(t1));
    x.t2 = static_cast<Micros>(std::llround(t2));
    x.t3 = static_cast<Micros>(std::llround(t3));
    x.t4 = now_us;
    std::string w;
    switch (clock_.add(x, &w)) {
      case ClockOffsetEstimator::Verdict::kAccepted:
        counts_.add("pongs");
        if (last_page_us_ != 0) round_trips_us_.add(static_cast<double>((x.t4 - x.t1) - (x.t3 - x.t2)));
        break;
      case ClockOffsetEstimator::Verdict::kRefused:
        return refuse("pongs.refused", "a clock exchange refused: " + w);
      case ClockOffsetEstimator::Verdict::kStep:
        counts_.add("clock.steps");
        if (why) *why = "the headset's clock stepped: " + w;
        break;
    }
    return std::nullopt;
  }
  if (type == "hello") {  // the page introduces itself (its user agent): nothing to publish
    counts_.add("page.hello");
    return std::nullopt;
  }
  if (type == "state") {  // the page says it cannot send frames (hidden, session ended)
    const std::string what = j.value("state", std::string("?"));
    if (what == "visible" || what == "session") return std::nullopt;
    if (what == "reset") {  // the reference space moved: a new frame, so a new clutch
      counts_.add("page.reset");
      clutch_blocked_ = true;
      bool was = false;
      edge(true, was, operator_event_t::KIND_RECENTER, "reference space reset", now_us);
      return std::nullopt;
    }
    counts_.add("lost.page_" + what);
    device_sample_t s = blank(now_us);
    s.seq = seq_++;
    s.trace.device_seq = s.seq;
    s.trace.utime_device = last_page_us_;  // no new measurement
    return lost(s, "the page is " + what);
  }
  if (type != "frame") return refuse("frames.malformed", "an unknown message type \"" + type + "\"");
  std::string w;
  const auto frame = parse_frame(j, &w);
  if (!frame) return refuse("frames.malformed", w);
  counts_.add("frames");

  const ClockOffset offset = clock_.estimate(now_us);
  device_sample_t s;
  if (!offset.valid) {
    s = lost(from_frame(*frame, now_us), "the headset's clock is not measured yet (clock_unmeasured)");
    counts_.add("frames.clock_unmeasured");
  } else {
    double uncertainty = 0;
    const Micros on_host = clock_.to_reference(frame->page_us, now_us, &uncertainty);
    last_age_us_ = static_cast<double>(now_us - on_host) + uncertainty;
    last_on_host_us_ = on_host;
    last_uncertainty_us_ = uncertainty;
    if (last_age_us_ > cfg_.max_frame_age_s * 1e6)
      return refuse("frames.stale", "a frame " + std::to_string(static_cast<int>(last_age_us_ / 1000)) +
                                        " ms old on receipt (over max_frame_age_s)");
    if (frame->page_us <= last_page_us_ && last_page_us_ != 0)
      return refuse("frames.out_of_order", "a frame not newer than the last one (its time went back)");
    s = from_frame(*frame, now_us);
  }
  last_page_us_ = frame->page_us;
  s.seq = seq_++;
  s.trace.device_seq = s.seq;
  return s;
}

device_sample_t WebxrCore::on_disconnect(Micros now_us, const std::string& why) {
  counts_.add("lost.disconnect");
  device_sample_t s = blank(now_us);
  s.seq = seq_++;
  s.trace.device_seq = s.seq;
  s.trace.utime_device = last_page_us_;
  return lost(s, "the page disconnected: " + why);
}

std::vector<operator_event_t> WebxrCore::take_events() {
  std::vector<operator_event_t> e;
  e.swap(events_);
  return e;
}

std::string WebxrCore::status_json(Micros now_us) const {
  const ClockOffset c = clock_.estimate(now_us);
  nlohmann::json j{{"type", "status"},
                   {"device_id", device_id_},
                   {"lost", lost_reason_},
                   {"frame_age_ms", last_age_us_ / 1000.0},
                   {"clock", {{"valid", c.valid}, {"uncertainty_ms", c.uncertainty_us / 1000.0}, {"exchanges", c.exchanges}}}};
  if (have_authority_) {
    j["authority"] = {{"state", authority_state_name(authority_.state)},
                      {"reason", authority_.reason_text},
                      {"sample_age_ms", authority_.sample_age_s * 1000.0},
                      {"scale", authority_.scale}};
  }
  if (have_state_) j["follower"] = {{"tcp_m", {tcp_.position[0], tcp_.position[1], tcp_.position[2]}}, {"gripper", gripper_}};
  return j.dump();
}

}  // namespace tether

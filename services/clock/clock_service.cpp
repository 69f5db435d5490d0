#include "services/clock/clock_service.hpp"

#include <algorithm>
#include <cstdio>

#include "common/host_clocks.hpp"

namespace tether {

ClockServiceConfig ClockServiceConfig::from(Config& cfg) {
  ClockServiceConfig c;
  c.role = cfg.get_choice({"clock.role", "", "`reference` on the robot's host (it measures), `responder` on every other host"},
                          c.role, {"reference", "responder"});
  c.exchange_rate_hz =
      cfg.get_double({"clock.exchange_rate_hz", "Hz", "four-timestamp requests (reference only)"}, c.exchange_rate_hz, 1, 1000);
  c.publish_rate_hz =
      cfg.get_double({"clock.publish_rate_hz", "Hz", "`TETHER_CLOCK`, one message per remote host"}, c.publish_rate_hz, 1, 100);
  c.max_silence_s =
      cfg.get_double({"clock.max_silence_s", "s", "a host that answered nothing for this long is published as not measured"},
                     c.max_silence_s, 0.05, 60);
  c.request_timeout_s =
      cfg.get_double({"clock.request_timeout_s", "s", "a reply to an older request is refused"}, c.request_timeout_s, 0.01, 60);
  auto& e = c.estimator;
  e.window_s = cfg.get_double({"clock.window_s", "s", "exchanges kept, by their reference time"}, e.window_s, 1, 3600);
  e.min_exchanges = static_cast<int>(
      cfg.get_int({"clock.min_exchanges", "", "exchanges in the window before an estimate is valid"}, e.min_exchanges, 1, 10000));
  e.drift_prior_ppm = cfg.get_double(
      {"clock.drift_prior_ppm", "ppm", "|rate difference| of two free-running clocks at most: the drift error until estimated"},
      e.drift_prior_ppm, 0, 10000);
  e.min_drift_span_s = cfg.get_double({"clock.min_drift_span_s", "s", "span of exchanges from which the drift is estimated"},
                                      e.min_drift_span_s, 0.1, 3600);
  e.drift_floor_ppm =
      cfg.get_double({"clock.drift_floor_ppm", "ppm", "the estimated drift's error at least"}, e.drift_floor_ppm, 0, 10000);
  e.step_margin_us =
      cfg.get_double({"clock.step_margin_us", "us", "an exchange this far outside the window's bounds is a clock step"},
                     e.step_margin_us, 1, 1e9);
  return c;
}

ClockReference::ClockReference(ClockServiceConfig config, std::string instance, std::string host)
    : cfg_(std::move(config)), instance_(std::move(instance)), host_(std::move(host)) {}

clock_exchange_t ClockReference::request(Micros now_us) {
  while (!outstanding_.empty() && now_us - outstanding_.front() > from_seconds(cfg_.request_timeout_s)) outstanding_.pop_front();
  if (outstanding_.empty() || now_us > outstanding_.back()) outstanding_.push_back(now_us);
  clock_exchange_t q{};
  q.kind = clock_exchange_t::KIND_REQUEST;
  q.reference = instance_;
  q.reference_host = host_;
  q.t1 = now_us;
  return q;
}

bool ClockReference::on_reply(const clock_exchange_t& r, Micros now_us, std::string* why) {
  auto say = [why](std::string text) {
    if (why) *why = std::move(text);
    return false;
  };
  if (r.kind != clock_exchange_t::KIND_REPLY || r.reference != instance_) return say("not a reply to this reference");
  if (r.remote_host == host_) return say("a reply from this host (a responder next to the reference measures nothing)");
  if (!std::binary_search(outstanding_.begin(), outstanding_.end(), r.t1) || now_us - r.t1 > from_seconds(cfg_.request_timeout_s))
    return say("t1 = " + std::to_string(r.t1) + " was not sent, or is older than the request timeout (replayed or late)");
  Remote& h = remotes_[r.remote_host];
  if (!h.answered.insert(r.t1).second) return say("a second reply from " + r.remote_host + " to one request");
  while (!h.answered.empty() && now_us - *h.answered.begin() > from_seconds(cfg_.request_timeout_s))
    h.answered.erase(h.answered.begin());
  std::string reason;
  const auto verdict = h.estimator.add(ClockExchange{r.t1, r.t2, r.t3, now_us}, &reason);
  if (verdict == ClockOffsetEstimator::Verdict::kRefused) return say(r.remote_host + ": " + reason);
  if (verdict == ClockOffsetEstimator::Verdict::kStep) {
    ++h.steps;
    h.step_text = std::string(kClockStepText) + r.remote_host + ": " + reason;
  }
  h.last_reply_us = now_us;
  h.last_t3_us = r.t3;
  if (verdict == ClockOffsetEstimator::Verdict::kStep) return say(h.step_text);
  return true;
}

std::vector<clock_offset_t> ClockReference::estimates(Micros now_us) const {
  std::vector<clock_offset_t> out;
  for (const auto& [host, h] : remotes_) {
    const ClockOffset e = h.estimator.estimate(now_us);
    clock_offset_t m{};
    m.utime = now_us;
    m.reference_host = host_;
    m.remote_host = host;
    m.method = "exchange";
    const double silent_s = to_seconds(now_us - h.last_reply_us);
    m.valid = e.valid && silent_s <= cfg_.max_silence_s;
    m.offset_us = e.offset_us;
    m.uncertainty_us = e.uncertainty_us;
    m.drift_ppm = e.drift_ppm;
    m.drift_error_ppm = e.drift_error_ppm;
    m.min_round_trip_us = e.min_round_trip_us;
    m.exchanges = e.exchanges;
    m.steps = h.steps;
    m.refused = h.estimator.refused();
    m.utime_remote_newest = h.last_t3_us;
    if (!m.valid) {
      char text[200];
      if (silent_s > cfg_.max_silence_s)
        std::snprintf(text, sizeof text, "host %s answered no clock request for %.1f s", host.c_str(), silent_s);
      else
        std::snprintf(text, sizeof text, "%s (%d of %d exchanges since)", h.steps ? h.step_text.c_str() : "measuring",
                      e.exchanges, cfg_.estimator.min_exchanges);
      m.status_text = text;
    } else {
      m.status_text = h.step_text;
    }
    out.push_back(std::move(m));
  }
  return out;
}

int64_t ClockReference::steps_total() const {
  int64_t n = 0;
  for (const auto& [host, h] : remotes_) n += h.steps;
  return n;
}

clock_exchange_t clock_reply(const clock_exchange_t& request, const std::string& host, Micros t2_us, Micros t3_us) {
  clock_exchange_t r = request;
  r.kind = clock_exchange_t::KIND_REPLY;
  r.remote_host = host;
  r.t2 = t2_us;
  r.t3 = std::max(t3_us, t2_us);
  return r;
}

}  // namespace tether

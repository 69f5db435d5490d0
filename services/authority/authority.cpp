#include "services/authority/authority.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>

#include "common/host_clocks.hpp"
#include "common/validate.hpp"
#include "common/wire_names.hpp"

namespace tether {

using W = watchdog_event_t;
using A = authority_t;

namespace {
constexpr Micros kAckMaxAge_us = 1'000'000;  // an operator event older than this is not an ACK now
}  // namespace

AuthorityConfig AuthorityConfig::from(Config& cfg) {
  AuthorityConfig c;
  c.device_rate_hz = cfg.get_double({"authority.device_rate_hz", "Hz", "budgets default from it"}, c.device_rate_hz, 1, 2000);
  c.soft_age_s = cfg.get_double({"authority.soft_age_s", "s", "DEGRADED over it (0 = 3 device periods, 33 ms at 90 Hz)"},
                                c.soft_age_s, 0, 10);
  c.hard_age_s = cfg.get_double({"authority.hard_age_s", "s", "REVOKED over it (0 = 9 device periods, 100 ms at 90 Hz)"},
                                c.hard_age_s, 0, 10);
  c.soft_confidence = cfg.get_double({"authority.soft_confidence", "", "DEGRADED / REVOKED under them"}, c.soft_confidence, 0, 1);
  c.hard_confidence = cfg.get_double({"authority.hard_confidence", "", "DEGRADED / REVOKED under them"}, c.hard_confidence, 0, 1);
  c.missed_samples_soft = static_cast<int>(
      cfg.get_int({"authority.missed_samples_soft", "", "DEGRADED on missed samples"}, c.missed_samples_soft, 1, 1000));
  c.missed_window_s =
      cfg.get_double({"authority.missed_window_s", "s", "DEGRADED on missed samples"}, c.missed_window_s, 0.01, 60);
  c.frozen_samples = static_cast<int>(
      cfg.get_int({"authority.frozen_samples", "", "same device stamp this often: REVOKED"}, c.frozen_samples, 2, 1000));
  c.arm_samples =
      static_cast<int>(cfg.get_int({"authority.arm_samples", "", "K fresh valid samples to re-arm"}, c.arm_samples, 1, 10000));
  c.recover_samples = static_cast<int>(
      cfg.get_int({"authority.recover_samples", "", "N good samples DEGRADED → ACTIVE"}, c.recover_samples, 1, 10000));
  c.degraded_scale = cfg.get_double({"authority.degraded_scale", "", "motion scale while DEGRADED"}, c.degraded_scale, 0, 1);
  c.heartbeat_timeout_s = cfg.get_double({"authority.heartbeat_timeout_s", "s", "a required service silent this long: REVOKED"},
                                         c.heartbeat_timeout_s, 0.05, 60);
  c.required_services = cfg.get_strings({"authority.required_services", "",
                                         "services whose heartbeats motion needs: one stale or missing revokes "
                                         "(`required_service_stale`); the lockstep session requires servo and follower-sim"},
                                        c.required_services);
  c.per_host_services = cfg.get_strings(
      {"authority.per_host_services", "",
       "services that run once on every host: two instances on two hosts are not a duplicate (every other service is one "
       "in the cell)"},
      c.per_host_services);
  c.publish_rate_hz =
      cfg.get_double({"authority.publish_rate_hz", "Hz", "`TETHER_AUTHORITY` when no device sample arrives (the floor)"},
                     c.publish_rate_hz, 1, 2000);
  c.publish_on_sample = cfg.get_bool({"authority.publish_on_sample", "",
                                      "also publish `TETHER_AUTHORITY` on every device sample: its verdict on that sample, "
                                      "which the servo waits for before it commands the sample's target at once"},
                                     c.publish_on_sample);
  c.command_service = cfg.get_string(
      {"authority.command_service", "", "the service whose live instance is announced as the lease holder"}, c.command_service);
  c.lease_rate_hz = cfg.get_double(
      {"authority.lease_rate_hz", "Hz", "`TETHER_LEASE` (and on change); at least 3, since a lease is valid 0.35 s"},
      c.lease_rate_hz, 3, 1000);  // >= 3: its max age is 0.35 s
  c.forgery_burst = static_cast<int>(cfg.get_int({"authority.forgery_burst", "",
                                                  "this many seal failures (unsealed, bad MAC, replayed, stale, unknown key) on "
                                                  "the authority's inputs within the window: REVOKED (`bus_forgery`)"},
                                                 c.forgery_burst, 1, 100000));
  c.forgery_window_s =
      cfg.get_double({"authority.forgery_window_s", "s", "the window of `forgery_burst`"}, c.forgery_window_s, 0.01, 60);
  if (c.hard_confidence > c.soft_confidence)
    throw ConfigError(cfg.source() + ": authority.hard_confidence must not exceed soft_confidence");
  if (c.soft_age_s > 0 && c.hard_age_s > 0 && c.soft_age_s >= c.hard_age_s)
    throw ConfigError(cfg.source() + ": authority.soft_age_s must be below hard_age_s");
  return c;
}

Micros AuthorityConfig::soft_age_us() const {
  return soft_age_s > 0 ? from_seconds(soft_age_s) : 3 * period_from_rate_hz(device_rate_hz);
}
Micros AuthorityConfig::hard_age_us() const {
  return hard_age_s > 0 ? from_seconds(hard_age_s) : 9 * period_from_rate_hz(device_rate_hz);
}

namespace {
struct ReasonName {
  int16_t code;
  const char* name;
};
constexpr ReasonName kReasonNames[] = {
    {W::REASON_STARTUP, "startup"},
    {W::REASON_ARMED, "armed"},
    {W::REASON_CLUTCH_ENGAGED, "clutch_engaged"},
    {W::REASON_CLUTCH_RELEASED, "clutch_released"},
    {W::REASON_RECOVERED, "recovered"},
    {W::REASON_AGE_SOFT, "age_soft"},
    {W::REASON_CONFIDENCE_SOFT, "confidence_soft"},
    {W::REASON_MISSED_SAMPLES, "missed_samples"},
    {W::REASON_AGE_HARD, "age_hard"},
    {W::REASON_FROZEN_DEVICE_STAMP, "frozen_device_stamp"},
    {W::REASON_SEQ_REPEATED, "seq_repeated"},
    {W::REASON_SEQ_BACKWARDS, "seq_backwards"},
    {W::REASON_TRACKING_LOST, "tracking_lost"},
    {W::REASON_NON_FINITE, "non_finite"},
    {W::REASON_CONFIDENCE_HARD, "confidence_hard"},
    {W::REASON_HEARTBEAT_LOST, "heartbeat_lost"},
    {W::REASON_OPERATOR_STOP, "operator_stop"},
    {W::REASON_INVALID_SAMPLE, "invalid_sample"},
    {W::REASON_REQUESTED, "requested"},
    {W::REASON_TRACKING_LIMITED, "tracking_limited"},
    {W::REASON_DUPLICATE_SERVICE, "duplicate_service"},
    {W::REASON_BUS_FORGERY, "bus_forgery"},
    {W::REASON_CLOCK_UNMEASURED, "clock_unmeasured"},
    {W::REASON_CLOCK_STEP, "clock_step"},
};
}  // namespace

const char* watchdog_reason_name(int16_t reason) {
  for (const auto& r : kReasonNames)
    if (r.code == reason) return r.name;
  return "unknown";
}

int16_t watchdog_reason_from_name(const std::string& name) {
  for (const auto& r : kReasonNames)
    if (name == r.name) return r.code;
  return -1;
}

int8_t authority_state_from_name(const std::string& name) {
  for (int8_t s : {A::STATE_REVOKED, A::STATE_HOLD, A::STATE_ACTIVE, A::STATE_DEGRADED})
    if (name == authority_state_name(s)) return s;
  return -1;
}

watchdog_event_t to_watchdog_event(const AuthorityTransition& t, int64_t seq) {
  watchdog_event_t e{};
  e.seq = seq;
  e.utime = t.utime;
  e.from_state = t.from;
  e.to_state = t.to;
  e.reason = t.reason;
  e.reason_text = t.text;
  e.sample_age_s = t.sample_age_s;
  e.missed_samples = t.missed;
  e.device_seq = t.device_seq;
  return e;
}

AuthorityMonitor::AuthorityMonitor(AuthorityConfig config, Micros now_us)
    : cfg_(std::move(config)), since_(now_us), revoked_at_(now_us), start_us_(now_us) {}

// The larger of the time since the newest sample arrived and the time since it was acquired.
Micros AuthorityMonitor::newest_sample_age(Micros now) const {
  const Micros since_arrival = now - last_sample_rx_;
  return last_acquire_ > 0 ? std::max(since_arrival, now - last_acquire_) : since_arrival;
}

double AuthorityMonitor::sample_age_s(Micros now) const {
  return have_sample_ ? to_seconds(newest_sample_age(now)) : std::numeric_limits<double>::infinity();
}

double AuthorityMonitor::scale() const {
  if (state_ == A::STATE_ACTIVE) return 1.0;
  if (state_ == A::STATE_DEGRADED) return cfg_.degraded_scale;
  return 0.0;
}

void AuthorityMonitor::go(int8_t to, int16_t reason, const std::string& text, Micros now) {
  if (to == state_) {
    if (to == A::STATE_REVOKED) {
      // New fault evidence while revoked: the reason says what is wrong now, and an ACK given
      // before it no longer counts (recovery needs an ACK after the fault).
      reason_ = reason;
      reason_text_ = text;
      revoked_at_ = now;
      acked_ = false;
      fresh_valid_ = 0;
    }
    return;
  }
  AuthorityTransition t{state_,          to, reason, text, now, have_sample_ ? sample_age_s(now) : -1.0, missed_in_window(now),
                        last_device_seq_};
  transitions_.push_back(t);
  state_ = to;
  reason_ = reason;
  reason_text_ = text;
  since_ = now;
  if (to == A::STATE_REVOKED) {
    revoked_at_ = now;
    acked_ = false;  // recovery needs an ACK after this fault
    fresh_valid_ = 0;
  }
  if (to == A::STATE_ACTIVE && t.from == A::STATE_HOLD) ++grant_epoch_;
  good_run_ = 0;
}

int AuthorityMonitor::missed_in_window(Micros now) const {
  int64_t n = 0;
  for (const auto& [when, missed] : gaps_)
    if (now - when <= from_seconds(cfg_.missed_window_s)) n += missed;
  return static_cast<int>(n);
}

void AuthorityMonitor::on_unmeasured_clock(const std::string& text, bool step, Micros now_us) {
  clock_refused_at_ = now_us;
  clock_refusal_ = {step ? W::REASON_CLOCK_STEP : W::REASON_CLOCK_UNMEASURED, text};
  revoke(clock_refusal_.first, text, now_us);
}

void AuthorityMonitor::on_invalid_device(const std::string& code, Micros now) {
  fresh_valid_ = 0;
  good_run_ = 0;
  const int16_t reason = code == "non_finite" ? W::REASON_NON_FINITE : W::REASON_INVALID_SAMPLE;
  revoke(reason, "device sample rejected: " + code, now);
}

void AuthorityMonitor::on_seal_failure(const std::string& channel, const std::string& code, Micros now) {
  const Micros window = from_seconds(cfg_.forgery_window_s);
  std::erase_if(forgeries_, [&](Micros t) { return now - t > window; });
  if (forgeries_.size() < static_cast<size_t>(cfg_.forgery_burst)) forgeries_.push_back(now);  // bounded
  if (forgeries_.size() < static_cast<size_t>(cfg_.forgery_burst) || state_ == authority_t::STATE_REVOKED) return;
  revoke(W::REASON_BUS_FORGERY,
         std::to_string(forgeries_.size()) + " messages failed their seal within " +
             std::to_string(static_cast<int>(cfg_.forgery_window_s * 1000)) + " ms, the last on " + channel + " (" + code + ")",
         now);
}

void AuthorityMonitor::on_device(const device_sample_t& s, Micros now) {
  // Sequence first: a repeated or backwards seq means the stream is not what it claims.
  if (last_seq_ >= 0 && s.seq == last_seq_) {
    revoke(W::REASON_SEQ_REPEATED, "device seq " + std::to_string(s.seq) + " repeated", now);
    fresh_valid_ = 0;
    return;
  }
  if (last_seq_ >= 0 && s.seq < last_seq_) {
    revoke(W::REASON_SEQ_BACKWARDS, "device seq went back from " + std::to_string(last_seq_) + " to " + std::to_string(s.seq),
           now);
    fresh_valid_ = 0;
    // The new numbering is the stream from now on (a restarted device starts again at 0):
    // without this, a restarted leader could never re-arm. The revoke and its ACK still stand.
    last_seq_ = s.seq;
    return;
  }
  if (last_seq_ >= 0 && s.seq > last_seq_ + 1) {
    gaps_.emplace_back(now, s.seq - last_seq_ - 1);
  }
  gaps_.erase(std::remove_if(gaps_.begin(), gaps_.end(),
                             [&](const auto& g) { return now - g.first > from_seconds(cfg_.missed_window_s); }),
              gaps_.end());
  same_stamp_ = (have_sample_ && s.trace.utime_device == last_device_stamp_) ? same_stamp_ + 1 : 0;
  last_seq_ = s.seq;
  last_device_seq_ = s.seq;
  last_device_stamp_ = s.trace.utime_device;
  have_sample_ = true;
  last_sample_rx_ = now;
  last_buttons_ = s.buttons;
  last_acquire_ = s.trace.utime_acquire;

  // Operator stop and ack buttons (edges).
  const bool stop_button = s.buttons & device_sample_t::BUTTON_STOP;
  const bool ack_button = s.buttons & device_sample_t::BUTTON_ACK;
  if (stop_button && !prev_stop_button_) revoke(W::REASON_OPERATOR_STOP, "operator stop button", now);
  if (ack_button && !prev_ack_button_ && state_ == A::STATE_REVOKED && now > revoked_at_) acked_ = true;
  prev_stop_button_ = stop_button;
  prev_ack_button_ = ack_button;

  // Hard faults.
  bool hard = false;
  // Age from the acquire stamp: a sample that arrives on time but was taken long ago (a relay
  // delaying everything by a constant) is stale; so is one stamped in the future.
  const Micros acquired_age = s.trace.utime_acquire > 0 ? now - s.trace.utime_acquire : 0;
  if (acquired_age > cfg_.hard_age_us() || acquired_age < -cfg_.hard_age_us()) {
    char b[112];
    std::snprintf(b, sizeof b, "sample acquired %.0f ms before it arrived (hard budget %.0f ms)", acquired_age / 1e3,
                  cfg_.hard_age_us() / 1e3);
    revoke(W::REASON_AGE_HARD, b, now);
    hard = true;
  } else if (same_stamp_ + 1 >= cfg_.frozen_samples) {
    revoke(W::REASON_FROZEN_DEVICE_STAMP, "device stamp frozen for " + std::to_string(same_stamp_ + 1) + " samples", now);
    hard = true;
  } else if (s.tracking == device_sample_t::TRACKING_LOST) {
    revoke(W::REASON_TRACKING_LOST, "tracking lost", now);
    hard = true;
  } else if (s.confidence < cfg_.hard_confidence) {
    char b[96];
    std::snprintf(b, sizeof b, "confidence %.2f under the hard floor %.2f", s.confidence, cfg_.hard_confidence);
    revoke(W::REASON_CONFIDENCE_HARD, b, now);
    hard = true;
  } else if (s.device_kind == device_sample_t::KIND_TRACKED_CONTROLLER && !s.pose_valid) {
    revoke(W::REASON_INVALID_SAMPLE, "tracked controller sample without a valid pose", now);
    hard = true;
  }
  if (hard || stop_button) {
    fresh_valid_ = 0;
    return;
  }

  const bool limited = s.tracking == device_sample_t::TRACKING_LIMITED;
  const bool stamp_late = acquired_age > cfg_.soft_age_us();
  const bool soft_bad =
      s.confidence < cfg_.soft_confidence || limited || stamp_late || missed_in_window(now) >= cfg_.missed_samples_soft;
  ++fresh_valid_;
  good_run_ = soft_bad ? 0 : good_run_ + 1;

  switch (state_) {
    case A::STATE_REVOKED:
      if (fresh_valid_ >= cfg_.arm_samples && !clutch() && acked_ && required_alive(now))
        go(A::STATE_HOLD, W::REASON_ARMED, "armed: fresh samples, clutch released, acknowledged", now);
      break;
    case A::STATE_HOLD:
      // A level, not an edge: a clutch held while samples recover (missed samples after a fault)
      // grants as soon as they are good. The mapper takes its new origin on the grant epoch.
      if (clutch() && !soft_bad) go(A::STATE_ACTIVE, W::REASON_CLUTCH_ENGAGED, "clutch engaged", now);
      break;
    case A::STATE_ACTIVE:
      if (!clutch()) {
        go(A::STATE_HOLD, W::REASON_CLUTCH_RELEASED, "clutch released", now);
      } else if (soft_bad) {
        if (limited)
          go(A::STATE_DEGRADED, W::REASON_TRACKING_LIMITED, "tracking limited", now);
        else if (s.confidence < cfg_.soft_confidence)
          go(A::STATE_DEGRADED, W::REASON_CONFIDENCE_SOFT, "confidence under the soft floor", now);
        else if (stamp_late)
          go(A::STATE_DEGRADED, W::REASON_AGE_SOFT,
             "sample acquired " + std::to_string(acquired_age / 1000) + " ms before it arrived", now);
        else
          go(A::STATE_DEGRADED, W::REASON_MISSED_SAMPLES, std::to_string(missed_in_window(now)) + " samples missed", now);
      }
      break;
    case A::STATE_DEGRADED:
      if (!clutch())
        go(A::STATE_HOLD, W::REASON_CLUTCH_RELEASED, "clutch released", now);
      else if (good_run_ >= cfg_.recover_samples)
        go(A::STATE_ACTIVE, W::REASON_RECOVERED, "recovered: " + std::to_string(good_run_) + " good samples", now);
      break;
  }
}

void AuthorityMonitor::on_operator(const operator_event_t& e, Micros now) {
  if (e.kind == operator_event_t::KIND_STOP) revoke(W::REASON_OPERATOR_STOP, "operator stop (" + e.source + ")", now);
  // An ACK stamped long ago (a log replayed onto the bus) is not the operator acknowledging now.
  const bool fresh = e.utime <= 0 || stamp_fresh(e.utime, now, kAckMaxAge_us);  // 0: a tool that stamps nothing
  if (e.kind == operator_event_t::KIND_ACK && fresh && state_ == A::STATE_REVOKED && now > revoked_at_) acked_ = true;
}

void AuthorityMonitor::on_heartbeat(const heartbeat_t& h, Micros now) {
  if (h.status == heartbeat_t::STATUS_STOPPING) {
    heartbeats_[h.service] = -1;  // said goodbye: treated as lost at once
    seen_[h.service].erase(h.instance);
    return;
  }
  auto& inst = seen_[h.service][h.instance];
  if (inst.first < 0) inst.first = now;
  inst.last = now;
  check_duplicates(h.service, now);
  const bool required =
      std::find(cfg_.required_services.begin(), cfg_.required_services.end(), h.service) != cfg_.required_services.end() ||
      process_down_.count(h.service) || motion_processes_.count(h.service);
  auto& seen = instances_[h.service];
  if (required && !seen.empty() && seen != h.instance)
    revoke(W::REASON_HEARTBEAT_LOST,
           "required service '" + h.service + "' restarted or duplicated (new instance " + h.instance + ")", now);
  seen = h.instance;
  heartbeats_[h.service] = now;
}

void AuthorityMonitor::on_process(const process_status_v2_t& p, Micros now) {
  const bool required = p.required_for_motion || std::find(cfg_.required_services.begin(), cfg_.required_services.end(),
                                                           p.service) != cfg_.required_services.end();
  if (!required) return;
  motion_processes_.insert(p.service);
  if (p.state == process_status_t::STATE_RUNNING) {
    process_down_.erase(p.service);
    return;
  }
  // Down (exited, restarting, failed, stopped) or not ready yet: no motion until it is back,
  // heard again, and the operator has acknowledged.
  // Revoke on news (a new state or reason), not on the 1 Hz repeats of the same status.
  const std::string what = std::string(process_state_name(p.state)) + " (" + p.reason + ")";
  auto it = process_down_.find(p.service);
  const bool news = it == process_down_.end() || it->second != what;
  process_down_[p.service] = what;
  heartbeats_[p.service] = -1;
  // Every report of the outage is fault evidence: an ACK given while the service is down does not
  // carry over to when it is back (the reason text only changes on news).
  if (news || state_ != A::STATE_REVOKED) {
    revoke(W::REASON_HEARTBEAT_LOST, "required service '" + p.service + "' is " + what, now);
  } else {
    acked_ = false;
    revoked_at_ = now;
  }
}

std::vector<std::string> AuthorityMonitor::live_instances(const std::string& service, Micros now) const {
  std::vector<std::string> out;
  auto it = seen_.find(service);
  if (it == seen_.end()) return out;
  for (const auto& [name, t] : it->second)
    if (now - t.last <= from_seconds(cfg_.heartbeat_timeout_s)) out.push_back(name);
  return out;
}

// A restart is one instance ending before the next begins; a duplicate is two that heartbeat
// after each other's start (a second servo, a second authority, a log replayed onto the bus).
void AuthorityMonitor::check_duplicates(const std::string& service, Micros now) {
  const auto live = live_instances(service, now);
  const auto& seen = seen_[service];
  // Every service is one in the whole cell, but those that run once on every host (the clock).
  const bool one_per_cell =
      std::find(cfg_.per_host_services.begin(), cfg_.per_host_services.end(), service) == cfg_.per_host_services.end();
  std::string a, b;
  for (size_t i = 0; i < live.size() && a.empty(); ++i)
    for (size_t j = i + 1; j < live.size(); ++j) {
      if (!one_per_cell && host_of_instance(live[i]) != host_of_instance(live[j])) continue;
      const InstanceSeen& x = seen.at(live[i]);
      const InstanceSeen& y = seen.at(live[j]);
      if (x.last > y.first && y.last > x.first) {
        a = live[i];
        b = live[j];
        break;
      }
    }
  if (a.empty()) {
    duplicates_.erase(service);
    return;
  }
  const bool news = duplicates_.insert(service).second;
  if (news) ++duplicates_detected_;
  if (news || state_ != A::STATE_REVOKED)
    revoke(W::REASON_DUPLICATE_SERVICE, "two instances of '" + service + "' on the bus: " + a + " and " + b, now);
}

bool AuthorityMonitor::required_alive(Micros now) const {
  if (!process_down_.empty() || !duplicates_.empty()) return false;
  for (const auto& svc : cfg_.required_services) {
    auto it = heartbeats_.find(svc);
    if (it == heartbeats_.end() || it->second < 0 || now - it->second > from_seconds(cfg_.heartbeat_timeout_s)) return false;
  }
  return true;
}

void AuthorityMonitor::on_episode(const episode_event_t& e, Micros now) {
  if (e.kind == episode_event_t::KIND_RESET) revoke(W::REASON_REQUESTED, "episode reset (" + e.episode_id + ")", now);
}

void AuthorityMonitor::evaluate(Micros now) {
  for (const auto& svc : cfg_.required_services) {
    auto it = heartbeats_.find(svc);
    const bool never = it == heartbeats_.end();
    const Micros last = never ? start_us_ : it->second;
    if (last < 0 || now - last > from_seconds(cfg_.heartbeat_timeout_s)) {
      // Every evaluation of the outage voids an ACK given during it (revoke() while REVOKED).
      revoke(W::REASON_HEARTBEAT_LOST, "no heartbeat from required service '" + svc + "'", now);
      fresh_valid_ = 0;
      return;
    }
  }
  for (auto it = duplicates_.begin(); it != duplicates_.end();) {  // a duplicate clears once one instance is gone
    const std::string svc = *it++;
    check_duplicates(svc, now);
  }
  if (!have_sample_) return;
  const Micros age = newest_sample_age(now);
  if (age > cfg_.hard_age_us()) {
    char b[96];
    std::snprintf(b, sizeof b, "newest sample %.0f ms old (hard budget %.0f ms)", age / 1e3, cfg_.hard_age_us() / 1e3);
    // While the device is silent every evaluation is fault evidence: an ACK given during the
    // silence does not re-arm a device that comes back (it needs one after it is back). Samples
    // that arrive but are refused for their clock are not silence: the reason stays the clock's.
    if (clock_refused_at_ > 0 && now - clock_refused_at_ <= cfg_.hard_age_us())
      revoke(clock_refusal_.first, clock_refusal_.second, now);
    else
      revoke(W::REASON_AGE_HARD, b, now);
    fresh_valid_ = 0;
  } else if (age > cfg_.soft_age_us() && state_ == A::STATE_ACTIVE) {
    char b[96];
    std::snprintf(b, sizeof b, "newest sample %.0f ms old (soft budget %.0f ms)", age / 1e3, cfg_.soft_age_us() / 1e3);
    go(A::STATE_DEGRADED, W::REASON_AGE_SOFT, b, now);
  }
}

authority_t AuthorityMonitor::message(Micros now) const {
  authority_t a{};
  a.utime = now;
  a.state = state_;
  a.reason = reason_;
  a.reason_text = reason_text_;
  a.scale = scale();
  a.sample_age_s = have_sample_ ? sample_age_s(now) : -1.0;
  a.missed_samples = missed_in_window(now);
  a.grant_epoch = grant_epoch_;
  a.since_utime = since_;
  return a;
}

// The one live instance of the command service; while a restart overlaps (the old instance not
// yet timed out) the newest one, since the old one is gone or about to be. "" while none is
// heard or two are (a duplicate). No allocation: the node asks at every tick.
const std::string& AuthorityMonitor::lease_holder(Micros now, int32_t* live_count) const {
  static const std::string kNone;
  const std::string* newest = &kNone;
  Micros newest_first = -1;
  int32_t live = 0;
  if (auto it = seen_.find(cfg_.command_service); it != seen_.end())
    for (const auto& [name, t] : it->second)
      if (now - t.last <= from_seconds(cfg_.heartbeat_timeout_s)) {
        ++live;
        if (t.first > newest_first) {
          newest_first = t.first;
          newest = &name;
        }
      }
  const bool duplicate = duplicates_.count(cfg_.command_service) > 0;
  if (live_count) *live_count = duplicate ? live : std::min(live, 1);
  return duplicate ? kNone : *newest;
}

command_lease_t AuthorityMonitor::lease(Micros now) const {
  command_lease_t l{};
  l.utime = now;
  l.service = cfg_.command_service;
  l.holder = lease_holder(now, &l.num_instances);
  l.authority_state = state_;
  return l;
}

std::vector<AuthorityTransition> AuthorityMonitor::take_transitions() {
  std::vector<AuthorityTransition> t;
  t.swap(transitions_);
  return t;
}

}  // namespace tether

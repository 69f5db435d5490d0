#include "common/host_clocks.hpp"

#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>

namespace tether {

std::string_view host_of_instance(std::string_view instance) {
  const size_t at = instance.find('@');
  if (at == std::string_view::npos) return {};
  std::string_view rest = instance.substr(at + 1);
  const size_t end = rest.find_first_of(":+#");
  return end == std::string_view::npos ? rest : rest.substr(0, end);
}

std::string this_host() {
  if (const char* h = std::getenv("TETHER_HOST"); h && *h) return h;
  char host[256] = "host";
  gethostname(host, sizeof host - 1);
  host[sizeof host - 1] = 0;
  return host;
}

HostClocks::HostClocks(std::string own_host, double max_estimate_age_s)
    : own_(std::move(own_host)), max_age_us_(from_seconds(max_estimate_age_s)) {}

bool HostClocks::fresh(const clock_offset_t& m, Micros now_us) const {
  if (own_ == m.reference_host) return stamp_fresh(m.utime, now_us, max_age_us_);
  if (own_ == m.remote_host) return stamp_fresh(m.utime_remote_newest, now_us, max_age_us_);
  // A third host: the message's stamp read through this host's own estimate.
  const auto local = to_local(m.utime, m.reference_host, now_us);
  return local && stamp_fresh(local->us, now_us, max_age_us_ + static_cast<Micros>(local->uncertainty_us));
}

bool HostClocks::on_offset(const clock_offset_t& m, Micros now_us, std::string* why) {
  if (!reference_.empty() && m.reference_host != reference_) {
    if (why) *why = "an estimate against host " + m.reference_host + " while the reference is " + reference_;
    return false;
  }
  if (reference_.empty()) reference_ = m.reference_host;
  if (!fresh(m, now_us)) {
    if (why) *why = "the estimate of " + m.remote_host + " is not fresh on this host's clock (old or replayed)";
    return false;
  }
  by_host_[m.remote_host] = m;
  heard_at_[m.remote_host] = now_us;
  return true;
}

std::optional<HostClocks::Offset> HostClocks::offset_of(std::string_view host, double ref_us, std::string* why) const {
  if (!reference_.empty() && host == reference_) return Offset{0, 0};
  auto it = by_host_.find(host);
  if (it == by_host_.end()) {
    if (why)
      *why = reference_.empty() ? "host " + std::string(host) + "'s clock is not measured (no TETHER_CLOCK heard)"
                                : "host " + std::string(host) + "'s clock is not measured (the reference, " + reference_ +
                                      ", has no estimate of it)";
    return std::nullopt;
  }
  const clock_offset_t& m = it->second;
  if (!m.valid) {
    if (why)
      *why = "host " + std::string(host) +
             "'s clock is not measured: " + (m.status_text.empty() ? std::string("no valid estimate yet") : m.status_text);
    return std::nullopt;
  }
  const double age_us = ref_us - static_cast<double>(m.utime);
  return Offset{m.offset_us + m.drift_ppm * 1e-6 * age_us, m.uncertainty_us + m.drift_error_ppm * 1e-6 * std::abs(age_us)};
}

std::optional<LocalStamp> HostClocks::to_local(Micros stamp_us, std::string_view host, Micros now_us, std::string* why) const {
  if (host.empty() || host == own_) return LocalStamp{stamp_us, 0};
  // Estimates that were not renewed do not count: a step in the silence would go unseen.
  for (std::string_view h : {host, std::string_view(own_)}) {
    if (h == reference_) continue;
    auto heard = heard_at_.find(h);
    if (heard != heard_at_.end() && now_us - heard->second > max_age_us_) {
      if (why) {
        char text[160];
        std::snprintf(text, sizeof text, "host %.*s's clock estimate is %.1f s old (bound %.1f s)", static_cast<int>(h.size()),
                      h.data(), to_seconds(now_us - heard->second), to_seconds(max_age_us_));
        *why = text;
      }
      return std::nullopt;
    }
  }
  // The reference time of the stamp, to evaluate both offsets where their drift puts them.
  double ref_us = static_cast<double>(stamp_us);
  if (auto it = by_host_.find(host); it != by_host_.end()) ref_us -= it->second.offset_us;
  const auto remote = offset_of(host, ref_us, why);
  if (!remote) return std::nullopt;
  const auto mine = offset_of(own_, ref_us, why);
  if (!mine) return std::nullopt;
  const double local = static_cast<double>(stamp_us) - remote->offset_us + mine->offset_us;
  return LocalStamp{static_cast<Micros>(std::llround(local)), remote->uncertainty_us + mine->uncertainty_us};
}

std::optional<double> HostClocks::uncertainty_now(std::string_view host, Micros now_us, std::string* why) const {
  if (host.empty() || host == own_) return 0.0;
  // now on host's clock, near enough to evaluate the drift terms where they belong
  double there = static_cast<double>(now_us);
  if (auto it = by_host_.find(host); it != by_host_.end()) there += it->second.offset_us;
  if (auto it = by_host_.find(own_); it != by_host_.end() && own_ != reference_) there -= it->second.offset_us;
  const auto local = to_local(static_cast<Micros>(std::llround(there)), host, now_us, why);
  if (!local) return std::nullopt;
  return local->uncertainty_us;
}

bool HostClocks::localize(trace_t& trace, std::string_view host, Micros now_us, std::string* why) const {
  if (host.empty() || host == own_) return true;
  for (int64_t* stamp : {&trace.utime_acquire, &trace.utime_mapped, &trace.utime_command, &trace.utime_state}) {
    if (*stamp <= 0) continue;
    const auto local = to_local(*stamp, host, now_us, why);
    if (!local) return false;
    *stamp = local->oldest();
  }
  return true;
}

int64_t HostClocks::steps(std::string_view host) const {
  auto it = by_host_.find(host);
  return it == by_host_.end() ? 0 : it->second.steps;
}

std::string HostClocks::step_text(std::string_view host) const {
  auto it = by_host_.find(host);
  return it == by_host_.end() ? std::string() : it->second.status_text;
}

const clock_offset_t* HostClocks::estimate(std::string_view host) const {
  auto it = by_host_.find(host);
  return it == by_host_.end() ? nullptr : &it->second;
}

}  // namespace tether

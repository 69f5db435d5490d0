#pragma once
// Which host a stamp was taken on, and what it reads on this host's clock (issue 23's two hosts).
// Every stamp in Tether is its host's CLOCK_MONOTONIC. Two hosts' stamps are only comparable
// through a measured offset: the reference host's tether-clock (services/clock) publishes, per
// remote host, remote - reference with its uncertainty and drift on TETHER_CLOCK, and every
// process keeps the newest of those here. A stamp from a host no valid, fresh estimate describes
// is not timing evidence: to_local says so, with the reason, and the caller refuses it.
//
// A host is named by the instance that sent the message ("service@host:pid:start", the seal's
// sender); lockstep's "service@lockstep" is one host. TETHER_HOST overrides gethostname() (two
// network namespaces share one UTS name).
#include <cmath>
#include <cstdint>
#include <map>
#include <optional>
#include <string>
#include <string_view>

#include <tether/all_types.hpp>

#include "common/clock.hpp"

namespace tether {

// "servo@robot:123:456" -> "robot"; "servo@lockstep+1", "servo@lockstep#2" -> "lockstep"; no @ -> "".
std::string_view host_of_instance(std::string_view instance);
// This process's host name: $TETHER_HOST, else gethostname().
std::string this_host();

// How a clock step is named wherever it is reported (tether-clock's status, the seal's and the
// authority's reasons): consumers tell a step from a clock never measured by it.
inline constexpr std::string_view kClockStepText = "clock step on host ";

struct LocalStamp {
  Micros us = 0;              // the stamp on this host's clock
  double uncertainty_us = 0;  // +- (0 on the same host)
  // As old as the uncertainty allows: an age computed from it is never smaller than the truth.
  Micros oldest() const { return us - static_cast<Micros>(std::ceil(uncertainty_us)); }
};

class HostClocks {
 public:
  // max_estimate_age_s: an estimate not renewed for this long no longer counts (the clock
  // service stopped, or the link is down: a step could go unseen).
  explicit HostClocks(std::string own_host, double max_estimate_age_s = 2.0);
  const std::string& own_host() const { return own_; }

  // A TETHER_CLOCK message. false (and *why) when it cannot be used: it names another reference
  // than the one heard so far, or its own stamps say it is not fresh for this host.
  bool on_offset(const clock_offset_t& m, Micros now_us, std::string* why = nullptr);

  // stamp_us taken on host's clock, on this host's clock. The same host (or host "" from an
  // unsealed channel: one process) is exact; else the reference's estimates of both hosts are
  // combined and their uncertainties added. nullopt with *why when either host's clock is not
  // measured (never, invalid, or stale).
  std::optional<LocalStamp> to_local(Micros stamp_us, std::string_view host, Micros now_us, std::string* why = nullptr) const;
  // How well host's clock is known at this host's now_us: the uncertainty a stamp from it taken
  // now would get, or nullopt (and *why) when it is not measured.
  std::optional<double> uncertainty_now(std::string_view host, Micros now_us, std::string* why = nullptr) const;
  // Every host-clock stamp of a trace (all but utime_device, the device's own clock; 0 stays 0)
  // read from host's clock onto this one, each made older by the offset's uncertainty: ages
  // computed from it are never smaller than the truth. false (and *why) when not measured.
  bool localize(trace_t& trace, std::string_view host, Micros now_us, std::string* why = nullptr) const;
  // How many clock steps the reference has reported for host (0 when never heard), and the newest.
  int64_t steps(std::string_view host) const;
  std::string step_text(std::string_view host) const;
  // The newest estimate of host (nullptr when none): what the manifests record.
  const clock_offset_t* estimate(std::string_view host) const;
  const std::string& reference_host() const { return reference_; }

 private:
  struct Offset {
    double offset_us, uncertainty_us;  // host - reference, at the reference time asked for
  };
  // host's offset at reference time ref_us; nullopt (with *why) when not measured.
  std::optional<Offset> offset_of(std::string_view host, double ref_us, std::string* why) const;
  bool fresh(const clock_offset_t& m, Micros now_us) const;

  std::string own_, reference_;
  Micros max_age_us_;
  std::map<std::string, clock_offset_t, std::less<>> by_host_;
  std::map<std::string, Micros, std::less<>> heard_at_;  // this host's clock when each was accepted
};

}  // namespace tether

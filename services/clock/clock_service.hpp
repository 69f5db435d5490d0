#pragma once
// The clock service's core (tether-clock, services/clock/README.md): the reference host's half
// sends four-timestamp requests and keeps one ClockOffsetEstimator per answering host; every
// other host's half answers. Pure: messages and time in, messages out.
#include <deque>
#include <map>
#include <set>
#include <string>
#include <vector>

#include <tether/all_types.hpp>

#include "common/clock_offset.hpp"
#include "common/config.hpp"

namespace tether {

struct ClockServiceConfig {
  std::string role = "responder";  // "reference" (the robot's host) or "responder" (every other host)
  double exchange_rate_hz = 50;    // [Hz] requests (at 20 Hz the window holds too few quick exchanges: 144 us worst)
  double publish_rate_hz = 10;     // [Hz] TETHER_CLOCK, one message per remote host
  double max_silence_s = 1.0;      // [s] a host that answered nothing for this long is not measured
  double request_timeout_s = 2.0;  // [s] a reply to an older request is refused (t1 forgotten)
  ClockOffsetConfig estimator;     // window 30 s, min 4 exchanges, 100 ppm drift prior, 1 ms step margin

  static ClockServiceConfig from(Config& cfg);
};

class ClockReference {
 public:
  ClockReference(ClockServiceConfig config, std::string instance, std::string host);
  // The request to send now (t1 = now_us); remembered as the exchange's nonce.
  clock_exchange_t request(Micros now_us);
  // A reply heard at t4 = now_us. false (and *why) when it is not one of ours or is impossible.
  bool on_reply(const clock_exchange_t& r, Micros now_us, std::string* why = nullptr);
  // One TETHER_CLOCK message per host heard so far (seq left 0 for the node).
  std::vector<clock_offset_t> estimates(Micros now_us) const;
  int64_t steps_total() const;

 private:
  struct Remote {
    ClockOffsetEstimator estimator;
    Micros last_reply_us = 0;  // reference clock
    Micros last_t3_us = 0;     // remote clock
    int64_t steps = 0;
    std::string step_text;
    std::set<Micros> answered;  // t1s this host answered (a duplicate reply is refused)
  };
  ClockServiceConfig cfg_;
  std::string instance_, host_;
  std::deque<Micros> outstanding_;  // t1 of the requests sent within request_timeout_s
  std::map<std::string, Remote> remotes_;
};

// The responder's whole logic: stamp t2 on arrival, t3 when the reply goes.
clock_exchange_t clock_reply(const clock_exchange_t& request, const std::string& host, Micros t2_us, Micros t3_us);

}  // namespace tether

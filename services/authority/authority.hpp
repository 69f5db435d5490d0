#pragma once
// The authority monitor (docs/design.md §5): who may move the follower, decided from the device stream,
// the operator's events and the required services' heartbeats. Pure: inputs in, time passed in.
//
//   REVOKED --(K fresh valid samples, clutch released, ACK after the fault)--> HOLD
//   HOLD --(clutch engaged, samples good)--> ACTIVE        ACTIVE/DEGRADED --(clutch released)--> HOLD
//   ACTIVE --(age > soft, confidence < soft floor, tracking limited, missed samples)--> DEGRADED
//   DEGRADED --(N good samples in a row)--> ACTIVE
//   any --(age > hard, frozen device stamp, repeated/backwards seq, tracking lost, NaN/invalid,
//          confidence < hard floor, required heartbeat lost, two live instances of one service (in the cell;
//          per_host_services: on one host),
//          operator stop)--> REVOKED
// Sample age is now - utime_acquire (the device's acquire stamp on this host's clock) as well as
// the time since the last arrival: a relay that delivers every sample late by a constant delay
// is as stale as a silent device. A device on another host has its acquire stamp read through
// the measured clock offset (the node does it, common/host_clocks.hpp), made older by the
// offset's uncertainty; a host whose clock is not measured, or stepped, revokes
// (clock_unmeasured, clock_step).
// It also names the one live instance of the command service (the servo) that may hold the
// follower's lease (TETHER_LEASE): none while two are heard.
#include <cstdint>
#include <map>
#include <optional>
#include <set>
#include <string>
#include <vector>

#include <tether/all_types.hpp>

#include "common/clock.hpp"
#include "common/config.hpp"
#include "common/wire_names.hpp"

namespace tether {

struct AuthorityConfig {
  double device_rate_hz = 90;                  // [Hz] nominal device rate; budgets default from it
  double soft_age_s = 0;                       // [s] 0 = 3 device periods (33 ms at 90 Hz)
  double hard_age_s = 0;                       // [s] 0 = 9 device periods (100 ms, MoveIt Servo's timeout)
  double soft_confidence = 0.6;                // [0..1] under it: DEGRADED
  double hard_confidence = 0.3;                // [0..1] under it: REVOKED
  int missed_samples_soft = 3;                 // missed samples within the window: DEGRADED
  double missed_window_s = 0.5;                // [s]
  int frozen_samples = 3;                      // this many samples in a row with the same device stamp: REVOKED
  int arm_samples = 10;                        // K: fresh valid samples before REVOKED -> HOLD
  int recover_samples = 10;                    // N: good samples before DEGRADED -> ACTIVE
  double degraded_scale = 0.5;                 // [0..1] motion scale while DEGRADED
  double heartbeat_timeout_s = 0.6;            // [s] a required service silent this long: REVOKED
  std::vector<std::string> required_services;  // e.g. {"servo", "follower-sim"}
  // Services that run once on every host (two hosts, two instances: no duplicate). Supervisors
  // are "supervisor-<deploy name>": one name per deploy file already.
  std::vector<std::string> per_host_services = {"clock"};
  double publish_rate_hz = 100;           // [Hz] TETHER_AUTHORITY when no device sample arrives (the floor)
  bool publish_on_sample = true;          // also publish the verdict on every device sample
  double lease_rate_hz = 10;              // [Hz] TETHER_LEASE (also at once on a transition or a new holder)
  std::string command_service = "servo";  // the service whose live instance holds the command lease
  // A burst of sealed-channel forgeries on the authority's own inputs (bad MAC, unsealed,
  // replayed, stale, unknown key) revokes: someone without the key is acting on the control bus.
  int forgery_burst = 10;         // this many within the window: REVOKED (bus_forgery)
  double forgery_window_s = 1.0;  // [s]

  static AuthorityConfig from(Config& cfg);
  Micros soft_age_us() const;
  Micros hard_age_us() const;
};

struct AuthorityTransition {
  int8_t from, to;
  int16_t reason;
  std::string text;
  Micros utime;
  double sample_age_s;
  int32_t missed;
  int64_t device_seq;
};

// The TETHER_WATCHDOG message of a transition.
watchdog_event_t to_watchdog_event(const AuthorityTransition& t, int64_t seq);

class AuthorityMonitor {
 public:
  explicit AuthorityMonitor(AuthorityConfig config, Micros now_us = 0);

  void on_device(const device_sample_t& s, Micros now_us);
  // A device sample from a host whose clock is not measured against this one (no estimate, an
  // invalid or stale one), or whose clock stepped (step): its stamps are not timing evidence, so
  // it is not a sample. Revokes (clock_unmeasured / clock_step); arming needs measured samples.
  void on_unmeasured_clock(const std::string& text, bool step, Micros now_us);
  // A device message that failed decode or validation (its reason code, e.g. "non_finite").
  void on_invalid_device(const std::string& code, Micros now_us);
  // A message on an authority input that failed its seal (code: bad_mac, unsealed, replayed,
  // stale, unknown_sender, malformed_seal). Never decoded; a burst revokes.
  void on_seal_failure(const std::string& channel, const std::string& code, Micros now_us);
  void on_operator(const operator_event_t& e, Micros now_us);
  void on_heartbeat(const heartbeat_t& h, Micros now_us);
  // The supervisor's view (TETHER_PROCESS_V2): a required service (in required_services, or
  // flagged required_for_motion by its deploy file) that is not RUNNING revokes at once, without
  // waiting for its heartbeat to time out, and blocks arming until it runs again.
  void on_process(const process_status_v2_t& p, Micros now_us);
  // An episode reset moves the follower under everyone's feet: revoke, so every stage re-syncs
  // from the measured state and the operator re-arms.
  void on_episode(const episode_event_t& e, Micros now_us);
  // Time-based checks (sample age, heartbeats); call at the publish rate.
  void evaluate(Micros now_us);

  int8_t state() const { return state_; }
  double scale() const;
  authority_t message(Micros now_us) const;    // seq left 0 for the node
  command_lease_t lease(Micros now_us) const;  // seq left 0 for the node
  // Who the lease names now, and how many live instances count (1, or 2+ for a duplicate).
  const std::string& lease_holder(Micros now_us, int32_t* live_count = nullptr) const;
  // Live instances of a service (heard within heartbeat_timeout, not said goodbye).
  std::vector<std::string> live_instances(const std::string& service, Micros now_us) const;
  std::vector<AuthorityTransition> take_transitions();
  const AuthorityConfig& config() const { return cfg_; }
  double sample_age_s(Micros now_us) const;
  // Times two live instances of one service were found (each episode of it counts once).
  int64_t duplicates_detected() const { return duplicates_detected_; }

 private:
  void go(int8_t to, int16_t reason, const std::string& text, Micros now);
  void revoke(int16_t reason, const std::string& text, Micros now) { go(authority_t::STATE_REVOKED, reason, text, now); }
  int missed_in_window(Micros now) const;
  // Every required service heard within its timeout (a service never heard is not alive).
  bool required_alive(Micros now) const;
  bool clutch() const { return (last_buttons_ & device_sample_t::BUTTON_CLUTCH) != 0; }
  // Two instances of one service both heartbeating after the other started: revoke.
  void check_duplicates(const std::string& service, Micros now);
  Micros newest_sample_age(Micros now) const;

  AuthorityConfig cfg_;
  int8_t state_ = authority_t::STATE_REVOKED;
  int16_t reason_ = watchdog_event_t::REASON_STARTUP;
  std::string reason_text_ = "start-up: waiting for samples, clutch released and an ACK";
  Micros since_ = 0, revoked_at_ = 0;
  int64_t grant_epoch_ = 0;

  bool have_sample_ = false;
  Micros last_sample_rx_ = 0;
  Micros last_acquire_ = 0;  // utime_acquire of the newest sample (0 = the device gave none)
  int64_t last_seq_ = -1, last_device_stamp_ = 0, last_device_seq_ = -1;
  int same_stamp_ = 0;
  int32_t last_buttons_ = 0;
  bool prev_ack_button_ = false, prev_stop_button_ = false;
  int fresh_valid_ = 0, good_run_ = 0;
  bool acked_ = false;
  std::vector<std::pair<Micros, int64_t>> gaps_;   // (when, how many missed)
  std::vector<Micros> forgeries_;                  // seal failures inside forgery_window_s
  Micros clock_refused_at_ = 0;                    // the newest sample refused for its host's clock
  std::pair<int16_t, std::string> clock_refusal_;  // its reason and text
  std::map<std::string, Micros> heartbeats_;
  std::map<std::string, std::string> instances_;  // last heartbeat instance per service
  struct InstanceSeen {
    Micros first = -1, last = -1;  // -1: not heard yet
  };
  std::map<std::string, std::map<std::string, InstanceSeen>> seen_;  // service -> instance -> when
  std::set<std::string> duplicates_;                                 // services with two live instances right now
  int64_t duplicates_detected_ = 0;
  std::map<std::string, std::string> process_down_;  // required processes not RUNNING, why
  std::set<std::string> motion_processes_;           // flagged required_for_motion by the supervisor
  std::vector<AuthorityTransition> transitions_;
  Micros start_us_;
};

// authority_state_name (the state as a word) is in common/wire_names.hpp.
// watchdog_event_t::REASON_* as a word ("tracking_lost"), and back (-1 when unknown).
const char* watchdog_reason_name(int16_t reason);
int16_t watchdog_reason_from_name(const std::string& name);
int8_t authority_state_from_name(const std::string& name);  // "REVOKED" -> STATE_REVOKED, -1 when unknown

}  // namespace tether

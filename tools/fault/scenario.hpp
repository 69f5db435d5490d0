#pragma once
// A fault scenario (deploy/faults/*.toml): timed steps that act on the running loop, each with
// what must follow it, plus expectations over the whole run. The same file runs in lockstep and
// live. Every key is in tools/fault/README.md.
#include <cstdint>
#include <string>
#include <vector>

#include "common/config.hpp"

namespace tether {

// "ACTIVE->REVOKED:tracking_lost" ("*" for any from-state; "a|b" for alternative reasons).
struct TransitionPattern {
  int8_t from = -1;  // -1: any
  int8_t to = -1;
  std::vector<int16_t> reasons;                          // empty: any
  std::string text;                                      // as written
  static TransitionPattern parse(const std::string& s);  // throws std::invalid_argument
};

struct FaultStep {
  double at_s = 0;                  // [s] after the scenario starts
  std::string action;               // see kFaultActions
  std::string target;               // service (kill/stop/restart), channel (flood)
  double duration_s = 0;            // [s] how long the fault lasts (0: an instant, or until cleared)
  double value = 0;                 // action-specific: confidence, keep 1 in N, drop probability, jump [rad]
  double delay_s = 0.1;             // [s] relay_delay
  double rate_hz = 1000;            // [Hz] flood, rogue_command
  std::string payload = "garbage";  // flood: garbage | copy
  // How a forging action's messages go out: "key" (sealed with the bus key: an accident or an
  // insider inside the trust domain), "none" (plain LCM, what any process on the network can
  // send), "wrong_key" (sealed with a key that is not the bus key).
  std::string seal = "key";
  std::string forge_seq = "max";  // forged_command: "max" (INT64_MAX down) | "next" (the servo's next seq)
  // link (live, on the two-host rig: tether-link's control socket, $TETHER_LINK_CONTROL): the
  // command at injection, e.g. "both down" or "to_robot delay_ms=20 jitter_ms=5 loss=0.05", and
  // the one when duration_s is over (default "both up" after a "down", else "both clear").
  std::string link, link_clear;
  double restart_after_s = 0.5;  // [s] lockstep only: a killed service comes back (the supervisor's backoff)
  double hang_timeout_s = 2.0;   // [s] lockstep only: a stopped service is killed and restarted after this

  // What must follow it (all optional):
  std::vector<TransitionPattern> expect_transitions;  // in this order, before the next step
  double within_s = 0.25;                             // [s] injection -> first expected transition
  std::string expect_output;                          // position | hold | hold_measured: every command in the state entered
  std::string expect_indication;                      // the operator's status line says this
  double max_travel_m = -1;                           // [m] TCP travel in the state entered (-1: not checked)
  double max_gripper_change = -1;  // [0..1] measured gripper opening change in the state entered (-1: not checked)
  std::string expect_never;        // a state no transition may enter before the next step ("REVOKED")
  std::string label;               // for the report (default: the action)
};

struct CounterExpectation {
  std::string service, name;  // service "*": the sum over every service
  int64_t min = 1;
  int64_t max = -1;  // -1: no upper bound
};

struct Scenario {
  std::string path, name, description;
  std::string robot = "arm7";
  int64_t seed = 3;             // episode seed (cube start pose)
  double duration_s = 10;       // [s]
  double start_timeout_s = 30;  // [s] live: wait this long for the loop to be up
  std::vector<FaultStep> steps;
  // Over the whole run:
  bool no_motion_while_revoked = true;
  bool recovery_only_after_ack = true;
  std::string final_state;                // "" = not checked
  double max_follower_step_m = -1;        // [m] between consecutive follower states
  double max_command_step_rad = -1;       // [rad] largest joint change between consecutive servo commands
  bool gripper_command_in_range = false;  // every commanded gripper opening is finite and in [0, 1] (saturated, never beyond)
  std::vector<CounterExpectation> counters;
};

extern const std::vector<std::string> kFaultActions;

// Reads [scenario], [[step]] and [expect] from cfg; other sections are left for the session
// (lockstep: [authority], [operator], ...). Throws ConfigError with the key on a mistake.
Scenario load_scenario(Config& cfg);

// The device-sim fault kind an action maps to ("" for non-device actions).
std::string device_fault_kind(const std::string& action);

}  // namespace tether

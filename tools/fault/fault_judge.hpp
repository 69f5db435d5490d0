#pragma once
// The drill's verdict: what a fault run observed (FaultObservations, filled by FaultRunner live
// or in lockstep) judged against its scenario, as PASS/FAIL checks per step and for the whole
// run. Pure: no bus, no clock; the same observations always give the same report.
#include <map>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "common/clock.hpp"
#include "tools/fault/scenario.hpp"

namespace tether {

struct FaultObservations {
  struct Transition {
    Micros t;
    int8_t from, to;
    int16_t reason;
    std::string text;
  };
  struct Command {
    Micros t;
    int8_t mode, authority_state;
    double step_rad = 0;  // largest joint change from the servo's previous command
    double gripper = 0;   // commanded opening [0..1]
  };
  struct State {
    Micros t;
    Eigen::Vector3d tcp;
    int8_t mode = 0;              // follower_state_t::MODE_*: FOLLOWING = it applies position commands
    bool forged_command = false;  // the command it last accepted is one the drill forged
    double gripper = 0;           // measured opening [0..1]
  };
  struct Indication {
    Micros t;
    std::string line;
  };
  Micros t0 = 0, t_end = 0;
  int8_t initial_state = -1;             // authority state when the scenario started
  std::vector<Micros> injected;          // per step
  std::vector<std::string> step_errors;  // per step: "" or why the action could not be done
  int64_t forged_commands_sent = 0;      // forged_command, rogue_command, a command flood
  std::vector<Transition> transitions;
  std::vector<Command> commands;  // the servo's (rogue commands excluded)
  std::vector<State> states;
  std::vector<Micros> acks;
  std::vector<Indication> indications;                             // the operator's status line, every 50 ms
  std::map<std::string, std::map<std::string, int64_t>> counters;  // latest heartbeat counters
  int8_t final_state = -1;
  std::string final_reason;
};

struct FaultCheck {
  int step = -1;  // -1: the whole run
  double at_s = 0;
  std::string what;  // "cover_tracker: transitions"
  std::string expected, observed;
  bool pass = false;
};

struct FaultReport {
  std::string scenario, mode;
  std::vector<FaultCheck> checks;
  bool pass() const;
  std::string table() const;  // the PASS/FAIL table
  std::string json() const;
};

// Judges observations against the scenario. motion_grace_us: how long a revoke may take to
// reach the servo over the bus (0 in lockstep; one bus hop live). within_slack_us is added to
// every step's within_s (live: the injection and the transition each cross the bus twice).
FaultReport judge(const Scenario& sc, const FaultObservations& obs, Micros motion_grace_us, const std::string& mode,
                  Micros within_slack_us = 0);

}  // namespace tether

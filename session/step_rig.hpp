#pragma once
// A TCP step through the servo and the MuJoCo follower in lockstep, with nothing else in the
// loop: a leader publishes the home pose, then at `onset_s` the home pose moved by `step`, at
// `device_rate_hz`; a grant node stands in for the authority (ACTIVE, the servo's lease); the
// follower's states reach the servo through a delay relay (`feedback_delay_us`). The response
// is read from the servo's commands (FK of the commanded joints) and the follower's true TCP
// (upstream of the delay). Used by the event-driven sweep test (tests/e2e/test_event_driven.cpp)
// and by tether-bench-step, which breaks the step time down by limit.
#include <Eigen/Geometry>
#include <array>
#include <functional>
#include <string>
#include <vector>

#include "common/clock.hpp"
#include "session/lockstep_session.hpp"

namespace tether {

struct StepRigOptions {
  std::string robot = "arm7";
  double device_rate_hz = 90;                          // [Hz] target rate
  Micros feedback_delay_us = 0;                        // follower state -> servo
  Eigen::Vector3d step = Eigen::Vector3d(0, 0.08, 0);  // [m] base frame
  double onset_s = 0.5;                                // after the grant (past the 0.3 s ramp)
  double duration_s = 2.0;                             // simulated, from the start
  std::function<void(SessionOptions&)> tweak;          // changes to the shipped servo/follower options
};

struct StepProgress {
  std::vector<double> t_s;       // since the onset
  std::vector<double> progress;  // along the step: 0 = home, 1 = the goal
};

struct StepResponse {
  // Follower TCP (what the arm did) and the servo's commanded TCP.
  double state_t50_s = -1, state_t90_s = -1, command_t50_s = -1, command_t90_s = -1;  // -1: never
  double overshoot_m = 0;     // furthest past the goal along the step (follower)
  int reversals = 0;          // direction changes along the step (0.2 mm dead band) after 90 %
  double final_error_m = 0;   // |TCP - goal| at the end
  double max_off_axis_m = 0;  // furthest from the step's line
  // Share of the commands from the onset to the command's 90 % that had each LIMIT_* bit set.
  std::array<double, 10> limit_share{};
  int64_t commands = 0;
  // The pair the collision stage slowed for most often over those commands, and its closest.
  std::string collision_pair;
  double collision_min_distance_m = -1;
  StepProgress state, command;
};

StepResponse run_target_step(const StepRigOptions& options);

// joint_command_t's LIMIT_* bit names, by bit.
const char* limit_bit_name(int bit);

}  // namespace tether

#pragma once
// The digital twin in lockstep: the servo commands a stand-in for a real arm (a MuJoCo follower
// whose plant differs from the model: FollowerConfig::Plant, and its states delivered late), and
// beside it a nominal follower (the model itself) executes every command the stand-in receives.
// The report says how the two differ, per joint and at the TCP, in the step responses, in the
// state latency, and whether the stand-in keeps the follower contract (docs/follower-contract.md):
// state rate and stamps, owner rejection, hold on revoke. tether-twin prints it; the
// commissioning ladder's real_free_space gate judges it against a budget.
#include <Eigen/Geometry>
#include <functional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "common/clock.hpp"
#include "services/follower_sim/follower_sim_node.hpp"
#include "sim/follower/follower.hpp"

namespace tether {

struct TwinOptions {
  std::string robot = "arm7";   // a shipped arm or a robot folder
  FollowerConfig::Plant plant;  // the stand-in's differences (the real arm's, were it here)
  double state_delay_s = 0;     // [s] extra latency of the stand-in's state stream
  // TCP steps from home (base frame, each from the previous), each held hold_s.
  std::vector<Eigen::Vector3d> steps = {{0, 0.08, 0}, {0, 0, -0.08}, {0.08, 0, 0}, {-0.08, -0.08, 0.08}};
  double hold_s = 1.5;
  // Tests: a stand-in whose driver breaks the contract (its state rate, say), to see the check fail.
  std::function<void(FollowerSimOptions&)> standin_tweak;
};

struct TwinBudget {
  double joint_rad = 0.01;   // settled per-joint |bias| and tracking max
  double tcp_m = 0.01;       // settled TCP divergence
  double latency_s = 0.005;  // state latency beyond the model's
  double effort_nm = 3.0;    // settled per-joint effort difference
  double step_t90_s = 0.1;   // TCP step time to 90 %, real minus model
};

struct TwinJoint {
  std::string name;
  double bias_rad = 0;        // settled (last 0.5 s of each hold) mean of stand-in - model
  double max_rad = 0;         // largest |stand-in - model| over the run
  double effort_bias_nm = 0;  // settled mean effort difference
  // The encoder offset that explains the stand-in's measured TCP against the forward kinematics of
  // its own reported joints (settled postures, least squares through the Jacobian). An offset
  // moves reported and commanded joints together, so only an independent TCP measurement shows
  // it: the MuJoCo site here, an external tracker or the calibration mark on a real arm.
  double offset_estimate_rad = 0;
};

struct TwinStep {
  double real_t90_s = -1, model_t90_s = -1;  // TCP along the step, from the target's onset
  double real_overshoot_m = 0, model_overshoot_m = 0;
};

struct TwinCheck {
  std::string name, expected, observed;
  bool pass = false;
};

struct TwinReport {
  std::string robot;
  std::vector<TwinJoint> joints;
  std::vector<TwinStep> steps;
  double tcp_settled_m = 0, tcp_max_m = 0;
  double latency_p50_s = 0, latency_max_s = 0;  // stand-in state: arrival - its own stamp
  std::vector<TwinCheck> contract;              // the follower contract, run against the stand-in
  std::vector<TwinCheck> budget;                // divergences against a budget (judge())
  void judge(const TwinBudget& b);
  bool contract_ok() const;
  bool within_budget() const;
  nlohmann::json to_json() const;
  std::string table() const;
};

TwinReport run_twin(const TwinOptions& options);

}  // namespace tether

#pragma once
// The experiment card (a TOML file, e.g. deploy/policy/pick-place-bc.toml): everything that
// defines one learned-policy experiment, read by tether-dataset, tether-train, tether-policy and
// tether-eval alike and copied into every checkpoint, so a result can always be traced to what
// was declared before it was measured. Every key has a default, a unit and a range below.
#include <cstdint>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "common/config.hpp"

namespace tether {

struct ExperimentCard {
  // [task]
  std::string task = "pick_place_cube";
  std::string success_predicate = "task_state.success";  // the follower's: in goal, released, at rest 0.5 s
  std::string robot = "arm7";
  std::vector<double> start_region_x_m = {0.42, 0.58};  // [m] cube start region (follower's [task])
  std::vector<double> start_region_y_m = {-0.02, 0.18};
  double start_yaw_max_rad = 0.5;  // [rad]
  std::vector<std::string> objects = {"cube_40mm_50g"};
  int64_t calibration_epoch = 1;  // the one epoch the data must come from
  double episode_timeout_s = 30;  // [s] an evaluation attempt fails after this

  // [data]
  double control_rate_hz = 20;  // [Hz] frame rate of the dataset and of the policy
  std::vector<std::string> observations = {"tcp_pos", "tcp_rot6d", "gripper_closed", "cube_pos_rel", "cube_yaw_rel"};
  // What the network predicts (docs/guides/policy.md):
  //   target_step  the next mapped target relative to the current one (the policy integrates
  //                its own target): a function of what the operator sees, because the operator
  //                moves the hand at a speed set by the error they see;
  //   tcp_delta    the mapped target relative to the TCP (the HDF5's robomimic `actions`). It
  //                holds the operator's integrator state, so a stationary TCP with an error looks
  //                like "stay": a tcp_delta policy stalls short of the cube.
  //   target_ahead the mapped targets of the next chunk_steps frames, each relative to this
  //                frame's TCP (ACT's absolute chunks): the policy places targets off what it
  //                sees instead of integrating its own, and a still TCP is not "stay" because the
  //                chunk reaches past the pause. Needs chunk_steps > 1 to differ from tcp_delta.
  std::string action = "target_step";
  // target_step, target_ahead: the gripper label is the commanded opening this far ahead, so the
  // decision to close is a function of where the TCP is, not of a settle time the policy cannot
  // see (a target_ahead chunk looks ahead by itself; the shipped card uses 0).
  double gripper_lookahead_s = 0.5;  // [s]
  // target_step: the step label is the mean step over this span ahead, so a settle pause in the
  // demonstrations (which the policy cannot time) does not look like "stay here".
  double step_horizon_s = 0.3;       // [s] one frame (0.05 at 20 Hz) = the plain next step
  double max_target_lead_m = 0.12;   // [m] target_step, target_ahead: the executed target stays this close to the TCP
  std::string train_on = "success";  // success | all: which outcomes are demonstrations

  // [split]
  std::string split_rule = "episode_stratified_by_placement";
  double valid_fraction = 0.1;  // of the non-evaluation episodes per condition
  int eval_episodes = 60;       // held out, spread evenly over the placement conditions
  uint64_t split_seed = 7;
  double placement_split_x_m = 0.5;   // [m] near/far
  double placement_split_y_m = 0.08;  // [m] right/left

  // [model]
  int input_horizon = 1;  // frames of observations stacked (1 = current only)
  std::vector<int> hidden = {128, 128};
  std::string preprocessing = "zscore_obs_maxabs_actions";
  double dropout = 0;  // adam: after each hidden layer, while training
  // adam: the hidden layers' activation. tanh measured 35/60 closed loop where relu gave 10/60
  // on the same data (docs/guides/policy.md); OpenCV's ANN_MLP uses a scaled tanh too.
  std::string activation = "tanh";
  // adam: the network predicts the next chunk_steps actions (action chunking); the policy
  // executes their temporal ensemble: every chunk that covers the current step, weighted
  // exp(-ensemble_decay * i) with i = 0 for the oldest (ACT's scheme; 0 = a plain mean, negative
  // = the newest chunk counts most, a more reactive policy). chunk_steps 1 = one action per step.
  int chunk_steps = 1;
  double ensemble_decay = 0.1;
  // Where a chunking policy's gripper command comes from: "ensemble" (the same weighted mean as
  // the motion) or "newest" (the newest chunk's first step: the decision from the freshest
  // observation, while the motion stays the ensemble's).
  std::string gripper_from = "ensemble";
  // adam: a deep ensemble of this many networks, member m trained from seed train.seed + m on the
  // same rows; the policy averages their normalized outputs before the temporal ensemble. The
  // training seed alone moved one collection's closed loop from 73 to 92 of 100
  // (docs/guides/policy.md); averaging the members takes that variance out of the policy.
  int members = 1;

  // [train]
  uint64_t train_seed = 1;
  // backprop (OpenCV ANN_MLP, per sample) | rprop (ANN_MLP, full batch) | adam (LibTorch:
  // minibatch AdamW, ReLU MLP; the checkpoint's backend is "mlp", run without LibTorch)
  std::string train_method = "backprop";
  int epochs = 100;
  double learning_rate = 0.01;        // backprop step (OpenCV's dw scale)
  double learning_rate_decay = 0.97;  // backprop step x this per epoch (1 = constant)
  double momentum = 0.5;
  int batch_epochs = 1;        // epochs per progress line / validation
  int batch_size = 256;        // adam: rows per step
  double weight_decay = 1e-4;  // adam: AdamW's decoupled weight decay
  // adam: "constant" learning rate, or "cosine" down to learning_rate * final_lr_fraction.
  std::string lr_schedule = "constant";
  double final_lr_fraction = 0.01;
  // adam: the last this many validated epochs are also written as checkpoints of their own
  // (OUT/last/epoch-NNN/), so an evaluation can report their mean beside the validation-selected
  // one and the figure is not a best-of-training maximum. 0 = none.
  int keep_last_checkpoints = 3;

  // [deployment]
  std::vector<std::string> prohibited = {"real robot", "any robot but the card's", "another calibration epoch",
                                         "objects outside the card's set", "a start outside the start region"};
  double max_observation_age_s = 0.06;    // [s] older state/task: no action, the watchdog ages out
  double max_speed_m_s = 0.4;             // [m/s] policy target step limit (before the servo's own)
  double max_rotation_speed_rad_s = 2.0;  // [rad/s]
  // Gripper command open/closed at 0.5 instead of the raw regression: a small error on an open
  // gripper otherwise feeds back through the gripper_opening input (the demonstrations only ever
  // show a partly closed gripper at the grasp) and closes it in mid-air.
  bool gripper_binary = true;

  // [eval]
  int eval_attempts_per_seed = 1;

  std::string source;  // the file it came from

  static ExperimentCard from(Config& cfg);
  static ExperimentCard load(const std::string& path);  // reads, checks, finish()es
  nlohmann::json to_json() const;
  static ExperimentCard from_json(const nlohmann::json& j);
};

}  // namespace tether

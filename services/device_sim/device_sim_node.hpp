#pragma once
// tether-device-sim: publishes TETHER_DEVICE as a tracked 6-DoF controller would, from one of
//   - the scripted operator (sim/operator), which watches TETHER_STATE/TASK/AUTHORITY,
//   - a trajectory file (CSV: t_s, x, y, z, qw, qx, qy, qz, buttons, trigger),
//   - a recorded LCM log (its TETHER_DEVICE events, replayed at their recorded pace),
//   - the calibration rehearsal (sim/operator/rehearsal_operator: a person following
//     tether-calibrate's prompts, optionally with a device-convention mistake),
//   - a tracked human hand (sim/operator/hand_operator: keypoints or a glove, through the pose
//     suite, with occlusion and loss), which also publishes TETHER_HAND beside TETHER_DEVICE,
// with device faults as first-class options (for the authority drills). Also publishes the
// scripted operator's events on TETHER_OPERATOR, the sim's calibration record on
// TETHER_CALIBRATION (1 Hz), and every injected fault on TETHER_FAULT. It also takes device
// faults from TETHER_FAULT (target "device-sim", parameters {"duration_s", "value"}), which is
// how tether-fault drives it; a real device driver never does.
#include <memory>
#include <string>
#include <vector>

#include "common/node.hpp"
#include "sim/operator/hand_operator.hpp"
#include "sim/operator/rehearsal_operator.hpp"
#include "sim/operator/scripted_operator.hpp"

namespace tether {

// The device faults device-sim can act out (config [device_sim.fault] or TETHER_FAULT events).
inline const std::vector<std::string> kDeviceFaultKinds = {"frozen_stamp", "repeated_packet", "tracking_loss",  "low_confidence",
                                                           "nan_pose",     "rate_drop",       "clutch_release", "exit"};

struct DeviceFault {
  std::string kind =
      "none";          // none frozen_stamp repeated_packet tracking_loss low_confidence nan_pose rate_drop clutch_release exit
  double start_s = 0;  // [s] after the node starts
  double duration_s = 1.0;  // [s]
  double value = 0;         // low_confidence: the confidence (default 0.2); rate_drop: keep 1 in N (default 10)
};

struct DeviceSimOptions {
  double rate_hz = 90;              // [Hz]
  std::string source = "scripted";  // scripted | trajectory | replay | rehearsal | hand
  // Publish the simulated scene's own calibration (the stance the scripted operator stands in)
  // as a "scene_default" record: the simulator knows the truth. Off by default for the
  // rehearsal source and in the deploy sessions, which load a rehearsal record instead.
  bool scene_calibration = true;
  RehearsalOperatorConfig rehearsal;
  HandOperatorConfig hand;                // source = hand ([device_sim.hand])
  std::string path;                       // trajectory CSV or LCM log
  std::string channel = "TETHER_DEVICE";  // TETHER_DEVICE_UPSTREAM when a fault relay sits between
  OperatorConfig op;
  DeviceFault fault;
  static DeviceSimOptions from(Config& cfg, const std::string& base_dir);
};

class DeviceSimNode final : public Node {
 public:
  explicit DeviceSimNode(DeviceSimOptions options);
  std::string service_name() const override { return "device-sim"; }
  void setup(NodeContext& ctx) override;
  ScriptedOperator* scripted_operator() { return op_.get(); }
  RehearsalOperator* rehearsal_operator() { return rehearsal_.get(); }
  HandOperator* hand_operator() { return hand_.get(); }
  int64_t published() const { return seq_; }

 private:
  struct Frame {
    Micros t;
    device_sample_t s;
  };
  void tick(NodeContext& ctx, Micros now);
  // A message from the robot's host with its stamps on this host's clock (two hosts, issue 23).
  static Micros local_stamp(const NodeContext& ctx, Micros stamp, const ReceiveInfo& i);
  const authority_t& on_local_clock(const NodeContext& ctx, const authority_t& a, const ReceiveInfo& i);
  authority_t local_authority_{};
  bool apply_fault(NodeContext& ctx, device_sample_t& s, Micros now);
  void on_fault_event(NodeContext& ctx, const fault_event_t& e, Micros now);
  void start_fault(NodeContext& ctx, const std::string& kind, double value, Micros until_us);
  struct ActiveFault {
    std::string kind = "none";
    double value = 0;
    Micros until_us = 0;  // 0 = until cleared
  };
  ActiveFault active_;

  DeviceSimOptions options_;
  std::unique_ptr<ScriptedOperator> op_;
  std::unique_ptr<RehearsalOperator> rehearsal_;
  std::unique_ptr<HandOperator> hand_;
  hand_sample_t hand_sample_{}, last_hand_{};
  std::vector<Frame> frames_;  // trajectory or replay
  size_t next_frame_ = 0;
  Micros start_us_ = 0;
  int64_t seq_ = 0, fault_seq_ = 0, tick_count_ = 0;
  bool fault_active_ = false, fault_done_ = false;
  int64_t frozen_stamp_ = 0;
  device_sample_t last_{};
};

}  // namespace tether

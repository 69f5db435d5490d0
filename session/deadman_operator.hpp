#pragma once
// An operator who only holds the deadman: device samples at a fixed hand pose plus an offset the
// caller sets, the clutch as the caller says, and operator events and plan requests on cue, all
// published by a node of the loop (sealed like any other). It drives planned motion in lockstep
// (the planner's tests and tether-bench-planner): planned motion needs the operator's clutch
// held, as teleoperation does, and a scripted pick/place operator would be teleoperating.
#include <Eigen/Geometry>
#include <deque>
#include <string>

#include <tether/all_types.hpp>

#include "common/node.hpp"

namespace tether {

class DeadmanOperator final : public Node {
 public:
  explicit DeadmanOperator(double rate_hz = 90) : rate_hz_(rate_hz) {}
  std::string service_name() const override { return "device-sim"; }
  void setup(NodeContext& ctx) override;

  void set_clutch(bool held) { clutch_ = held; }
  bool clutch() const { return clutch_; }
  // The hand's offset from where it started, in the device frame.
  void set_offset(const Eigen::Vector3d& offset) { offset_ = offset; }
  // Published on the next tick.
  void send_event(int8_t kind, const std::string& label = "");
  void send_request(plan_request_t request);
  int64_t samples() const { return seq_; }

 private:
  double rate_hz_;
  bool clutch_ = false;
  Eigen::Vector3d offset_ = Eigen::Vector3d::Zero();
  std::deque<operator_event_t> events_;
  std::deque<plan_request_t> requests_;
  int64_t seq_ = 0, event_seq_ = 0, request_seq_ = 0;
};

}  // namespace tether

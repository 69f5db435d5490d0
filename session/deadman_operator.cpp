#include "session/deadman_operator.hpp"

#include "common/channels.hpp"
#include "common/frames.hpp"

namespace tether {

void DeadmanOperator::send_event(int8_t kind, const std::string& label) {
  operator_event_t e{};
  e.kind = kind;
  e.label = label;
  e.source = "deadman_operator";
  events_.push_back(e);
}

void DeadmanOperator::send_request(plan_request_t r) {
  if (r.source.empty()) r.source = "deadman_operator";
  requests_.push_back(std::move(r));
}

void DeadmanOperator::setup(NodeContext& ctx) {
  ctx.add_timer("sample", period_from_rate_hz(rate_hz_), [this, &ctx](Micros now) {
    device_sample_t s{};
    s.seq = seq_;
    s.trace.utime_device = now;
    s.trace.utime_acquire = now;
    s.trace.device_seq = seq_;
    ++seq_;
    s.device_id = "deadman";
    s.device_kind = device_sample_t::KIND_SYNTHETIC;
    Eigen::Isometry3d hand = Eigen::Isometry3d::Identity();
    hand.translation() = Eigen::Vector3d(0, 0, 1.1) + offset_;
    s.pose = to_pose(hand);
    s.pose_valid = true;
    s.buttons = clutch_ ? device_sample_t::BUTTON_CLUTCH : 0;
    s.trigger = 0;  // the gripper stays open
    s.tracking = device_sample_t::TRACKING_OK;
    s.confidence = 1;
    ctx.publish(channel::kDevice, s);
    while (!events_.empty()) {
      operator_event_t e = events_.front();
      events_.pop_front();
      e.seq = event_seq_++;
      e.utime = now;
      ctx.publish(channel::kOperator, e);
    }
    while (!requests_.empty()) {
      plan_request_t r = requests_.front();
      requests_.pop_front();
      r.seq = request_seq_++;
      r.utime = now;
      ctx.publish(channel::kPlanRequest, r);
    }
  });
}

}  // namespace tether

#include "services/mapper/mapper_node.hpp"

#include "common/channels.hpp"
#include "common/frames.hpp"

namespace tether {

void MapperNode::setup(NodeContext& ctx) {
  // The measured TCP is read when a sample comes (the clutch's re-seed): the newest will do, and
  // 500 Hz of states need not wake the mapper.
  ctx.subscribe_latest<follower_state_t>(channel::kState, [this](const follower_state_t& s, const ReceiveInfo&) {
    core_.on_state(to_isometry(s.tcp_pose), s.gripper_opening);
  });
  ctx.subscribe<authority_t>(channel::kAuthority, [this](const authority_t& a, const ReceiveInfo&) {
    core_.on_authority(a.state, a.scale, a.grant_epoch);
  });
  ctx.subscribe<calibration_t>(channel::kCalibration, [this, &ctx](const calibration_t& c, const ReceiveInfo&) {
    if (c.epoch <= calibration_epoch_) return;
    const std::string theirs = c.handedness == calibration_t::HANDED_LEFT ? "left" : "right";
    if (theirs != handedness_) {
      ctx.counters().add("calibration.rejected_handedness");
      if (ctx.counters().get("calibration.rejected_handedness") == 1)
        ctx.log("ignored calibration epoch " + std::to_string(c.epoch) + ": its device frame is " + theirs +
                "-handed, the mapper reads " + handedness_ + "-handed");
      return;
    }
    calibration_epoch_ = c.epoch;
    core_.set_calibration(to_isometry(c.base_from_device), c.epoch);
    ctx.counters().add("calibration.adopted");
    if (record_) record_ = CalibrationRecord::from_message(c);  // republish what is in use now
    ctx.log("calibration epoch " + std::to_string(c.epoch) + " (" + c.method + ", " + c.device_id +
            ") in use: new mapping epoch");
  });
  if (record_) {
    ctx.log("calibration epoch " + std::to_string(record_->epoch) + " (" + record_->method + ", " + record_->device_id +
            ") loaded from the record file");
    ctx.add_timer("calibration", kMicrosPerSecond,
                  [this, &ctx](Micros) { ctx.publish(channel::kCalibration, record_->to_message(calibration_seq_++)); });
  }
  ctx.subscribe<plan_status_t>(channel::kPlan, [this](const plan_status_t& p, const ReceiveInfo& i) {
    planner_leading_ = p.state == plan_status_t::STATE_PLANNING || p.state == plan_status_t::STATE_EXECUTING ||
                       p.state == plan_status_t::STATE_PAUSED;
    planner_heard_us_ = i.now_us;
    core_.set_yielded(planner_leading_);
  });
  ctx.subscribe<device_sample_t>(channel::kDevice, [this, &ctx](const device_sample_t& s, const ReceiveInfo& i) {
    // A planner that went silent while leading no longer leads (its status's max age).
    if (core_.yielded() && i.now_us - planner_heard_us_ > plan_max_age_us_) {
      core_.set_yielded(false);
      ctx.log("the planner went silent while leading: teleoperation resumes after a clutch release");
    }
    if (core_.yielded()) {
      ctx.counters().add("target.yielded_to_planner");
      core_.on_device(s, i.now_us);  // keeps the clutch's edge state; publishes nothing
      return;
    }
    const device_sample_t* in = &s;
    if (ctx.from_other_host(i)) {  // from here on the trace is this host's clock (lcmtypes/README.md)
      std::string why;
      remote_sample_ = s;
      if (!ctx.localize(remote_sample_.trace, i, &why)) {
        ctx.count_reject(channel::kDevice, Reason{"clock_unmeasured", why});
        return;
      }
      in = &remote_sample_;
    }
    if (auto t = core_.on_device(*in, i.now_us)) {
      t->seq = seq_++;
      ctx.publish(channel::kTarget, *t);
    }
  });
}

}  // namespace tether

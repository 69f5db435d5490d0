#include "services/mapper/mapper_node.hpp"

#include "common/channels.hpp"
#include "common/frames.hpp"

namespace tether {

void MapperNode::setup(NodeContext& ctx) {
  ctx.subscribe<follower_state_t>(channel::kState, [this](const follower_state_t& s, const ReceiveInfo&) {
    core_.on_state(to_isometry(s.tcp_pose), s.gripper_opening);
  });
  ctx.subscribe<authority_t>(channel::kAuthority, [this](const authority_t& a, const ReceiveInfo&) {
    core_.on_authority(a.state, a.scale, a.grant_epoch);
  });
  ctx.subscribe<calibration_t>(channel::kCalibration, [this, &ctx](const calibration_t& c, const ReceiveInfo&) {
    if (c.epoch == calibration_epoch_) return;
    calibration_epoch_ = c.epoch;
    core_.set_calibration(to_isometry(c.base_from_device), c.epoch);
    ctx.log("calibration epoch " + std::to_string(c.epoch) + " (" + c.method + ") in use");
  });
  ctx.subscribe<device_sample_t>(channel::kDevice, [this, &ctx](const device_sample_t& s, const ReceiveInfo& i) {
    if (auto t = core_.on_device(s, i.now_us)) {
      t->seq = seq_++;
      ctx.publish(channel::kTarget, *t);
    }
  });
}

}  // namespace tether

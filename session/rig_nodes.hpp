#pragma once
// Nodes the lockstep rigs share (session/step_rig, session/twin_rig): an authority stand-in that
// grants the servo's instance, and a relay that delivers the follower's states late.
#include <deque>
#include <string>
#include <utility>
#include <vector>

#include <Eigen/Geometry>
#include <tether/authority_t.hpp>
#include <tether/command_lease_t.hpp>
#include <tether/target_t.hpp>

#include "common/channels.hpp"
#include "common/frames.hpp"
#include "common/node.hpp"

namespace tether {

// A rig's operator target: the TCP at `goal`, clutch held, gripper open, acquired now.
inline target_t rig_target(int64_t seq, Micros now, const std::string& base_frame, const Eigen::Isometry3d& goal) {
  target_t t{};
  t.seq = seq;
  t.trace.utime_device = t.trace.utime_acquire = t.trace.utime_mapped = now;
  t.trace.device_seq = seq;
  t.base_frame = base_frame;
  t.tcp_target = t.tcp_target_raw = to_pose(goal);
  t.gripper_opening = 1;
  t.clutch_engaged = true;
  t.mapping_epoch = 1;
  t.scale_translation = t.scale_rotation = 1;
  return t;
}

// What the authority says for a granted operator, and the lease for the servo's instance.
class GrantNode final : public Node {
 public:
  // revoke_after_us >= 0: REVOKED from that long after the start (the twin's hold-on-revoke check).
  explicit GrantNode(std::string servo_instance, Micros revoke_after_us = -1)
      : servo_(std::move(servo_instance)), revoke_after_us_(revoke_after_us) {}
  std::string service_name() const override { return "grant"; }
  void setup(NodeContext& ctx) override {
    const Micros since = ctx.now_us();
    ctx.add_timer("authority", 10'000, [this, &ctx, since](Micros now) {
      const bool revoked = revoke_after_us_ >= 0 && now - since >= revoke_after_us_;
      authority_t a{};
      a.seq = seq_++;
      a.utime = now;
      a.state = revoked ? authority_t::STATE_REVOKED : authority_t::STATE_ACTIVE;
      a.reason_text = revoked ? "revoked by the rig" : "granted by the rig";
      a.scale = revoked ? 0 : 1;  // a REVOKED with a scale is malformed (common/validate.cpp)
      a.grant_epoch = 1;
      a.since_utime = revoked ? since + revoke_after_us_ : since;
      ctx.publish(channel::kAuthority, a);
    });
    ctx.add_timer("lease", 100'000, [this, &ctx](Micros now) {
      command_lease_t l{};
      l.seq = lease_seq_++;
      l.utime = now;
      l.service = "servo";
      l.holder = servo_;
      l.num_instances = 1;
      l.authority_state = authority_t::STATE_ACTIVE;
      ctx.publish(channel::kLease, l);
    });
  }

 private:
  std::string servo_;
  Micros revoke_after_us_;
  int64_t seq_ = 0, lease_seq_ = 0;
};

// Delivers the follower's states onto TETHER_STATE `delay_us` after they were published
// upstream (resealed as the relay), on a 250 us tick.
class StateDelay final : public Node {
 public:
  explicit StateDelay(Micros delay_us) : delay_us_(delay_us) {}
  std::string service_name() const override { return "state-delay"; }
  void setup(NodeContext& ctx) override {
    ctx_ = &ctx;
    sub_ = ctx.bus().subscribe(channel::kStateUpstream, &StateDelay::on_state, this, 10000);
    ctx.add_timer("release", 250, [this, &ctx](Micros now) { release(ctx, now); });
  }
  void on_shutdown(NodeContext& ctx) override {
    if (sub_) ctx.bus().unsubscribe(sub_);
    sub_ = nullptr;
  }

 private:
  void on_state(const lcm::ReceiveBuffer* rb, const std::string& channel) {
    const uint8_t* payload = nullptr;
    size_t n = 0;
    if (ctx_->open(channel, rb->data, rb->data_size, payload, n)) return;
    held_.push_back({ctx_->now_us() + delay_us_, std::vector<uint8_t>(payload, payload + n)});
    if (delay_us_ == 0) release(*ctx_, ctx_->now_us());
  }
  void release(NodeContext& ctx, Micros now) {
    for (; !held_.empty() && held_.front().first <= now; held_.pop_front())
      ctx.publish_raw(channel::kState, held_.front().second.data(), held_.front().second.size());
  }
  Micros delay_us_;
  NodeContext* ctx_ = nullptr;
  tether::BusSubscription* sub_ = nullptr;
  std::deque<std::pair<Micros, std::vector<uint8_t>>> held_;
};

}  // namespace tether

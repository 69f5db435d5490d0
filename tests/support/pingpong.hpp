#pragma once
// Two small nodes that exercise the runtime end to end, used by the lockstep determinism and the
// multi-process tests (and by tether-test-pingpong):
//  - PingNode publishes device samples on TEST_PING at a fixed period with a pose drawn from a
//    seeded generator (so the payload is reproducible), then stops after `count` samples;
//  - PongNode answers every ping on TEST_PONG with a target whose pose is the ping pose moved by a
//    fixed transform, carrying the trace forward, and publishes a running summary on
//    TEST_PONG_SUMMARY from its own timer (so timer/message interleaving is part of the stream).
#include <cstdint>
#include <string>

#include "common/frames.hpp"
#include "common/node.hpp"
#include "common/random.hpp"

namespace tether::testing {

inline constexpr const char* kPingChannel = "TEST_PING";
inline constexpr const char* kPongChannel = "TEST_PONG";
inline constexpr const char* kPongSummaryChannel = "TEST_PONG_SUMMARY";

using tether::splitmix64;
using tether::uniform01;

class PingNode final : public Node {
 public:
  PingNode(uint64_t seed, int64_t count, Micros period_us) : rng_(seed), count_(count), period_us_(period_us) {}
  std::string service_name() const override { return "ping"; }
  void setup(NodeContext& ctx) override {
    ctx.add_timer("ping", period_us_, [this, &ctx](Micros now) { tick(ctx, now); });
  }
  int64_t sent() const { return seq_; }

 private:
  void tick(NodeContext& ctx, Micros now) {
    if (seq_ >= count_) {
      ctx.request_stop(0, "sent " + std::to_string(count_) + " pings");
      return;
    }
    device_sample_t s{};
    s.seq = seq_++;
    s.trace.utime_device = now;
    s.trace.utime_acquire = now;
    s.trace.device_seq = s.seq;
    s.device_id = "ping";
    s.device_kind = device_sample_t::KIND_SYNTHETIC;
    const Eigen::Quaterniond q =
        Eigen::Quaterniond(uniform01(rng_) - 0.5, uniform01(rng_) - 0.5, uniform01(rng_) - 0.5, uniform01(rng_) - 0.5)
            .normalized();
    Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
    T.linear() = q.toRotationMatrix();
    T.translation() = Eigen::Vector3d(uniform01(rng_), uniform01(rng_), uniform01(rng_));
    s.pose = to_pose(T);
    s.pose_valid = true;
    s.trigger = static_cast<float>(uniform01(rng_));
    s.confidence = 1.0f;
    ctx.publish(kPingChannel, s);
  }
  uint64_t rng_;
  int64_t count_;
  Micros period_us_;
  int64_t seq_ = 0;
};

class PongNode final : public Node {
 public:
  PongNode(int64_t stop_after, Micros summary_period_us) : stop_after_(stop_after), summary_period_us_(summary_period_us) {}
  std::string service_name() const override { return "pong"; }
  void setup(NodeContext& ctx) override {
    ctx.subscribe<device_sample_t>(
        kPingChannel, [this, &ctx](const device_sample_t& s, const ReceiveInfo& info) { answer(ctx, s, info.now_us); });
    ctx.add_timer("summary", summary_period_us_, [this, &ctx](Micros now) {
      heartbeat_t sum{};
      sum.seq = summary_seq_++;
      sum.utime = now;
      sum.service = "pong_summary";
      sum.counter_names = {"answered", "last_device_seq"};
      sum.counter_values = {answered_, last_device_seq_};
      sum.num_counters = 2;
      ctx.publish(kPongSummaryChannel, sum);
    });
  }
  int64_t answered() const { return answered_; }

 private:
  void answer(NodeContext& ctx, const device_sample_t& s, Micros now) {
    Eigen::Isometry3d offset = Eigen::Isometry3d::Identity();
    offset.translate(Eigen::Vector3d(0.1, -0.2, 0.3));
    offset.rotate(Eigen::AngleAxisd(0.5, Eigen::Vector3d::UnitZ()));
    target_t t{};
    t.seq = answered_++;
    t.trace = s.trace;
    t.trace.utime_mapped = now;
    t.base_frame = "base";
    t.tcp_target = to_pose(offset * to_isometry(s.pose));
    t.tcp_target_raw = s.pose;
    t.gripper_opening = s.trigger;
    t.scale_translation = 1.0;
    t.scale_rotation = 1.0;
    last_device_seq_ = s.seq;
    ctx.publish(kPongChannel, t);
    if (stop_after_ > 0 && answered_ >= stop_after_) ctx.request_stop(0, "answered " + std::to_string(answered_));
  }
  int64_t stop_after_;
  Micros summary_period_us_;
  int64_t answered_ = 0, last_device_seq_ = -1, summary_seq_ = 0;
};

}  // namespace tether::testing

#pragma once
// A lockstep node that delivers one channel's messages onto another a fixed time later: feedback
// delay for a test (the follower publishes TETHER_STATE_UPSTREAM, the relay delays it onto
// TETHER_STATE). Only what opens under the bus key is relayed, resealed as the relay, in order;
// releases happen on a `tick_us` timer, so a delay is exact to within one tick.
#include <deque>
#include <string>
#include <vector>

#include <lcm/lcm-cpp.hpp>

#include "common/node.hpp"

namespace tether::testing {

class DelayRelay final : public Node {
 public:
  DelayRelay(std::string from, std::string to, Micros delay_us, Micros tick_us = 250)
      : from_(std::move(from)), to_(std::move(to)), delay_us_(delay_us), tick_us_(tick_us) {}
  std::string service_name() const override { return "delay-relay"; }

  void setup(NodeContext& ctx) override {
    ctx_ = &ctx;
    sub_ = ctx.lcm().subscribe(from_, &DelayRelay::on_message, this);
    sub_->setQueueCapacity(10000);
    ctx.add_timer("release", tick_us_, [this, &ctx](Micros now) { release(ctx, now); });
  }
  void on_shutdown(NodeContext& ctx) override {
    if (sub_) ctx.lcm().unsubscribe(sub_);
    sub_ = nullptr;
  }
  int64_t relayed() const { return relayed_; }
  int64_t refused() const { return refused_; }

 private:
  struct Held {
    Micros due;
    std::vector<uint8_t> payload;
  };
  void on_message(const lcm::ReceiveBuffer* rb, const std::string& channel) {
    const uint8_t* payload = nullptr;
    size_t n = 0;
    if (ctx_->open(channel, rb->data, rb->data_size, payload, n)) {
      ++refused_;
      return;
    }
    held_.push_back({ctx_->now_us() + delay_us_, std::vector<uint8_t>(payload, payload + n)});
    if (delay_us_ == 0) release(*ctx_, ctx_->now_us());
  }
  void release(NodeContext& ctx, Micros now) {
    while (!held_.empty() && held_.front().due <= now) {
      ctx.publish_raw(to_, held_.front().payload.data(), held_.front().payload.size());
      held_.pop_front();
      ++relayed_;
    }
  }

  std::string from_, to_;
  Micros delay_us_, tick_us_;
  NodeContext* ctx_ = nullptr;
  lcm::Subscription* sub_ = nullptr;
  std::deque<Held> held_;
  int64_t relayed_ = 0, refused_ = 0;
};

}  // namespace tether::testing

#include "services/clock/clock_node.hpp"

#include <time.h>

#include <cerrno>
#include <cstring>
#include <stdexcept>

#include "common/channels.hpp"

namespace tether {

Micros ClockNode::arrival_us(const NodeContext& ctx, const ReceiveInfo& i) const {
  if (!kernel_stamps_ || i.lcm_recv_utime <= 0) return i.now_us;
  // The kernel's stamp is wall-clock time: its age now, taken off this node's clock now.
  timespec wall{};
  clock_gettime(CLOCK_REALTIME, &wall);
  const Micros now = ctx.now_us();
  const Micros age = static_cast<Micros>(wall.tv_sec) * kMicrosPerSecond + wall.tv_nsec / 1000 - i.lcm_recv_utime;
  return age >= 0 && age < kMicrosPerSecond ? now - age : i.now_us;  // a wall-clock step: the dispatch time
}

void ClockNode::setup(NodeContext& ctx) {
  host_ = std::string(host_of_instance(ctx.instance()));
  if (cfg_.role == "responder") {
    health_.text = "responder on host " + host_;
    ctx.subscribe<clock_exchange_t>(channel::kClockExchange, [this, &ctx](const clock_exchange_t& q, const ReceiveInfo& i) {
      if (q.kind != clock_exchange_t::KIND_REQUEST) return;  // replies are for the reference
      if (q.reference_host == host_) {
        ctx.counters().add("request.same_host");  // a reference next to us: nothing to measure
        return;
      }
      clock_exchange_t r = clock_reply(q, host_, arrival_us(ctx, i), ctx.now_us());
      r.seq = seq_++;
      ctx.publish(channel::kClockExchange, r);
      ctx.counters().add("replies");
    });
    return;
  }
  reference_.emplace(cfg_, ctx.instance(), host_);
  if (!record_path_.empty()) {
    record_ = std::fopen(record_path_.c_str(), "w");
    if (!record_) throw std::runtime_error("cannot write " + record_path_ + ": " + std::strerror(errno));
  }
  health_.text = "reference on host " + host_ + ": no host answered yet";
  ctx.subscribe<clock_exchange_t>(channel::kClockExchange, [this, &ctx](const clock_exchange_t& r, const ReceiveInfo& i) {
    if (r.kind != clock_exchange_t::KIND_REPLY || r.reference != ctx.instance()) return;
    std::string why;
    const int64_t steps = reference_->steps_total();
    const Micros t4 = arrival_us(ctx, i);
    if (record_)
      std::fprintf(record_, "{\"exchange\": [%lld, %lld, %lld, %lld], \"remote_host\": \"%s\"}\n", static_cast<long long>(r.t1),
                   static_cast<long long>(r.t2), static_cast<long long>(r.t3), static_cast<long long>(t4), r.remote_host.c_str());
    if (reference_->on_reply(r, t4, &why)) {
      ctx.counters().add("exchanges");
    } else if (reference_->steps_total() > steps) {
      ctx.counters().add("steps");
      ctx.log(why);
      publish_estimates(ctx, i.now_us);  // a step is news: every host stops trusting that clock now
    } else {
      ctx.count_reject(channel::kClockExchange, Reason{"reply_refused", why});
    }
  });
  ctx.add_timer("request", period_from_rate_hz(cfg_.exchange_rate_hz), [this, &ctx](Micros) {
    // t1 read now, not the timer's deadline: a late wake-up must not widen the bounds' start.
    clock_exchange_t q = reference_->request(ctx.now_us());
    q.seq = seq_++;
    ctx.publish(channel::kClockExchange, q);
  });
  ctx.add_timer("publish", period_from_rate_hz(cfg_.publish_rate_hz), [this, &ctx](Micros now) { publish_estimates(ctx, now); });
}

void ClockNode::publish_estimates(NodeContext& ctx, Micros now) {
  {
    std::string text;
    for (clock_offset_t& m : reference_->estimates(now)) {
      m.seq = offset_seq_++;
      ctx.publish(channel::kClock, m);
      if (record_) {
        std::fprintf(record_,
                     "{\"utime\": %lld, \"remote_host\": \"%s\", \"valid\": %s, \"offset_us\": %.3f, \"uncertainty_us\": "
                     "%.3f, \"drift_ppm\": %.4f, \"min_round_trip_us\": %.1f, \"exchanges\": %d, \"steps\": %lld}\n",
                     static_cast<long long>(m.utime), m.remote_host.c_str(), m.valid ? "true" : "false", m.offset_us,
                     m.uncertainty_us, m.drift_ppm, m.min_round_trip_us, m.exchanges, static_cast<long long>(m.steps));
        std::fflush(record_);
      }
      char line[200];
      std::snprintf(line, sizeof line, "%s%s %+.1f us +- %.1f", text.empty() ? "" : "; ", m.remote_host.c_str(), m.offset_us,
                    m.uncertainty_us);
      text += m.valid ? std::string(line) : "; " + m.remote_host + " not measured: " + m.status_text;
    }
    health_.status = heartbeat_t::STATUS_OK;
    health_.text = "reference on host " + host_ + (text.empty() ? ": no host answered yet" : ": " + text);
  }
}

}  // namespace tether

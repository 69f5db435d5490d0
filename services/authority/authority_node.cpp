#include "services/authority/authority_node.hpp"

#include <cmath>

#include "common/channels.hpp"

namespace tether {

void AuthorityNode::setup(NodeContext& ctx) {
  core_ = AuthorityMonitor(cfg_, ctx.now_us());
  ctx.subscribe<device_sample_t>(channel::kDevice, [this, &ctx](const device_sample_t& s, const ReceiveInfo& i) {
    const device_sample_t* local = on_local_clock(ctx, s, i);
    if (!local) {
      publish_transitions(ctx);
      return;
    }
    core_.on_device(*local, i.now_us);
    // The verdict on this sample goes out now: the servo commands the sample's target only once
    // it has heard a verdict at least as new as the sample (services/servo/servo_node.cpp).
    if (!publish_transitions(ctx) && cfg_.publish_on_sample) publish_authority(ctx, i.now_us);
    if (cfg_.publish_on_sample) ctx.restart_timer(authority_timer_);
  });
  ctx.on_reject([this, &ctx](const std::string& channel, const Reason& r) {
    if (is_seal_failure(r.code)) {  // never decoded: not the device's fault, but someone is forging
      core_.on_seal_failure(channel, r.code, ctx.now_us());
    } else if (r.code == "clock_unmeasured") {  // authentic, from a host whose clock is not measured
      if (channel == channel::kDevice)
        core_.on_unmeasured_clock(r.text, r.text.find(kClockStepText) != std::string::npos, ctx.now_us());
    } else if (channel == channel::kDevice) {
      core_.on_invalid_device(r.code, ctx.now_us());
    }
    publish_transitions(ctx);
  });
  ctx.subscribe<operator_event_t>(channel::kOperator, [this, &ctx](const operator_event_t& e, const ReceiveInfo& i) {
    const operator_event_t* event = &e;
    if (ctx.from_other_host(i) && e.utime > 0) {
      // An ACK from the operator's host is fresh or stale on this host's clock, read as old as the
      // offset's uncertainty allows; its seal let it through, so that clock is measured.
      const auto stamp = ctx.to_local(e.utime, i);
      if (!stamp) {
        ctx.counters().add("operator_event.clock_unmeasured");
        return;
      }
      local_event_ = e;
      local_event_.utime = stamp->oldest();
      event = &local_event_;
    }
    core_.on_operator(*event, i.now_us);
    publish_transitions(ctx);
  });
  ctx.subscribe<heartbeat_t>(channel::kHeartbeat, [this, &ctx](const heartbeat_t& h, const ReceiveInfo& i) {
    core_.on_heartbeat(h, i.now_us);
    publish_transitions(ctx);
  });
  ctx.subscribe<process_status_v2_t>(channel::kProcessV2, [this, &ctx](const process_status_v2_t& p, const ReceiveInfo& i) {
    core_.on_process(p, i.now_us);
    publish_transitions(ctx);
  });
  ctx.subscribe<episode_event_t>(channel::kEpisode, [this, &ctx](const episode_event_t& e, const ReceiveInfo& i) {
    core_.on_episode(e, i.now_us);
    publish_transitions(ctx);
  });
  authority_timer_ = ctx.add_timer("authority", period_from_rate_hz(cfg_.publish_rate_hz), [this, &ctx](Micros now) {
    core_.evaluate(now);
    publish_transitions(ctx);
    publish_authority(ctx, now);
    if (core_.lease_holder(now) != last_holder_) publish_lease(ctx, now);  // news goes out at once
    ctx.counters().add("duplicate_service", core_.duplicates_detected() - ctx.counters().get("duplicate_service"));
  });
  // Every message on the bus wakes every process on it: the lease, which rarely changes, goes
  // at 10 Hz (and on change), not with every 100 Hz authority message.
  ctx.add_timer("lease", period_from_rate_hz(cfg_.lease_rate_hz), [this, &ctx](Micros now) { publish_lease(ctx, now); });
}

const device_sample_t* AuthorityNode::on_local_clock(NodeContext& ctx, const device_sample_t& s, const ReceiveInfo& i) {
  const std::string_view host = host_of_instance(i.sender);
  if (host.empty() || host == ctx.clocks().own_host()) return &s;  // one host: its stamps are ours
  // A step the reference saw on that host since the last sample: none of its stamps can be trusted
  // until the operator re-arms on a clock measured again.
  const int64_t steps = ctx.clocks().steps(host);
  auto [seen, first] = clock_steps_seen_.try_emplace(std::string(host), steps);
  if (steps > seen->second) {
    seen->second = steps;
    core_.on_unmeasured_clock(ctx.clocks().step_text(host), /*step=*/true, i.now_us);
    return nullptr;
  }
  if (s.trace.utime_acquire <= 0) return &s;  // no acquire stamp: only its arrival counts
  std::string why;
  const auto stamp = ctx.to_local(s.trace.utime_acquire, i, &why);
  if (!stamp) {
    core_.on_unmeasured_clock(why, /*step=*/false, i.now_us);
    return nullptr;
  }
  // Read on this host's clock, and as old as the offset's uncertainty allows: the conservative age.
  local_sample_ = s;
  local_sample_.trace.utime_acquire = stamp->oldest();
  return &local_sample_;
}

bool AuthorityNode::publish_transitions(NodeContext& ctx) {
  bool any = false;
  for (const auto& t : core_.take_transitions()) {
    any = true;
    ctx.publish(channel::kWatchdog, to_watchdog_event(t, event_seq_++));
    ctx.counters().add(std::string("transition.to_") + authority_state_name(t.to));
    // A transition is news: publish the new state now, not at the next tick.
    publish_state(ctx, t.utime);
  }
  return any;
}

void AuthorityNode::publish_authority(NodeContext& ctx, Micros now) {
  authority_t a = core_.message(now);
  a.seq = seq_++;
  ctx.publish(channel::kAuthority, a);
}

void AuthorityNode::publish_state(NodeContext& ctx, Micros now) {
  publish_authority(ctx, now);
  publish_lease(ctx, now);
}

void AuthorityNode::publish_lease(NodeContext& ctx, Micros now) {
  command_lease_t l = core_.lease(now);
  l.seq = lease_seq_++;
  last_holder_ = l.holder;
  ctx.publish(channel::kLease, l);
}

Health AuthorityNode::health() const {
  return {heartbeat_t::STATUS_OK, std::string(authority_state_name(core_.state()))};
}

}  // namespace tether

#include "services/feedback/feedback_node.hpp"

#include "common/channels.hpp"

namespace tether {

void FeedbackNode::setup(NodeContext& ctx) {
  ctx.subscribe<authority_t>(channel::kAuthority,
                             [this](const authority_t& a, const ReceiveInfo& i) { core_.on_authority(a, i.now_us); });
  // The status line shows the newest of each at 10 Hz: samples, targets and commands (90-500 Hz)
  // need not wake the feedback line; the authority's verdicts and watchdog events do.
  ctx.subscribe_latest<device_sample_t>(channel::kDevice,
                                        [this](const device_sample_t& s, const ReceiveInfo& i) { core_.on_device(s, i.now_us); });
  ctx.subscribe_latest<target_t>(channel::kTarget,
                                 [this](const target_t& t, const ReceiveInfo& i) { core_.on_target(t, i.now_us); });
  ctx.subscribe_latest<joint_command_t>(
      channel::kCommand, [this](const joint_command_t& c, const ReceiveInfo& i) { core_.on_command(c, i.now_us); });
  ctx.subscribe<watchdog_event_t>(channel::kWatchdog, [this](const watchdog_event_t& e, const ReceiveInfo&) {
    std::fprintf(out_, "%s%s\n", tty_ ? "\r\033[K" : "", core_.on_watchdog(e).c_str());
    std::fflush(out_);
  });
  ctx.add_timer("status", 100'000, [this](Micros now) {
    if (tty_) {
      std::fprintf(out_, "\r\033[K%s", core_.status_line(now).c_str());
    } else if (ticks_ % 10 == 0) {
      std::fprintf(out_, "%.1f %s\n", to_seconds(now), core_.status_line(now).c_str());
    }
    ++ticks_;
    std::fflush(out_);
  });
}

}  // namespace tether

// tether-spy-tap: lets lcm-spy show a sealed session. It listens on the control bus, opens
// every sealed message with the bus key (refusing forgeries and replays as any service would)
// and republishes the inner message, same channel name, on a separate mirror bus that nothing
// in the loop listens to. deploy/lcm-spy starts it and points lcm-spy at the mirror.
//   tether-spy-tap [--lcm-url CONTROL] [--mirror-url MIRROR]
#include <iostream>
#include <memory>

#include "common/channels.hpp"
#include "common/cli.hpp"
#include "common/runtime.hpp"

namespace {

class SpyTap final : public tether::Node {
 public:
  explicit SpyTap(std::string mirror_url) : mirror_url_(std::move(mirror_url)) {}
  std::string service_name() const override { return "spy-tap"; }
  void setup(tether::NodeContext& ctx) override {
    ctx_ = &ctx;
    mirror_ = tether::open_lcm(mirror_url_);
    sub_ = ctx.bus().subscribe("TETHER_.*", &SpyTap::on_message, this, tether::kDefaultQueueCapacity);
    ctx.log("mirroring the opened messages of the control bus onto " + mirror_url_);
  }
  void on_shutdown(tether::NodeContext& ctx) override {
    if (sub_) ctx.bus().unsubscribe(sub_);
    sub_ = nullptr;
  }

 private:
  void on_message(const lcm::ReceiveBuffer* rb, const std::string& channel) {
    const uint8_t* inner = nullptr;
    size_t n = 0;
    if (auto r = ctx_->open(channel, rb->data, rb->data_size, inner, n)) {
      ctx_->count_reject(channel, *r);  // shown in lcm-spy as a counter in the tap's heartbeat
      return;
    }
    mirror_->publish(channel, inner, static_cast<unsigned>(n));
    ctx_->counters().add("mirrored");
  }
  std::string mirror_url_;
  std::unique_ptr<lcm::LCM> mirror_;
  tether::BusSubscription* sub_ = nullptr;
  tether::NodeContext* ctx_ = nullptr;
};

}  // namespace

int main(int argc, char** argv) {
  CLI::App app("Opens a sealed Tether bus with the bus key and mirrors the inner messages onto a second bus for lcm-spy.",
               "tether-spy-tap");
  tether::CommonFlags flags;
  tether::add_common_flags(app, flags);
  std::string mirror = "udpm://239.255.76.67:7671?ttl=0";
  app.add_option("--mirror-url", mirror, "where the opened messages go (lcm-spy listens here; nothing in the loop does)");
  return tether::run_main(app, argc, argv, [&] {
    tether::RealtimeOptions rt;
    if (!flags.lcm_url.empty()) rt.lcm_url = flags.lcm_url;
    if (mirror == rt.lcm_url) throw std::invalid_argument("--mirror-url must differ from the control bus");
    SpyTap tap(mirror);
    return tether::run_realtime(tap, rt);
  });
}

// tether-bus-check: proves that LCM on a URL delivers to this host: sends N heartbeats to itself
// through the bus and reports how many came back and how long one hop took.
#include <chrono>
#include <iostream>

#include "common/channels.hpp"
#include "common/cli.hpp"
#include "common/decode.hpp"
#include "common/runtime.hpp"
#include "common/stats.hpp"

namespace {
struct Echo {
  tether::SystemClock clock;
  tether::StreamingStats hop_us;
  int received = 0;
  void on(const lcm::ReceiveBuffer* rb, const std::string&) {
    tether::heartbeat_t h;
    if (tether::decode_only(rb->data, rb->data_size, h)) return;
    if (h.service != "bus-check") return;
    ++received;
    hop_us.add(static_cast<double>(clock.now_us() - h.utime));
  }
};
}  // namespace

int main(int argc, char** argv) {
  CLI::App app("Sends messages to itself over an LCM bus and reports whether and how fast they arrive.", "tether-bus-check");
  tether::CommonFlags flags;
  int count = 200;
  app.add_option("-n,--count", count, "messages to send")->check(CLI::Range(1, 100000));
  tether::add_common_flags(app, flags);
  return tether::run_main(app, argc, argv, [&] {
    const std::string url = flags.lcm_url.empty() ? tether::default_lcm_url() : flags.lcm_url;
    auto lcm = tether::open_lcm(url);
    Echo echo;
    lcm::Subscription* sub = lcm->subscribe("TETHER_BUS_CHECK", &Echo::on, &echo);
    sub->setQueueCapacity(count + 10);
    std::vector<uint8_t> buf;
    for (int i = 0; i < count; ++i) {
      tether::heartbeat_t h{};
      h.seq = i;
      h.service = "bus-check";
      h.utime = echo.clock.now_us();
      tether::encode_into(h, buf);
      lcm->publish("TETHER_BUS_CHECK", buf.data(), static_cast<unsigned>(buf.size()));
      lcm->handleTimeout(1);
    }
    const auto end = std::chrono::steady_clock::now() + std::chrono::seconds(2);
    while (echo.received < count && std::chrono::steady_clock::now() < end) lcm->handleTimeout(20);
    std::cout << "bus " << url << ": " << echo.received << "/" << count << " messages came back";
    if (echo.received > 0) std::cout << ", one hop median " << echo.hop_us.p50() << " us, p99 " << echo.hop_us.p99() << " us";
    std::cout << "\n";
    if (echo.received == 0) {
      std::cerr << "tether-bus-check: nothing came back: multicast is not delivered on this host "
                   "(see deploy/bus-check --fix)\n";
      return 1;
    }
    return echo.received == count ? 0 : 1;
  });
}

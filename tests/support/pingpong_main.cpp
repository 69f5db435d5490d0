// tether-test-pingpong: runs PingNode or PongNode as a real process (tests/runtime).
#include "common/cli.hpp"
#include "common/runtime.hpp"
#include "tests/support/pingpong.hpp"

int main(int argc, char** argv) {
  CLI::App app("Test node: ping publishes seeded device samples, pong answers them.", "tether-test-pingpong");
  std::string role, url;
  uint64_t seed = 1;
  int64_t count = 100;
  int64_t period_us = 10'000, summary_period_us = 30'000;
  app.add_option("--role", role, "ping or pong")->required()->check(CLI::IsMember({"ping", "pong"}));
  app.add_option("--lcm-url", url, "bus")->required();
  app.add_option("--seed", seed, "ping payload seed");
  app.add_option("--count", count, "pings to send / answers before stopping (0: run until signalled)");
  app.add_option("--period-us", period_us, "ping period");
  app.add_option("--summary-period-us", summary_period_us, "pong summary period");
  return tether::run_main(app, argc, argv, [&] {
    tether::RealtimeOptions opt;
    opt.lcm_url = url;
    if (role == "ping") {
      tether::testing::PingNode node(seed, count, period_us);
      return tether::run_realtime(node, opt);
    }
    tether::testing::PongNode node(count, summary_period_us);
    return tether::run_realtime(node, opt);
  });
}

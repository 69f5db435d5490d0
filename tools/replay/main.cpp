// tether-replay: the reference logs for replay tests, and the field-by-field comparison.
//   tether-replay fixture --out tests/fixtures/replay [--seed 3] [--seconds 4]
//       a lockstep episode's first seconds: the inputs of the mapper and servo and what they
//       produced (TETHER_TARGET, TETHER_COMMAND, TETHER_WATCHDOG), as one LCM log
//   tether-replay compare RECORDED.lcmlog REPLAYED.lcmlog
//       the replayed outputs against the recorded ones, per field with its tolerance
#include <lcm/lcm-cpp.hpp>

#include <filesystem>
#include <iostream>
#include <regex>

#include "common/channels.hpp"
#include "common/cli.hpp"
#include "common/robot/robot_description.hpp"
#include "session/lockstep_session.hpp"
#include "tools/replay/replay_compare.hpp"

namespace {

// Joins the lockstep loop as a node so it hears everything from the first tick (the calibration
// record at start-up included).
struct LogWriter final : tether::Node {
  std::string service_name() const override { return "replay-recorder"; }
  void setup(tether::NodeContext& ctx) override {
    context = &ctx;
    sub = ctx.bus().subscribe(".*", &LogWriter::on, this, 1000000);
  }
  tether::BusSubscription* sub = nullptr;
  tether::NodeContext* context = nullptr;
  lcm::LogFile* log = nullptr;
  std::regex keep;
  int64_t events = 0;
  void on(const lcm::ReceiveBuffer* rb, const std::string& channel) {
    if (!std::regex_match(channel, keep)) return;
    lcm::LogEvent e{};
    e.eventnum = events++;
    e.timestamp = context->now_us();  // the lockstep clock: lcm-logplayer replays at this pace
    e.channel = channel;
    e.datalen = static_cast<int32_t>(rb->data_size);
    e.data = rb->data;
    log->writeEvent(&e);
  }
};

}  // namespace

int main(int argc, char** argv) {
  CLI::App app("Replay fixtures (lockstep), the comparison of replayed outputs with recorded ones, and log digests.",
               "tether-replay");
  app.require_subcommand(1);
  std::string out, robot = "arm7", recorded, replayed;
  int64_t seed = 3;
  double seconds = 4;
  std::string config_path;
  auto* fixture = app.add_subcommand("fixture", "write OUT/replay-<robot>.lcmlog from a lockstep episode");
  fixture->add_option("--config", config_path, "session config (the replaying processes must use the same)")
      ->check(CLI::ExistingFile);
  fixture->add_option("--out", out, "folder")->required();
  fixture->add_option("--seed", seed, "episode seed");
  fixture->add_option("--seconds", seconds, "how much of the episode")->check(CLI::Range(0.5, 60.0));
  tether::add_robot_option(*fixture, robot);
  auto* compare =
      app.add_subcommand("compare", "compare replayed outputs with recorded ones; exit 1 on a difference over tolerance");
  compare->add_option("recorded", recorded, "the reference log")->required()->check(CLI::ExistingFile);
  compare->add_option("replayed", replayed, "the log of the replay")->required()->check(CLI::ExistingFile);
  std::vector<std::string> digest_logs;
  std::string digest_skip = "TETHER_HEARTBEAT";
  auto* digest =
      app.add_subcommand("digest", "SHA-256 of each log's channels and payloads (not its stamps): equal for equal behaviour");
  digest->add_option("logs", digest_logs, "lcm-log files")->required()->check(CLI::ExistingFile);
  digest->add_option("--skip", digest_skip,
                     "regex of channels left out (default: heartbeats, which carry CPU times); '' keeps all");
  return tether::run_main(app, argc, argv, [&]() -> int {
    if (*digest) {
      for (const auto& log : digest_logs) {
        const auto d = tether::digest_log(log, digest_skip);
        std::cout << d.sha256 << "  " << d.events << " events (" << d.skipped << " skipped)  " << log << "\n";
      }
      return 0;
    }
    if (*compare) {
      const auto cmp =
          tether::compare_replay(tether::ReplayOutputs::from_log(recorded), tether::ReplayOutputs::from_log(replayed));
      std::cout << cmp.table();
      return cmp.pass() ? 0 : 1;
    }
    std::filesystem::create_directories(out);
    const std::string path = out + "/replay-" + tether::robot_files(robot).name + ".lcmlog";
    tether::Config cfg = tether::load_config_or_defaults(config_path);
    tether::SessionOptions so = tether::SessionOptions::from(cfg, ".", robot);
    // The replay tests run the replayed services in a time namespace whose clock reads the log's
    // stamps; starting at 30 s leaves them room to start before the log's first stamp.
    so.start_us = 30'000'000;
    tether::accept_other_service_sections(cfg, {});
    cfg.finish();
    lcm::LogFile log(path, "w");
    if (!log.good()) throw std::runtime_error(path + ": cannot write");
    LogWriter w;
    w.log = &log;
    w.keep = std::regex("TETHER_(DEVICE|OPERATOR|STATE|AUTHORITY|CALIBRATION|EPISODE|WATCHDOG|TARGET|COMMAND)");
    tether::LockstepSession session(so, {&w});
    session.start_episode(seed);
    session.lockstep().run_for(tether::from_seconds(seconds));
    session.lockstep().bus().unsubscribe(w.sub);
    std::cout << path << ": " << w.events << " events, " << std::filesystem::file_size(path) / 1024 << " KiB (seed " << seed
              << ", " << seconds << " s of " << robot << ")\n";
    return 0;
  });
}

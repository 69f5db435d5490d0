// tether-bench-pipeline: the loop's latency live. device-sim -> mapper -> servo -> follower-sim
// (plus authority) as separate processes over UDP multicast at each rate (device, servo and
// follower state all at that rate), for --seconds each: per-stage and end-to-end p50/p95/p99/max
// from the trace stamps. In the same run, on the same bus, a bare LCM hop between two trivial
// processes at the same rate, on the transport the services use (common/transport: direct udpm
// unless TETHER_TRANSPORT=lcm): the ratio end-to-end / (3 hops x bare hop) at p50 says what the
// stack adds beyond the transport. Beside it, the same hop sealed (common/seal.hpp: seal before
// send, MAC, freshness and replay window before the stamp is read), and the same hop through
// lcm::LCM at both ends (LCM's receive thread), in rotating order every period, so the
// differences are what sealing adds and what LCM's own receive path costs, under the same load.
#include <fcntl.h>
#include <poll.h>

#include <filesystem>
#include <iostream>
#include <map>

#include "common/channels.hpp"
#include "common/cli.hpp"
#include "common/robot/robot_description.hpp"
#include "common/decode.hpp"
#include "common/runtime.hpp"
#include "common/seal.hpp"
#include "tools/bench/bench_util.hpp"
#include "tools/plot/plot.hpp"

namespace {

constexpr const char* kHopChannel = "BENCH_HOP";
constexpr const char* kSealedHopChannel = "BENCH_HOP_SEALED";
constexpr const char* kLcmHopChannel = "BENCH_HOP_LCM";
volatile sig_atomic_t g_stop = 0;

// The bus key the services use ($TETHER_BUS_KEY or the default file), or null: no sealed hop.
std::shared_ptr<tether::Keyring> bench_keys() {
  try {
    return tether::Keyring::load(tether::bus_key_path_from_env());
  } catch (const std::exception& e) {
    std::cerr << "tether-bench-pipeline: no sealed hop (" << e.what() << ")\n";
    return nullptr;
  }
}

// --role hop: publish a stamped sample at the rate (the bare hop's sender), the same sample sealed
// on a second channel, and through lcm::LCM on a third, in rotating order.
int run_hop_sender(const std::string& url, double rate_hz, double seconds) {
  auto bus = tether::open_bus(url);
  auto lcm = tether::open_lcm(url);
  tether::SystemClock clock;
  auto keys = bench_keys();
  std::unique_ptr<tether::Sealer> sealer;
  if (keys) sealer = std::make_unique<tether::Sealer>(keys, "bench-hop@" + std::to_string(getpid()), clock.now_us());
  std::vector<uint8_t> sealed;
  const tether::Micros period = tether::period_from_rate_hz(rate_hz);
  tether::Micros next = clock.now_us();
  const tether::Micros end = next + tether::from_seconds(seconds);
  std::vector<uint8_t> buf;
  int64_t seq = 0;
  signal(SIGINT, [](int) { g_stop = 1; });
  while (!g_stop && clock.now_us() < end) {
    tether::device_sample_t s{};
    s.seq = seq++;
    s.pose.orientation[0] = 1;
    s.device_id = "hop";
    auto bare = [&] {
      s.trace.utime_acquire = s.trace.utime_device = clock.now_us();
      tether::encode_into(s, buf);
      bus->publish(kHopChannel, buf.data(), static_cast<unsigned>(buf.size()));
    };
    auto through_lcm = [&] {
      s.trace.utime_acquire = s.trace.utime_device = clock.now_us();
      tether::encode_into(s, buf);
      lcm->publish(kLcmHopChannel, buf.data(), static_cast<unsigned>(buf.size()));
    };
    auto seal = [&] {
      if (!sealer) return;
      s.trace.utime_acquire = s.trace.utime_device = clock.now_us();
      tether::encode_into(s, buf);
      sealer->seal(kSealedHopChannel, buf.data(), buf.size(), clock.now_us(), sealed);
      bus->publish(kSealedHopChannel, sealed.data(), static_cast<unsigned>(sealed.size()));
    };
    switch (s.seq % 3) {
      case 0:
        bare(), seal(), through_lcm();
        break;
      case 1:
        seal(), through_lcm(), bare();
        break;
      default:
        through_lcm(), bare(), seal();
        break;
    }
    next += period;
    const tether::Micros wait = next - clock.now_us();
    if (wait > 0) std::this_thread::sleep_for(std::chrono::microseconds(wait));
  }
  return 0;
}

struct Collector {
  tether::SystemClock clock;
  bool measuring = false;
  tether::StreamingStats acquire_mapped, mapped_command, command_state, acquire_state, hop, sealed_hop, lcm_hop;
  std::unique_ptr<tether::Verifier> verifier;  // opens the sealed hop (null without a key)
  int64_t sealed_hop_refused = 0;
  tether::StreamingStats acquire_state_moving;
  // Each device sample once, at the first state that carries it: its own latency. The per-command
  // figure above also counts a command the servo's floor timer sent on the previous sample when
  // a sample was late, whose state is that older sample's age.
  tether::StreamingStats first_effect;
  int64_t last_device_seq = -1;
  int64_t last_state_command_us = 0;
  int8_t authority = -1;
  bool task_success = false;
  std::string episode;
  int64_t targets = 0, commands = 0, states = 0, hops = 0, sealed_hops = 0, lcm_hops = 0;
  // Raw samples [ms] for the histogram (capped: the stats above see everything).
  std::vector<double> e2e_ms, mapped_command_ms, command_state_ms, hop_ms, sealed_hop_ms, lcm_hop_ms;
  static void keep(std::vector<double>& v, double us) {
    if (v.size() < 500000) v.push_back(us / 1e3);
  }
  void on_target(const lcm::ReceiveBuffer* rb, const std::string&) {
    tether::target_t t;
    if (tether::decode_only(rb->data, rb->data_size, t) || !measuring) return;
    ++targets;
    if (t.trace.utime_acquire > 0) acquire_mapped.add(static_cast<double>(t.trace.utime_mapped - t.trace.utime_acquire));
  }
  void on_command(const lcm::ReceiveBuffer* rb, const std::string&) {
    tether::joint_command_t c;
    if (tether::decode_only(rb->data, rb->data_size, c) || !measuring) return;
    ++commands;
    if (c.mode == tether::joint_command_t::MODE_POSITION && c.trace.utime_mapped > 0) {
      mapped_command.add(static_cast<double>(c.trace.utime_command - c.trace.utime_mapped));
      keep(mapped_command_ms, static_cast<double>(c.trace.utime_command - c.trace.utime_mapped));
    }
  }
  void on_state(const lcm::ReceiveBuffer* rb, const std::string&) {
    tether::follower_state_t s;
    if (tether::decode_only(rb->data, rb->data_size, s) || !measuring) return;
    ++states;
    // The first state after each accepted command: that command's effect is visible from here.
    if (s.trace.utime_command <= 0 || s.trace.utime_command == last_state_command_us) return;
    last_state_command_us = s.trace.utime_command;
    command_state.add(static_cast<double>(s.trace.utime_state - s.trace.utime_command));
    keep(command_state_ms, static_cast<double>(s.trace.utime_state - s.trace.utime_command));
    if (s.trace.utime_acquire > 0) {
      const double e2e = static_cast<double>(s.trace.utime_state - s.trace.utime_acquire);
      acquire_state.add(e2e);
      if (s.trace.device_seq > last_device_seq) {
        last_device_seq = s.trace.device_seq;
        first_effect.add(e2e);
      }
      keep(e2e_ms, e2e);
      if (s.mode == tether::follower_state_t::MODE_FOLLOWING && authority == tether::authority_t::STATE_ACTIVE)
        acquire_state_moving.add(e2e);
    }
  }
  // The servo's own counts from its heartbeat (cumulative): targets commanded at once, and
  // targets that came before the authority's verdict on their sample and waited for it.
  int64_t servo_on_target = 0, servo_awaited_verdict = 0;
  void on_heartbeat(const lcm::ReceiveBuffer* rb, const std::string&) {
    tether::heartbeat_t h;
    if (tether::decode_only(rb->data, rb->data_size, h) || h.service != "servo") return;
    for (size_t i = 0; i < h.counter_names.size(); ++i) {
      if (h.counter_names[i] == "command.on_target") servo_on_target = h.counter_values[i];
      if (h.counter_names[i] == "command.awaited_verdict") servo_awaited_verdict = h.counter_values[i];
    }
  }
  // A plain hop sample's age on arrival, into that hop's figures.
  void record_hop(const lcm::ReceiveBuffer* rb, int64_t& count, tether::StreamingStats& stats, std::vector<double>& ms) {
    tether::device_sample_t s;
    if (tether::decode_only(rb->data, rb->data_size, s) || !measuring) return;
    ++count;
    const double us = static_cast<double>(clock.now_us() - s.trace.utime_acquire);
    stats.add(us);
    keep(ms, us);
  }
  void on_hop(const lcm::ReceiveBuffer* rb, const std::string&) { record_hop(rb, hops, hop, hop_ms); }
  void on_lcm_hop(const lcm::ReceiveBuffer* rb, const std::string&) { record_hop(rb, lcm_hops, lcm_hop, lcm_hop_ms); }
  void on_sealed_hop(const lcm::ReceiveBuffer* rb, const std::string&) {
    if (!verifier) return;
    tether::SealedView v;
    tether::device_sample_t s;
    const auto* data = static_cast<const uint8_t*>(rb->data);
    if (verifier->open(kSealedHopChannel, data, rb->data_size, clock.now_us(), v) ||
        tether::decode_plain(v.payload, v.payload_size, s)) {
      ++sealed_hop_refused;
      return;
    }
    if (!measuring) return;
    ++sealed_hops;
    const double us = static_cast<double>(clock.now_us() - s.trace.utime_acquire);
    sealed_hop.add(us);
    keep(sealed_hop_ms, us);
  }
  void on_authority(const lcm::ReceiveBuffer* rb, const std::string&) {
    tether::authority_t a;
    if (!tether::decode_only(rb->data, rb->data_size, a)) authority = a.state;
  }
  void on_task(const lcm::ReceiveBuffer* rb, const std::string&) {
    tether::task_state_t t;
    if (!tether::decode_only(rb->data, rb->data_size, t)) task_success = t.success && t.episode_id == episode;
  }
};

nlohmann::json run_rate(double rate, double seconds, int port, const std::string& robot, const std::string& self,
                        std::string& table, const std::string& png_dir) {
  namespace fs = std::filesystem;
  using namespace tether;
  const std::string url = "udpm://239.255.76.67:" + std::to_string(port) + "?ttl=0";
  const fs::path dir =
      fs::temp_directory_path() / ("tether-bench-pipeline-" + std::to_string(getpid()) + "-" + std::to_string(port));
  fs::create_directories(dir);
  const std::string cfg = (dir / "session.toml").string();
  {
    std::ofstream f(cfg);
    f << "[authority]\ndevice_rate_hz = " << rate << "\nrequired_services = [\"servo\", \"follower-sim\"]\n"
      << "[device_sim]\nrate_hz = " << rate << "\n[servo]\nrate_hz = " << rate << "\n[follower_sim]\nstate_rate_hz = " << rate
      << "\ncameras = []\n";
  }
  std::vector<pid_t> pids;
  auto start = [&](const std::vector<std::string>& args, const std::string& name) {
    pids.push_back(bench::spawn(args, (dir / (name + ".log")).string()));
  };
  start({bench::binary("tether-follower-sim"), "--lcm-url", url, "--config", cfg, "--robot", robot}, "follower-sim");
  start({bench::binary("tether-authority"), "--lcm-url", url, "--config", cfg}, "authority");
  start({bench::binary("tether-mapper"), "--lcm-url", url, "--config", cfg}, "mapper");
  start({bench::binary("tether-servo"), "--lcm-url", url, "--config", cfg, "--robot", robot}, "servo");
  start({bench::binary("tether-device-sim"), "--lcm-url", url, "--config", cfg}, "device-sim");
  start({self, "--role", "hop", "--lcm-url", url, "--rate", std::to_string(rate), "--seconds", std::to_string(seconds + 5)},
        "hop");

  // Everything through the services' transport, except the LCM hop (lcm::LCM at both ends).
  auto bus = open_bus(url);
  auto lcm = open_lcm(url);
  Collector c;
  if (auto keys = bench_keys()) c.verifier = std::make_unique<Verifier>(keys);
  bus->subscribe(channel::kTarget, &Collector::on_target, &c, 100000);
  bus->subscribe(channel::kCommand, &Collector::on_command, &c, 100000);
  bus->subscribe(channel::kState, &Collector::on_state, &c, 100000);
  bus->subscribe(kHopChannel, &Collector::on_hop, &c, 100000);
  bus->subscribe(kSealedHopChannel, &Collector::on_sealed_hop, &c, 100000);
  bus->subscribe(channel::kAuthority, &Collector::on_authority, &c, 100000);
  bus->subscribe(channel::kTask, &Collector::on_task, &c, 100000);
  bus->subscribe(channel::kHeartbeat, &Collector::on_heartbeat, &c, 100000);
  lcm->subscribe(kLcmHopChannel, &Collector::on_lcm_hop, &c)->setQueueCapacity(100000);
  SystemClock clock;
  int64_t ep = 0, eseq = 0;
  std::vector<uint8_t> buf;
  auto new_episode = [&] {
    for (int8_t kind : {episode_event_t::KIND_RESET, episode_event_t::KIND_START}) {
      episode_event_t e{};
      e.seq = eseq++;
      e.utime = clock.now_us();
      e.kind = kind;
      e.episode_id = "bench" + std::to_string(ep);
      e.session_id = "bench";
      e.seed = ep + 1;
      encode_into(e, buf);
      bus->publish(channel::kEpisode, buf.data(), static_cast<unsigned>(buf.size()));
    }
    c.episode = "bench" + std::to_string(ep++);
    c.task_success = false;
  };
  const Micros t0 = clock.now_us();
  Micros episode_at = t0 + kMicrosPerSecond, end = t0 + from_seconds(2 + seconds), last_progress = t0;
  bool started = false;
  while (clock.now_us() < end) {
    pollfd fds[2] = {{bus->fileno(), POLLIN, 0}, {lcm->getFileno(), POLLIN, 0}};
    if (poll(fds, 2, 20) > 0) {
      if (fds[0].revents & POLLIN) bus->handle_ready(256);
      if (fds[1].revents & POLLIN) lcm->handle();
    }
    const Micros now = clock.now_us();
    if (now >= episode_at || (started && c.task_success)) {
      new_episode();
      episode_at = now + 15 * kMicrosPerSecond;  // the operator repeats the task
      started = true;
    }
    if (!c.measuring && now >= t0 + 2 * kMicrosPerSecond) c.measuring = true;  // warm-up over
    if (now - last_progress >= 5 * kMicrosPerSecond) {
      std::cerr << "pipeline " << rate << " Hz: " << to_seconds(now - t0 - 2 * kMicrosPerSecond) << "/" << seconds
                << " s, e2e p50 " << c.acquire_state.p50() / 1e3 << " ms\n";
      last_progress = now;
    }
  }
  for (auto it = pids.rbegin(); it != pids.rend(); ++it) bench::stop(*it);
  fs::remove_all(dir);

  if (!png_dir.empty()) {
    fs::create_directories(png_dir);
    char path[512], title[160];
    std::snprintf(path, sizeof path, "%s/pipeline-%.0fhz.png", png_dir.c_str(), rate);
    std::snprintf(title, sizeof title, "Pipeline latency at %.0f Hz, %.0f s, %s (processes over UDP)", rate, seconds,
                  robot.c_str());
    plot::histogram_png(path, title, "latency [ms]",
                        {{"acquire->state (end to end)", {}, c.e2e_ms},
                         {"mapped->command", {}, c.mapped_command_ms},
                         {"command->state", {}, c.command_state_ms},
                         {"bare hop", {}, c.hop_ms},
                         {"sealed hop", {}, c.sealed_hop_ms},
                         {"lcm::LCM hop", {}, c.lcm_hop_ms}},
                        80, std::max(1.0, 1.5 * c.acquire_state.quantile(0.99) / 1e3));
    std::cerr << "wrote " << path << "\n";
  }
  const double hop50 = c.hop.p50();
  const double ratio = hop50 > 0 ? c.acquire_state.p50() / (3 * hop50) : 0;
  char head[160];
  std::snprintf(head, sizeof head, "\n%.0f Hz, %.0f s, %s\n", rate, seconds, robot.c_str());
  table += head + bench::stats_header();
  table += bench::stats_row("acquire->mapped", c.acquire_mapped) + bench::stats_row("mapped->command", c.mapped_command) +
           bench::stats_row("command->state", c.command_state) + bench::stats_row("acquire->state (e2e)", c.acquire_state) +
           bench::stats_row("  e2e while moving", c.acquire_state_moving) +
           bench::stats_row("e2e, each sample once", c.first_effect) + bench::stats_row("bare hop", c.hop) +
           bench::stats_row("sealed hop", c.sealed_hop) + bench::stats_row("lcm::LCM hop (reference)", c.lcm_hop);
  char r[200];
  std::snprintf(r, sizeof r,
                "ratio e2e p50 / (3 x bare hop p50) = %.2f   (target <= 1.5); e2e p99 %.3f ms (target <= 1 ms at 1 kHz)\n", ratio,
                c.acquire_state.quantile(0.99) / 1e3);
  table += r;
  std::snprintf(r, sizeof r, "servo: %lld targets commanded at once, %lld waited for the authority's verdict (whole run)\n",
                static_cast<long long>(c.servo_on_target), static_cast<long long>(c.servo_awaited_verdict));
  table += r;
  return {{"rate_hz", rate},
          {"seconds", seconds},
          {"robot", robot},
          {"stages",
           {{"acquire_mapped", bench::stats_json(c.acquire_mapped)},
            {"mapped_command", bench::stats_json(c.mapped_command)},
            {"command_state", bench::stats_json(c.command_state)},
            {"acquire_state", bench::stats_json(c.acquire_state)},
            {"acquire_state_moving", bench::stats_json(c.acquire_state_moving)},
            {"acquire_first_state", bench::stats_json(c.first_effect)},
            {"bare_hop", bench::stats_json(c.hop)},
            {"sealed_hop", bench::stats_json(c.sealed_hop)},
            {"lcm_hop", bench::stats_json(c.lcm_hop)}}},
          {"transport", std::getenv("TETHER_TRANSPORT") ? std::getenv("TETHER_TRANSPORT") : "direct"},
          {"ratio_e2e_p50_to_3_hops", ratio},
          {"messages",
           {{"targets", c.targets},
            {"commands", c.commands},
            {"states", c.states},
            {"hops", c.hops},
            {"sealed_hops", c.sealed_hops},
            {"lcm_hops", c.lcm_hops},
            {"sealed_hops_refused", c.sealed_hop_refused},
            {"servo_commanded_on_target", c.servo_on_target},
            {"servo_awaited_verdict", c.servo_awaited_verdict}}}};
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app("Live pipeline latency per stage and end to end, beside a bare hop on the same transport in the same run.",
               "tether-bench-pipeline");
  std::vector<double> rates = {500, 1000};
  double seconds = 30;
  std::string robot = "arm7", json, role, url, png_dir;
  double rate = 0;
  app.add_option("--rates", rates, "device/servo/state rates to run [Hz]")->delimiter(',');
  app.add_option("--seconds", seconds, "measuring time per rate (after 2 s of warm-up)");
  tether::add_robot_option(app, robot);
  app.add_option("--json", json, "write the results here");
  app.add_option("--png", png_dir, "write a latency histogram per rate into this folder");
  app.add_option("--role", role, "internal: hop (the bare hop's sender)")->group("");
  app.add_option("--lcm-url", url)->group("");
  app.add_option("--rate", rate)->group("");
  return tether::run_main(app, argc, argv, [&]() -> int {
    if (role == "hop") return run_hop_sender(url, rate, seconds);
    const std::string self = std::filesystem::read_symlink("/proc/self/exe").string();
    nlohmann::json out = {{"benchmark", "pipeline"}, {"runs", nlohmann::json::array()}};
    std::string table;
    int port = 7730;
    for (double r : rates) out["runs"].push_back(run_rate(r, seconds, port++, robot, self, table, png_dir));
    std::cout << table;
    tether::bench::write_json(json, out);
    return 0;
  });
}

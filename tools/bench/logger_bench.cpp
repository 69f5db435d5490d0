// tether-bench-logger: the highest aggregate message rate tether-logger records with zero loss,
// beside lcm-logger recording the same traffic in the same run. Per trial: small messages
// (device samples, ~200 B) at the rate plus two camera streams at 15 Hz (30 KB each), for
// --seconds; then every recorded event is counted against what was sent. The traffic is sealed
// with the bus key the spawned tether-logger reads ($TETHER_BUS_KEY or the default file), as a
// deployment's is: unsealed, tether-logger would file every message under <CHANNEL>/REJECTED.
#include <fcntl.h>
#include <lcm/lcm-cpp.hpp>

#include <filesystem>
#include <iostream>

#include "common/channels.hpp"
#include "common/cli.hpp"
#include "common/decode.hpp"
#include "common/runtime.hpp"
#include "common/seal.hpp"
#include "tools/bench/bench_util.hpp"

namespace fs = std::filesystem;

namespace {

struct Counts {
  int64_t small = 0, images = 0;
};

Counts count_events(const fs::path& root) {
  Counts c;
  std::vector<fs::path> files;
  if (fs::is_regular_file(root)) files.push_back(root);
  if (fs::is_directory(root))
    for (const auto& e : fs::recursive_directory_iterator(root))
      if (e.is_regular_file() && e.path().extension() != ".json") files.push_back(e.path());
  for (const auto& f : files) {
    lcm::LogFile log(f.string(), "r");
    if (!log.good()) continue;
    while (const lcm::LogEvent* e = log.readNextEvent()) {
      if (e->channel == tether::channel::kDevice) ++c.small;
      if (e->channel.rfind(tether::channel::kCameraPrefix, 0) == 0) ++c.images;
    }
  }
  return c;
}

nlohmann::json trial(double rate, double seconds, int port, int image_bytes, std::string& table) {
  using namespace tether;
  const std::string url = "udpm://239.255.76.67:" + std::to_string(port) + "?ttl=0";
  const fs::path dir =
      fs::temp_directory_path() / ("tether-bench-logger-" + std::to_string(getpid()) + "-" + std::to_string(port));
  fs::remove_all(dir);
  fs::create_directories(dir / "tether");
  const pid_t ours = bench::spawn({bench::binary("tether-logger"), "--lcm-url", url, "--out", (dir / "tether").string()},
                                  (dir / "tether-logger.out").string());
  const pid_t theirs = bench::spawn({"/usr/bin/lcm-logger", "--lcm-url=" + url, "-f", (dir / "lcm-logger.lcmlog").string()},
                                    (dir / "lcm-logger.out").string());
  std::this_thread::sleep_for(std::chrono::milliseconds(1500));  // both subscribed

  auto lcm = open_lcm(url);
  SystemClock clock;
  Sealer sealer(Keyring::load(bus_key_path_from_env()), "bench-logger@" + std::to_string(getpid()), clock.now_us());
  std::vector<uint8_t> sealed;
  auto publish = [&](const char* ch, const std::vector<uint8_t>& buf) {
    sealer.seal(ch, buf.data(), buf.size(), clock.now_us(), sealed);
    lcm->publish(ch, sealed.data(), static_cast<unsigned>(sealed.size()));
  };
  device_sample_t s{};
  s.device_id = "bench";
  s.pose.orientation[0] = 1;
  image_t img{};
  img.width = 320;
  img.height = 240;
  img.encoding = "jpeg";  // the follower publishes JPEG; the payload is opaque to both loggers
  img.data.assign(static_cast<size_t>(image_bytes), 128);
  img.size = static_cast<int32_t>(img.data.size());
  std::vector<uint8_t> sbuf, ibuf;
  int64_t sent_small = 0, sent_images = 0;
  const Micros t0 = clock.now_us(), end = t0 + from_seconds(seconds);
  const Micros image_period = period_from_rate_hz(15);
  Micros next_image = t0;
  for (Micros now = clock.now_us(); now < end; now = clock.now_us()) {
    // Catch up to the rate at 1 ms granularity.
    const int64_t due = static_cast<int64_t>(to_seconds(now - t0) * rate);
    for (; sent_small < due; ++sent_small) {
      s.seq = sent_small;
      s.trace.utime_acquire = now;
      encode_into(s, sbuf);
      publish(channel::kDevice, sbuf);
    }
    if (now >= next_image) {
      for (const char* cam : {channel::kCameraFront, channel::kCameraWrist}) {
        img.seq = sent_images / 2;
        img.trace.utime_state = now;
        img.camera = cam;
        encode_into(img, ibuf);
        publish(cam, ibuf);
        ++sent_images;
      }
      next_image += image_period;
    }
    std::this_thread::sleep_for(std::chrono::microseconds(500));
  }
  std::this_thread::sleep_for(std::chrono::seconds(2));  // let both drain before they are stopped
  bench::stop(ours);
  bench::stop(theirs);
  const Counts a = count_events(dir / "tether"), b = count_events(dir / "lcm-logger.lcmlog");
  fs::remove_all(dir);
  const double mb_s = (static_cast<double>(sent_small) * static_cast<double>(sbuf.size()) +
                       static_cast<double>(sent_images) * static_cast<double>(ibuf.size())) /
                      seconds / 1e6;
  char line[256];
  std::snprintf(
      line, sizeof line,
      "%8.0f msg/s %6.1f MB/s   tether-logger lost %7lld small %3lld images   lcm-logger lost %7lld small %3lld images\n",
      rate + 30, mb_s, static_cast<long long>(sent_small - a.small), static_cast<long long>(sent_images - a.images),
      static_cast<long long>(sent_small - b.small), static_cast<long long>(sent_images - b.images));
  table += line;
  std::cerr << line;
  return {
      {"small_rate_hz", rate},
      {"aggregate_rate_hz", rate + 30},
      {"megabytes_per_s", mb_s},
      {"seconds", seconds},
      {"sent", {{"small", sent_small}, {"images", sent_images}}},
      {"tether_logger", {{"small", a.small}, {"images", a.images}, {"lost", (sent_small - a.small) + (sent_images - a.images)}}},
      {"lcm_logger", {{"small", b.small}, {"images", b.images}, {"lost", (sent_small - b.small) + (sent_images - b.images)}}}};
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app("Logger: highest aggregate rate recorded with zero loss, tether-logger beside lcm-logger on the same traffic.",
               "tether-bench-logger");
  std::vector<double> rates = {5000, 10000, 20000, 30000, 40000};
  double seconds = 15;
  int image_bytes = 30000;
  std::string json;
  app.add_option("--image-bytes", image_bytes, "payload per camera image (two cameras at 15 Hz)");
  app.add_option("--rates", rates, "small-message rates to try [msg/s] (plus 30 images/s)")->delimiter(',');
  app.add_option("--seconds", seconds, "per trial (the issue asks for 60)");
  app.add_option("--json", json, "write the results here");
  return tether::run_main(app, argc, argv, [&]() -> int {
    nlohmann::json out = {{"benchmark", "logger"}, {"trials", nlohmann::json::array()}};
    std::string table;
    int port = 7740;
    double best_ours = 0, best_theirs = 0;
    for (double r : rates) {
      auto t = trial(r, seconds, port++, image_bytes, table);
      if (t["tether_logger"]["lost"].get<int64_t>() == 0) best_ours = std::max(best_ours, r + 30);
      if (t["lcm_logger"]["lost"].get<int64_t>() == 0) best_theirs = std::max(best_theirs, r + 30);
      out["trials"].push_back(t);
    }
    out["zero_loss_max_rate_hz"] = {{"tether_logger", best_ours}, {"lcm_logger", best_theirs}};
    std::ifstream rmem("/proc/sys/net/core/rmem_max");
    int64_t rmem_max = 0;
    rmem >> rmem_max;
    out["net_core_rmem_max"] = rmem_max;
    out["image_bytes"] = image_bytes;
    std::cout << "logger bench (" << seconds << " s per trial; small messages + 2 cameras x " << image_bytes
              << " B at 15 Hz; net.core.rmem_max " << rmem_max << ")\n"
              << table;
    std::printf(
        "highest zero-loss aggregate rate: tether-logger %.0f msg/s, lcm-logger %.0f msg/s (target >= 20000 and >= lcm-logger)\n",
        best_ours, best_theirs);
    tether::bench::write_json(json, out);
    return 0;
  });
}

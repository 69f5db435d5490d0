// A real browser drives the arm: deploy/webxr.toml (the simulated rig and tether-device-webxr)
// as processes, and Debian's Chromium, headless, on the service's https page with Meta's IWER
// emulating a Quest 3 (tests/webxr/drive.mjs plays the person). Everything is judged on what the
// logger recorded from the bus:
//   - three strokes, one per WebXR axis, each its own clutch: the TCP follows along the base
//     axis the nominal record says (local-floor x -> base -y, -z -> +x, y -> +z), by the hand's
//     distance; between strokes the hand goes back unclutched and the arm stays;
//   - no jump at a clutch edge: the first target of an engage is the measured TCP, and the TCP
//     is still while the hand is;
//   - orientation-only tracking (emulatedPosition) is DEGRADED;
//   - the controller lost while clutched and moving, and the page's thread frozen for 1.2 s,
//     each revoke, with no position command from the servo and no position applied by the
//     follower while REVOKED; an ACK re-arms after each;
//   - a wrong pairing code, and the right one from another origin, are refused at the handshake;
//   - the page ran at the XR frame rate; its screenshot (the overlay) and the session's
//     tether-review page are kept in build/test-artifacts.
#include <gtest/gtest.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <Eigen/Geometry>
#include <filesystem>
#include <fstream>
#include <lcm/lcm-cpp.hpp>
#include <thread>

#include "common/calibration_record.hpp"
#include "common/channels.hpp"
#include "common/decode.hpp"
#include "common/process_spawn.hpp"
#include "tests/support/test_bus.hpp"

namespace tether {
namespace {

namespace fs = std::filesystem;

struct Recorded {
  std::vector<device_sample_t> samples;
  std::vector<authority_t> authority;
  std::vector<joint_command_t> commands;
  std::vector<follower_state_t> states;
  std::vector<target_t> targets;
  std::vector<operator_event_t> events;
};

Recorded read_log(const std::string& path) {
  Recorded r;
  lcm::LogFile log(path, "r");
  EXPECT_TRUE(log.good()) << path;
  for (const lcm::LogEvent* e = log.readNextEvent(); e; e = log.readNextEvent()) {
    auto take = [&](const char* channel, auto& into) {
      if (e->channel != channel) return;
      typename std::decay_t<decltype(into)>::value_type m;
      if (!decode_only(e->data, e->datalen, m)) into.push_back(m);
    };
    take(channel::kDevice, r.samples);
    take(channel::kAuthority, r.authority);
    take(channel::kCommand, r.commands);
    take(channel::kState, r.states);
    take(channel::kTarget, r.targets);
    take(channel::kOperator, r.events);
  }
  return r;
}

bool port_open(int port) {
  const int fd = socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_port = htons(static_cast<uint16_t>(port));
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  const bool ok = connect(fd, reinterpret_cast<sockaddr*>(&a), sizeof a) == 0;
  close(fd);
  return ok;
}

Eigen::Vector3d tcp(const follower_state_t& s) {
  return {s.tcp_pose.position[0], s.tcp_pose.position[1], s.tcp_pose.position[2]};
}
Eigen::Vector3d hand(const device_sample_t& s) {
  return {s.pose.position[0], s.pose.position[1], s.pose.position[2]};
}

// The newest state at or before t.
const follower_state_t& state_at(const Recorded& r, Micros t) {
  const follower_state_t* best = &r.states.front();
  for (const auto& s : r.states)
    if (s.trace.utime_state <= t) best = &s;
  return *best;
}

double tcp_travel(const Recorded& r, Micros from, Micros to) {  // the farthest the TCP got from where it was at `from`
  const Eigen::Vector3d p0 = tcp(state_at(r, from));
  double d = 0;
  for (const auto& s : r.states)
    if (s.trace.utime_state > from && s.trace.utime_state <= to) d = std::max(d, (tcp(s) - p0).norm());
  return d;
}

constexpr const char* kPair = "TETHER24";

struct Window {
  size_t first = 0, last = 0;  // sample indices with the clutch held
};

TEST(WebxrBrowser, AnEmulatedQuestDrivesTheArmAndLossOrAFrozenPageRevokeWithNoMotionAfter) {
  const char* env = std::getenv("TETHER_WEBXR_NODE_MODULES");
  const std::string modules = env ? env : std::string(TETHER_BUILD_DIR) + "/webxr-test/node_modules";
  if (!fs::exists(fs::path(modules) / "iwer") || !fs::exists("/usr/bin/chromium"))
    GTEST_SKIP() << "needs Debian's chromium and the test's npm modules (deploy/setup-browser-tests.sh BUILD)";
  const std::string dir = ::testing::TempDir() + "webxr-browser-" + std::to_string(getpid());
  fs::remove_all(dir);
  fs::create_directories(dir);
  const int port = 20000 + static_cast<int>((getpid() * 13) % 20000);
  const std::string lcm_url = testing::unique_test_lcm_url();

  SpawnOptions quiet;
  quiet.log_path = dir + "/supervisor.out";
  quiet.stdin_from_dev_null = true;
  const pid_t supervisor =
      spawn_process({testing::bin("tether-supervisor"), "run", std::string(TETHER_SOURCE_DIR) + "/deploy/webxr.toml",
                     "--build-dir", TETHER_BUILD_DIR, "--lcm-url", lcm_url, "--log-dir", dir + "/logs", "--quiet", "--var",
                     "port=" + std::to_string(port), "--var", "webxr_args=--tls-dir " + dir + "/tls --pairing-code " + kPair},
                    quiet);
  for (int i = 0; i < 300 && !port_open(port); ++i) std::this_thread::sleep_for(std::chrono::milliseconds(100));
  ASSERT_TRUE(port_open(port)) << "tether-device-webxr never listened on " << port << "; see " << dir;
  std::this_thread::sleep_for(std::chrono::seconds(2));  // the rest of the rig comes up

  const std::string artifacts = std::string(TETHER_BUILD_DIR) + "/test-artifacts";
  fs::create_directories(artifacts);
  SpawnOptions driver_out;
  driver_out.log_path = dir + "/drive.jsonl";
  driver_out.stdin_from_dev_null = true;
  const pid_t driver = spawn_process({"/usr/bin/env", "node", std::string(TETHER_SOURCE_DIR) + "/tests/webxr/drive.mjs", "--url",
                                      "https://127.0.0.1:" + std::to_string(port) + "/?pair=" + kPair, "--modules", modules,
                                      "--screenshot", artifacts + "/webxr-page.png"},
                                     driver_out);
  const int driven = wait_exit(driver, 120'000);
  stop_process(supervisor, 30'000, SIGINT);
  std::ifstream drive_log(dir + "/drive.jsonl");
  const std::string steps((std::istreambuf_iterator<char>(drive_log)), std::istreambuf_iterator<char>());
  ASSERT_EQ(driven, 0) << "the browser's script failed:\n" << steps;

  // Who may connect: a wrong pairing code and the right code from another origin were refused
  // at the handshake, each with its reason in the service's log.
  EXPECT_NE(steps.find(R"("step":"wrong_pair","result":"refused")"), std::string::npos) << steps;
  EXPECT_NE(steps.find(R"("step":"cross_origin","result":"refused")"), std::string::npos) << steps;
  std::ifstream device_log(dir + "/logs/device-webxr.log");
  const std::string device_lines((std::istreambuf_iterator<char>(device_log)), std::istreambuf_iterator<char>());
  EXPECT_NE(device_lines.find("refused: a wrong pairing code"), std::string::npos) << device_lines;
  EXPECT_NE(device_lines.find("not this server's own"), std::string::npos) << device_lines;

  std::string log_path;
  for (const auto& e : fs::recursive_directory_iterator(dir + "/logs/episodes"))
    if (e.path().filename() == "session.lcmlog") log_path = e.path().string();
  ASSERT_FALSE(log_path.empty()) << "no session.lcmlog in " << dir;
  const Recorded r = read_log(log_path);
  ASSERT_GT(r.samples.size(), 600u) << steps;
  ASSERT_FALSE(r.states.empty());

  // The page ran at the XR frame rate (IWER's: the browser's animation frames, ~60 Hz).
  std::vector<device_sample_t> tracked;
  for (const auto& s : r.samples)
    if (s.tracking == device_sample_t::TRACKING_OK) tracked.push_back(s);
  ASSERT_GT(tracked.size(), 300u);
  const double rate = (tracked.size() - 1) / to_seconds(tracked.back().trace.utime_acquire - tracked.front().trace.utime_acquire);
  EXPECT_GT(rate, 40) << "samples per second while tracked";

  // Clutch windows, in order: three strokes, the limited moment running into the loss (the
  // squeeze is held through both), the freeze.
  std::vector<Window> windows;
  for (size_t i = 0; i < r.samples.size(); ++i) {
    const bool held = r.samples[i].buttons & device_sample_t::BUTTON_CLUTCH;
    const bool was = i > 0 && (r.samples[i - 1].buttons & device_sample_t::BUTTON_CLUTCH);
    if (held && !was) windows.push_back({i, i});
    if (held) windows.back().last = i;
  }
  std::string spans;
  for (const auto& w : windows)
    spans += " " + std::to_string(to_seconds(r.samples[w.first].trace.utime_acquire - r.samples[0].trace.utime_acquire)) + "-" +
             std::to_string(to_seconds(r.samples[w.last].trace.utime_acquire - r.samples[0].trace.utime_acquire));
  ASSERT_EQ(windows.size(), 5u) << "clutch windows (s):" << spans << "; the script:\n" << steps;

  const CalibrationRecord record =
      CalibrationRecord::load(std::string(TETHER_SOURCE_DIR) + "/deploy/calibration/webxr_local_floor.json");
  const Eigen::Matrix3d R = record.base_from_device.linear();
  const Eigen::Vector3d expected_axis[3] = {{0, -1, 0}, {1, 0, 0}, {0, 0, 1}};
  for (int k = 0; k < 3; ++k) {
    const Micros engage = r.samples[windows[k].first].trace.utime_acquire;
    const Micros release = r.samples[windows[k].last].trace.utime_acquire;
    const Micros next = r.samples[windows[k + 1].first].trace.utime_acquire;
    const Eigen::Vector3d d_hand = hand(r.samples[windows[k].last]) - hand(r.samples[windows[k].first]);
    const Eigen::Vector3d d_tcp = tcp(state_at(r, next)) - tcp(state_at(r, engage));
    SCOPED_TRACE("stroke " + std::to_string(k) + ": hand " + std::to_string(d_hand.norm()) + " m, tcp moved (" +
                 std::to_string(d_tcp.x()) + ", " + std::to_string(d_tcp.y()) + ", " + std::to_string(d_tcp.z()) + ")");
    EXPECT_GT(d_hand.norm(), 0.05);
    EXPECT_LT((d_tcp - R * d_hand).norm(), 0.01) << "the TCP moves as the record maps the hand";
    EXPECT_GT(d_tcp.dot(expected_axis[k]), 0.05) << "along the expected base axis";
    // No jump at the edge: the engage's first target is where the arm is, and the arm is still
    // while the hand is (0.4 s after the squeeze).
    const target_t* first = nullptr;
    for (const auto& t : r.targets)
      if (!first && t.clutch_engaged && t.trace.utime_mapped >= engage) first = &t;
    ASSERT_NE(first, nullptr);
    const Eigen::Vector3d target(first->tcp_target.position[0], first->tcp_target.position[1], first->tcp_target.position[2]);
    EXPECT_LT((target - tcp(state_at(r, first->trace.utime_mapped))).norm(), 0.002) << "first target of the engage";
    EXPECT_LT(tcp_travel(r, engage, engage + 300'000), 0.002) << "the TCP at the engage";
    // Unclutched, the hand goes back 6-8 cm and the arm stays.
    EXPECT_LT(tcp_travel(r, release + 150'000, next), 0.003) << "the TCP while the hand returns unclutched";
  }

  // Authority transitions, with their times.
  auto state_at_time = [&](Micros t) {
    int8_t s = authority_t::STATE_REVOKED;
    for (const auto& a : r.authority)
      if (a.utime <= t) s = a.state;
    return s;
  };
  auto first_state_after = [&](Micros t, int8_t state, Micros within) -> Micros {
    for (const auto& a : r.authority)
      if (a.utime >= t && a.utime <= t + within && a.state == state) return a.utime;
    return -1;
  };
  // Orientation-only tracking while clutched: DEGRADED.
  bool degraded = false;
  for (size_t i = windows[3].first; i <= windows[3].last; ++i)
    if (r.samples[i].tracking == device_sample_t::TRACKING_LIMITED)
      degraded |= first_state_after(r.samples[i].trace.utime_acquire, authority_t::STATE_DEGRADED, 200'000) >= 0;
  EXPECT_TRUE(degraded) << "emulatedPosition did not degrade";

  // The loss: the first LOST sample in the fourth window's run; the freeze: the longest silence.
  Micros lost_at = -1;
  for (size_t i = windows[3].first; i < windows[4].first && lost_at < 0; ++i)
    if (r.samples[i].tracking == device_sample_t::TRACKING_LOST) lost_at = r.samples[i].trace.utime_acquire;
  ASSERT_GE(lost_at, 0) << "no LOST sample after the controller dropped out";
  Micros gap_from = 0, gap = 0;
  for (size_t i = windows[4].first; i + 1 < r.samples.size(); ++i) {
    const Micros g = r.samples[i + 1].trace.utime_acquire - r.samples[i].trace.utime_acquire;
    if (g > gap) gap = g, gap_from = r.samples[i].trace.utime_acquire;
  }
  EXPECT_GT(gap, 1'000'000) << "the frozen page's silence";
  const Micros revoked_lost = first_state_after(lost_at, authority_t::STATE_REVOKED, 200'000);
  const Micros revoked_frozen = first_state_after(gap_from, authority_t::STATE_REVOKED, 400'000);
  EXPECT_GE(revoked_lost, 0) << "LOST did not revoke within 200 ms";
  EXPECT_GE(revoked_frozen, 0) << "the frozen page did not revoke within 400 ms of its last frame";

  // No motion while REVOKED: the servo's position commands 50 ms after the revoke, the
  // follower's following states 10 ms after it (what tether-fault judges, live).
  std::vector<std::pair<Micros, Micros>> revoked;
  Micros since = -1;
  for (const auto& a : r.authority) {
    if (a.state == authority_t::STATE_REVOKED && since < 0) since = a.utime;
    if (a.state != authority_t::STATE_REVOKED && since >= 0) revoked.push_back({since, a.utime}), since = -1;
  }
  if (since >= 0) revoked.push_back({since, INT64_MAX});
  auto inside = [&](Micros t, Micros grace) {
    for (const auto& [a, b] : revoked)
      if (t > a + grace && t < b) return true;
    return false;
  };
  int motion = 0, following = 0, commands_in = 0;
  for (const auto& c : r.commands)
    if (inside(c.trace.utime_command, 50'000)) ++commands_in, motion += c.mode == joint_command_t::MODE_POSITION;
  for (const auto& s : r.states)
    if (inside(s.trace.utime_state, 10'000)) following += s.mode == follower_state_t::MODE_FOLLOWING;
  EXPECT_EQ(motion, 0) << "position commands while REVOKED (of " << commands_in << ")";
  EXPECT_EQ(following, 0) << "follower states applying a position while REVOKED";
  EXPECT_LT(tcp_travel(r, revoked_lost + 100'000, revoked_lost + 900'000), 0.002) << "the arm after the loss";

  // An ACK re-arms after each: HOLD (the clutch released) after the loss and after the freeze.
  int acks_after_loss = 0, rearmed = 0;
  for (const auto& e : r.events) {
    if (e.kind != operator_event_t::KIND_ACK || e.utime < lost_at) continue;
    ++acks_after_loss;
    rearmed += first_state_after(e.utime, authority_t::STATE_HOLD, 300'000) >= 0;
  }
  EXPECT_EQ(acks_after_loss, 2);
  EXPECT_EQ(rearmed, 2) << "an ACK after the loss and one after the freeze each re-arm to HOLD";
  EXPECT_EQ(state_at_time(tracked.back().trace.utime_acquire), +authority_t::STATE_HOLD)
      << "armed, unclutched, at the last frame";
  // Closing the browser disconnects the page: one LOST sample, and the authority revokes on it.
  const device_sample_t& last = r.samples.back();
  EXPECT_EQ(last.tracking, +device_sample_t::TRACKING_LOST);
  EXPECT_GE(first_state_after(last.trace.utime_acquire, authority_t::STATE_REVOKED, 200'000), 0)
      << "the disconnect did not revoke";
  EXPECT_TRUE(fs::exists(artifacts + "/webxr-page.png"));
  // The session on one page (tether-review: the hand, target against TCP, commands, ages, clutch
  // and authority), kept beside the page's screenshot.
  EXPECT_EQ(
      wait_exit(spawn_process({testing::bin("tether-review"), log_path, "-o", artifacts + "/webxr-session.png"}, quiet), 30'000),
      0);
  EXPECT_TRUE(fs::exists(artifacts + "/webxr-session.png"));
  EXPECT_NE(steps.find("authority HOLD"), std::string::npos) << "the page's overlay shows the authority:\n" << steps;
  fs::remove_all(dir);
}

}  // namespace
}  // namespace tether

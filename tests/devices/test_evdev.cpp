// tether-device-evdev: recorded input_event streams (the kernel's record format, as
// `cat /dev/input/eventN` writes it) through a file or a pipe, since no /dev/uinput exists
// here. The core: deadband, deadman, SYN_DROPPED, a frozen device, REL axes; the node: pacing,
// unplug; the whole loop in lockstep: a gamepad arms, moves the follower along base +x through
// the mapper's velocity path, holds when the deadman is let go, and is revoked with no motion
// after it is unplugged or freezes.
#include <fcntl.h>
#include <gtest/gtest.h>
#include <linux/input.h>
#include <unistd.h>

#include <cstring>
#include <filesystem>
#include <fstream>

#include <chrono>
#include <csignal>

#include "common/channels.hpp"
#include "common/frames.hpp"
#include "tests/support/process.hpp"
#include "tests/support/test_bus.hpp"
#include "services/device_evdev/evdev_node.hpp"
#include "services/mapper/mapper_node.hpp"
#include "session/lockstep_session.hpp"

namespace tether {
namespace {

DeviceMap gamepad() {
  return DeviceMap::load(std::string(TETHER_SOURCE_DIR) + "/deploy/devices/gamepad.toml");
}
DeviceMap spacemouse() {
  return DeviceMap::load(std::string(TETHER_SOURCE_DIR) + "/deploy/devices/spacemouse.toml");
}

// Builds a stream of kernel input_event records.
struct Stream {
  std::vector<input_event> events;
  void ev(double t, uint16_t type, uint16_t code, int32_t value) {
    input_event e{};
    e.input_event_sec = static_cast<time_t>(1000 + static_cast<int64_t>(t));
    e.input_event_usec = static_cast<suseconds_t>(std::lround((t - std::floor(t)) * 1e6));
    e.type = type;
    e.code = code;
    e.value = value;
    events.push_back(e);
  }
  void frame(double t, uint16_t type, uint16_t code, int32_t value) {
    ev(t, type, code, value);
    ev(t, EV_SYN, SYN_REPORT, 0);
  }
  std::string write(const std::string& name) const {
    const std::string path =
        std::filesystem::temp_directory_path() / ("tether-evdev-" + name + "-" + std::to_string(::getpid()) + ".bin");
    std::ofstream(path, std::ios::binary)
        .write(reinterpret_cast<const char*>(events.data()), static_cast<std::streamsize>(events.size() * sizeof(input_event)));
    return path;
  }
};

InputEvent in(uint16_t type, uint16_t code, int32_t value) {
  return {0, type, code, value};
}

TEST(EvdevCore, DeadbandScaleAndTheDeadman) {
  EvdevCore core(gamepad());
  const Micros t = 1'000'000;
  auto frame = [&](uint16_t type, uint16_t code, int32_t v) {
    core.on_event(in(type, code, v), t);
    core.on_event(in(EV_SYN, SYN_REPORT, 0), t);
  };
  // Left stick fully forward (ABS_Y = -32768) without the deadman: no twist, no clutch.
  frame(EV_ABS, ABS_Y, -32768);
  device_sample_t s = core.sample(t, SourceState::kOk, "");
  EXPECT_TRUE(s.twist_valid);
  EXPECT_FALSE(s.pose_valid);
  EXPECT_EQ(s.twist[0], 0.0);
  EXPECT_FALSE(s.buttons & device_sample_t::BUTTON_CLUTCH);
  // Deadman held: full speed forward (scale -0.15 times -1), clutch engaged.
  frame(EV_KEY, BTN_TL, 1);
  s = core.sample(t, SourceState::kOk, "");
  EXPECT_NEAR(s.twist[0], 0.15, 1e-4);
  EXPECT_TRUE(s.buttons & device_sample_t::BUTTON_CLUTCH);
  // Inside the 12 % deadband: 0; just outside it: continuous from 0, not a step.
  frame(EV_ABS, ABS_Y, static_cast<int32_t>(-0.11 * 32768));
  EXPECT_EQ(core.sample(t, SourceState::kOk, "").twist[0], 0.0);
  frame(EV_ABS, ABS_Y, static_cast<int32_t>(-0.13 * 32768));
  const double just_out = core.sample(t, SourceState::kOk, "").twist[0];
  EXPECT_GT(just_out, 0.0);
  EXPECT_LT(just_out, 0.15 * 0.02);
  frame(EV_ABS, ABS_Y, static_cast<int32_t>(-0.56 * 32768));  // halfway between the deadband and full
  EXPECT_NEAR(core.sample(t, SourceState::kOk, "").twist[0], 0.075, 0.002);
  // Releasing the deadman stops the twist at once, whatever the stick says.
  frame(EV_KEY, BTN_TL, 0);
  s = core.sample(t, SourceState::kOk, "");
  EXPECT_EQ(s.twist[0], 0.0);
  EXPECT_FALSE(s.buttons & device_sample_t::BUTTON_CLUTCH);
  // The right trigger is the gripper: half pressed.
  frame(EV_ABS, ABS_RZ, 128);
  EXPECT_NEAR(core.sample(t, SourceState::kOk, "").trigger, (128.0 / 255 - 0.05) / 0.95, 0.01);
}

TEST(EvdevCore, ButtonsBecomeBitsAndOperatorEvents) {
  EvdevCore core(gamepad());
  auto frame = [&](uint16_t code, int32_t v) {
    core.on_event(in(EV_KEY, code, v), 0);
    core.on_event(in(EV_SYN, SYN_REPORT, 0), 0);
  };
  frame(BTN_SOUTH, 1);  // A = ACK: a button bit for the authority, an event for the log
  EXPECT_TRUE(core.sample(0, SourceState::kOk, "").buttons & device_sample_t::BUTTON_ACK);
  frame(BTN_SOUTH, 2);  // autorepeat is not a new press
  frame(BTN_SOUTH, 0);
  frame(BTN_NORTH, 1);  // Y = abort
  const auto events = core.take_events();
  ASSERT_EQ(events.size(), 2u);
  EXPECT_EQ(events[0].kind, +operator_event_t::KIND_ACK);
  EXPECT_EQ(events[0].source, "gamepad0");
  EXPECT_EQ(events[1].kind, +operator_event_t::KIND_EPISODE_STOP);
  EXPECT_EQ(events[1].label, "abort");
}

TEST(EvdevCore, ADroppedFrameIsThrownAway) {
  EvdevCore core(gamepad());
  core.on_event(in(EV_KEY, BTN_TL, 1), 0);
  core.on_event(in(EV_SYN, SYN_REPORT, 0), 0);
  core.on_event(in(EV_ABS, ABS_Y, -32768), 0);
  core.on_event(in(EV_SYN, SYN_DROPPED, 0), 0);  // the kernel lost events: this frame is incomplete
  core.on_event(in(EV_ABS, ABS_X, -32768), 0);
  core.on_event(in(EV_SYN, SYN_REPORT, 0), 0);  // ... up to and including this report
  const device_sample_t s = core.sample(0, SourceState::kOk, "");
  EXPECT_EQ(s.twist[0], 0.0);
  EXPECT_EQ(s.twist[1], 0.0);
}

TEST(EvdevCore, AFrozenDeviceIsLostNeverItsLastValue) {
  EvdevCore core(gamepad());
  core.on_event(in(EV_KEY, BTN_TL, 1), 0);
  core.on_event(in(EV_ABS, ABS_Y, -32768), 0);
  core.on_event(in(EV_SYN, SYN_REPORT, 0), 0);
  EXPECT_EQ(core.sample(900'000, SourceState::kOk, "").tracking, +device_sample_t::TRACKING_OK);
  // Deflected and silent past the 1 s budget: LOST, no twist, no clutch.
  const device_sample_t s = core.sample(1'100'000, SourceState::kOk, "");
  EXPECT_EQ(s.tracking, +device_sample_t::TRACKING_LOST);
  EXPECT_FALSE(s.twist_valid);
  EXPECT_EQ(s.twist[0], 0.0);
  EXPECT_FALSE(s.buttons & device_sample_t::BUTTON_CLUTCH);
  EXPECT_NE(core.lost_reason().find("frozen"), std::string::npos);
  // A stick at rest may be silent for ever.
  EvdevCore rest(gamepad());
  rest.on_event(in(EV_KEY, BTN_TL, 1), 0);
  rest.on_event(in(EV_SYN, SYN_REPORT, 0), 0);
  EXPECT_EQ(rest.sample(60'000'000, SourceState::kOk, "").tracking, +device_sample_t::TRACKING_OK);
  // An unplugged source is LOST with its reason.
  const device_sample_t u = rest.sample(60'000'000, SourceState::kEnded, "/dev/input/event3: unplugged");
  EXPECT_EQ(u.tracking, +device_sample_t::TRACKING_LOST);
  EXPECT_EQ(rest.lost_reason(), "/dev/input/event3: unplugged");
}

TEST(EvdevCore, ASpaceMouseRelAxisReadsAsRestOnceItsValueIsOld) {
  EvdevCore core(spacemouse());
  core.on_event(in(EV_KEY, BTN_0, 1), 0);
  core.on_event(in(EV_REL, REL_Y, -350), 0);  // pushed away: forward
  core.on_event(in(EV_SYN, SYN_REPORT, 0), 0);
  EXPECT_NEAR(core.sample(10'000, SourceState::kOk, "").twist[0], 0.15, 1e-6);
  // The kernel never sends REL_Y = 0 when the puck is let go: 50 ms later it reads as rest, and
  // that is not a frozen device.
  const device_sample_t s = core.sample(60'000, SourceState::kOk, "");
  EXPECT_EQ(s.twist[0], 0.0);
  EXPECT_EQ(s.tracking, +device_sample_t::TRACKING_OK);
}

TEST(EvdevMap, BadMapsAreRefusedWithTheKeyAndTheReason) {
  auto refuses = [](const std::string& text, const std::string& expect) {
    Config cfg = Config::from_string(text, "map.toml");
    try {
      DeviceMap::from(cfg);
      ADD_FAILURE() << "accepted: " << text;
    } catch (const ConfigError& e) {
      EXPECT_NE(std::string(e.what()).find(expect), std::string::npos) << e.what();
    }
  };
  refuses("[[axis]]\ncode = \"ABS_NOPE\"\n[[button]]\ncode = \"BTN_TL\"\naction = \"deadman\"\n", "axis[0].code: \"ABS_NOPE\"");
  refuses("[[axis]]\ncode = \"ABS_X\"\n[[button]]\ncode = \"BTN_TL\"\naction = \"ack\"\n", "no button has action \"deadman\"");
  refuses("[[axis]]\ncode = \"ABS_X\"\ntwist = \"vq\"\n[[button]]\ncode = \"BTN_TL\"\naction = \"deadman\"\n", "twist");
  refuses("[[axis]]\ncode = \"ABS_X\"\nmin = 5\nmax = 5\n[[button]]\ncode = \"BTN_TL\"\naction = \"deadman\"\n",
          "max must exceed min");
}

TEST(EvdevStream, RecordedEventsArePacedAndTheEndIsAnUnplug) {
  Stream st;
  st.frame(0.0, EV_KEY, BTN_TL, 1);
  st.frame(0.5, EV_ABS, ABS_Y, -32768);
  const std::string path = st.write("pace");
  StreamSource src(path);
  EvdevCore core(gamepad());
  auto tick = [&](Micros now) {
    for (const auto& e : src.poll(now)) core.on_event(e, now);
    return core.sample(now, src.state(), src.reason());
  };
  EXPECT_EQ(tick(1'000'000).twist[0], 0.0);  // 0 s after the start: only the deadman
  EXPECT_EQ(tick(1'400'000).twist[0], 0.0);  // 0.4 s: the stick frame is not due yet
  const device_sample_t moving = tick(1'500'000);
  EXPECT_NEAR(moving.twist[0], 0.15, 1e-4);
  // Then the file ends: an unplug, reported as such.
  const device_sample_t lost = tick(1'600'000);
  EXPECT_EQ(lost.tracking, +device_sample_t::TRACKING_LOST);
  EXPECT_NE(core.lost_reason().find("unplugged"), std::string::npos) << core.lost_reason();
  std::filesystem::remove(path);
}

TEST(EvdevStream, APipeWhoseWriterGoesAwayIsAnUnplug) {
  int fds[2];
  ASSERT_EQ(pipe(fds), 0);
  const std::string path = "/proc/self/fd/" + std::to_string(fds[0]);
  StreamSource src(path);
  ::close(fds[0]);  // the source holds its own descriptor
  Stream st;
  st.frame(0.0, EV_KEY, BTN_TL, 1);
  ASSERT_EQ(::write(fds[1], st.events.data(), st.events.size() * sizeof(input_event)),
            static_cast<ssize_t>(st.events.size() * sizeof(input_event)));
  EXPECT_EQ(src.poll(0).size(), 2u);
  EXPECT_EQ(src.state(), SourceState::kOk);  // open and quiet: fine
  EXPECT_TRUE(src.poll(10'000).empty());
  EXPECT_EQ(src.state(), SourceState::kOk);
  ::close(fds[1]);
  src.poll(20'000);
  EXPECT_EQ(src.state(), SourceState::kEnded);
}

// The loop in lockstep with a gamepad: evdev node, mapper (identity calibration: the device frame
// is the base), authority, servo, follower.
struct Tap final : Node {
  std::string service_name() const override { return "tap"; }
  void setup(NodeContext& ctx) override {
    ctx.subscribe<watchdog_event_t>(channel::kWatchdog, [this](const watchdog_event_t& e, const ReceiveInfo&) {
      transitions.push_back(std::string(authority_state_name(e.from_state)) + "->" + authority_state_name(e.to_state));
    });
    ctx.subscribe<authority_t>(channel::kAuthority, [this](const authority_t& a, const ReceiveInfo&) { state = a.state; });
    ctx.subscribe<joint_command_t>(channel::kCommand, [this](const joint_command_t& c, const ReceiveInfo&) {
      if (state == authority_t::STATE_REVOKED && c.mode == joint_command_t::MODE_POSITION) ++motion_while_revoked;
    });
    ctx.subscribe<follower_state_t>(channel::kState, [this](const follower_state_t& s, const ReceiveInfo& i) {
      tcp.emplace_back(i.now_us, Eigen::Vector3d(s.tcp_pose.position[0], s.tcp_pose.position[1], s.tcp_pose.position[2]));
    });
  }
  Eigen::Vector3d tcp_at(Micros t) const {
    Eigen::Vector3d p = tcp.front().second;
    for (const auto& [u, q] : tcp)
      if (u <= t) p = q;
    return p;
  }
  std::vector<std::string> transitions;
  int8_t state = authority_t::STATE_REVOKED;
  int64_t motion_while_revoked = 0;
  std::vector<std::pair<Micros, Eigen::Vector3d>> tcp;
};

struct Loop {
  explicit Loop(const std::string& stream_path) {
    Config cfg;
    so = SessionOptions::from(cfg, ".", "arm7");
    so.teleop = false;
    MapperConfig m;
    m.filter = false;
    mapper = std::make_unique<MapperNode>(m);
    evdev = std::make_unique<EvdevNode>(gamepad(), std::make_unique<StreamSource>(stream_path));
    session = std::make_unique<LockstepSession>(so, std::vector<Node*>{evdev.get(), mapper.get(), &tap});
  }
  SessionOptions so;
  std::unique_ptr<MapperNode> mapper;
  std::unique_ptr<EvdevNode> evdev;
  Tap tap;
  std::unique_ptr<LockstepSession> session;
};

// Press A (ACK), hold LB (deadman), stick forward from 1.5 s to 2.5 s (jittering, as a held
// stick does), centre, let go of LB at 3 s; the stream ends at 4 s (unplugged).
Stream forward_then_unplug() {
  Stream st;
  st.ev(0.0, EV_SYN, SYN_REPORT, 0);  // the recording starts here (a stream is paced from its first event)
  st.frame(0.5, EV_KEY, BTN_SOUTH, 1);
  st.frame(0.6, EV_KEY, BTN_SOUTH, 0);
  st.frame(1.0, EV_KEY, BTN_TL, 1);
  for (int k = 0; k <= 20; ++k) st.frame(1.5 + 0.05 * k, EV_ABS, ABS_Y, k % 2 ? -32700 : -32767);
  st.frame(2.5, EV_ABS, ABS_Y, 0);
  st.frame(3.0, EV_KEY, BTN_TL, 0);
  st.frame(4.0, EV_ABS, ABS_X, 10);  // a last twitch inside the deadband, then nothing: unplugged
  return st;
}

TEST(EvdevLoop, AGamepadArmsMovesAlongBaseXHoldsAndIsRevokedWhenUnplugged) {
  const std::string path = forward_then_unplug().write("loop");
  Loop loop(path);
  auto& ls = loop.session->lockstep();
  const Micros t0 = ls.now_us();
  ls.run_for(5'000'000);
  const auto& tr = loop.tap.transitions;
  const std::vector<std::string> want = {"REVOKED->HOLD", "HOLD->ACTIVE", "ACTIVE->HOLD", "HOLD->REVOKED"};
  ASSERT_EQ(tr, want);
  const Eigen::Vector3d start = loop.tap.tcp_at(t0 + 1'400'000), stopped = loop.tap.tcp_at(t0 + 3'200'000);
  const Eigen::Vector3d d = stopped - start;
  std::printf("figures: the gamepad moved the TCP (%.4f, %.4f, %.4f) m in 1 s at full stick (0.15 m/s)\n", d.x(), d.y(), d.z());
  EXPECT_GT(d.x(), 0.10) << "1 s at 0.15 m/s forward";
  EXPECT_LT(d.x(), 0.16);
  EXPECT_LT(std::abs(d.y()), 0.005);
  EXPECT_LT(std::abs(d.z()), 0.005);
  // Deadman let go at 3 s: nothing moves after it, and after the unplug nothing is commanded.
  EXPECT_LT((loop.tap.tcp_at(t0 + 5'000'000) - stopped).norm(), 0.002);
  EXPECT_EQ(loop.tap.motion_while_revoked, 0);
  EXPECT_EQ(loop.evdev->core().lost_reason().find("unplugged") != std::string::npos, true);
  std::filesystem::remove(path);
}

TEST(EvdevLoop, ADeviceThatFreezesWhileDeflectedIsRevokedAndNothingMovesAfter) {
  Stream st;
  st.ev(0.0, EV_SYN, SYN_REPORT, 0);
  st.frame(0.5, EV_KEY, BTN_SOUTH, 1);
  st.frame(0.6, EV_KEY, BTN_SOUTH, 0);
  st.frame(1.0, EV_KEY, BTN_TL, 1);
  for (int k = 0; k <= 10; ++k) st.frame(1.5 + 0.05 * k, EV_ABS, ABS_Y, k % 2 ? -32700 : -32767);
  // ... and then the pad freezes with the stick forward; the stream stays open (no unplug).
  // A FIFO whose writer stays open: events stop, but there is no end of stream.
  const std::string fifo =
      std::filesystem::temp_directory_path() / ("tether-evdev-frozen-" + std::to_string(::getpid()) + ".fifo");
  ASSERT_EQ(mkfifo(fifo.c_str(), 0600), 0);
  const int rd = ::open(fifo.c_str(), O_RDONLY | O_NONBLOCK);
  const int wr = ::open(fifo.c_str(), O_WRONLY);
  ASSERT_GE(wr, 0);
  ASSERT_EQ(::write(wr, st.events.data(), st.events.size() * sizeof(input_event)),
            static_cast<ssize_t>(st.events.size() * sizeof(input_event)));
  Loop loop(fifo);
  ::close(rd);
  auto& ls = loop.session->lockstep();
  const Micros t0 = ls.now_us();
  ls.run_for(5'000'000);
  const std::vector<std::string> want = {"REVOKED->HOLD", "HOLD->ACTIVE", "ACTIVE->REVOKED"};
  EXPECT_EQ(loop.tap.transitions, want);
  EXPECT_NE(loop.evdev->core().lost_reason().find("frozen"), std::string::npos) << loop.evdev->core().lost_reason();
  // The last events came at 2.0 s; LOST 1 s later; from then on the arm holds.
  const Eigen::Vector3d at_revoke = loop.tap.tcp_at(t0 + 3'200'000);
  EXPECT_LT((loop.tap.tcp_at(t0 + 5'000'000) - at_revoke).norm(), 0.002);
  EXPECT_GT((at_revoke - loop.tap.tcp_at(t0 + 1'400'000)).x(), 0.05) << "it moved while the stick was live";
  EXPECT_EQ(loop.tap.motion_while_revoked, 0);
  ::close(wr);
  std::filesystem::remove(fifo);
}

}  // namespace
}  // namespace tether

namespace tether {
namespace {

// The real binary: tether-device-evdev --stream on a private bus; a subscriber sees the pad's
// samples (deadman and twist), then LOST when the stream ends; a bad map exits 2 with one line.
struct Heard {
  std::vector<device_sample_t> samples;
  void on(const lcm::ReceiveBuffer* rb, const std::string&) {
    device_sample_t s;
    if (!decode_only(rb->data, rb->data_size, s)) samples.push_back(s);
  }
};

TEST(EvdevProcess, TheBinaryPublishesTheStreamThenLostWhenItEnds) {
  Stream st;
  st.ev(0.0, EV_SYN, SYN_REPORT, 0);
  st.frame(0.3, EV_KEY, BTN_TL, 1);
  for (int k = 0; k <= 10; ++k) st.frame(0.4 + 0.05 * k, EV_ABS, ABS_Y, k % 2 ? -32700 : -32767);
  st.frame(1.0, EV_ABS, ABS_Y, 0);
  const std::string path = st.write("process");
  const std::string url = testing::unique_test_lcm_url();
  lcm::LCM lcm(url);
  Heard heard;
  lcm.subscribe(channel::kDevice, &Heard::on, &heard)->setQueueCapacity(10000);
  const pid_t pid =
      testing::spawn({TETHER_DEVICE_EVDEV_BIN, "--map", std::string(TETHER_SOURCE_DIR) + "/deploy/devices/gamepad.toml",
                      "--stream", path, "--lcm-url", url});
  ASSERT_GT(pid, 0);
  const auto until = std::chrono::steady_clock::now() + std::chrono::seconds(3);
  while (std::chrono::steady_clock::now() < until) lcm.handleTimeout(50);
  kill(pid, SIGTERM);
  EXPECT_EQ(testing::wait_exit(pid, 3000), 0);
  ASSERT_GT(heard.samples.size(), 150u) << "100 Hz for about 2 s";
  bool moved = false, lost_at_end = heard.samples.back().tracking == device_sample_t::TRACKING_LOST;
  for (const auto& s : heard.samples) moved |= (s.buttons & device_sample_t::BUTTON_CLUTCH) && std::abs(s.twist[0] - 0.15) < 1e-3;
  EXPECT_TRUE(moved) << "deadman held and the stick forward: 0.15 m/s along x";
  EXPECT_TRUE(lost_at_end) << "the stream ended: unplugged";
  for (size_t i = 1; i < heard.samples.size(); ++i) ASSERT_EQ(heard.samples[i].seq, heard.samples[i - 1].seq + 1);
  std::filesystem::remove(path);
  // A map that names no deadman: exit 2 and the reason.
  const std::string bad = std::filesystem::temp_directory_path() / ("tether-evdev-bad-" + std::to_string(::getpid()) + ".toml");
  std::ofstream(bad) << "[[axis]]\ncode = \"ABS_X\"\n";
  EXPECT_EQ(testing::wait_exit(testing::spawn({TETHER_DEVICE_EVDEV_BIN, "--map", bad, "--stream", path, "--lcm-url", url}), 3000),
            2);
  std::filesystem::remove(bad);
}

}  // namespace
}  // namespace tether

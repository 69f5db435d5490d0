// tether-follower-sim on the bus: in lockstep (rates, images, owner rejection, determinism,
// resets) and as a real process over UDP (follows, then holds when commands stop).
#include <gtest/gtest.h>
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>

#include <chrono>
#include <thread>

#include "common/channels.hpp"
#include "common/runtime.hpp"
#include "services/follower_sim/follower_sim_node.hpp"
#include "tests/runtime/recorder.hpp"
#include "tests/sim/follower_fixture.hpp"
#include "tests/support/process.hpp"
#include "tests/support/test_bus.hpp"
#include "tests/support/sealed_publisher.hpp"

using namespace tether;
using namespace tether::testing;

namespace {

// Sends position commands at 500 Hz that move joint1 at `speed` rad/s from the home pose.
class Commander final : public Node {
 public:
  Commander(std::string owner, int64_t lease, std::vector<std::string> joints, std::vector<double> home, double speed)
      : owner_(std::move(owner)), lease_(lease), joints_(std::move(joints)), q_(std::move(home)), speed_(speed) {}
  std::string service_name() const override { return "commander-" + owner_; }
  void setup(NodeContext& ctx) override {
    ctx.add_timer("command", 2000, [this, &ctx](Micros now) {
      q_[0] += speed_ * 0.002;
      joint_command_t c{};
      c.seq = seq_++;
      c.trace.utime_command = now;
      c.trace.device_seq = -1;
      c.owner = owner_;
      c.lease_id = lease_;
      c.mode = joint_command_t::MODE_POSITION;
      c.authority_state = 2;
      c.num_joints = static_cast<int16_t>(joints_.size());
      c.joint_names = joints_;
      c.position = q_;
      c.velocity.assign(q_.size(), 0);
      c.gripper_opening = 1.0;
      c.scale_authority = c.scale_joint_limit = c.scale_velocity = c.scale_singularity = c.scale_collision = 1;
      ctx.publish(channel::kCommand, c);
    });
  }
  double commanded() const { return q_[0]; }

 private:
  std::string owner_;
  int64_t lease_;
  std::vector<std::string> joints_;
  std::vector<double> q_;
  double speed_;
  int64_t seq_ = 0;
};

// The authority's side as the follower hears it: TETHER_AUTHORITY in `state` and TETHER_LEASE
// naming `holder`, both at 100 Hz.
authority_t authority_msg(int64_t seq, Micros now, int8_t state) {
  authority_t a{};
  a.seq = seq;
  a.utime = now;
  a.state = state;
  a.scale = state == authority_t::STATE_ACTIVE ? 1.0 : 0.0;
  a.sample_age_s = 0;
  return a;
}
command_lease_t lease_msg(int64_t seq, Micros now, const std::string& holder, int8_t state) {
  command_lease_t l{};
  l.seq = seq;
  l.utime = now;
  l.service = "servo";
  l.holder = holder;
  l.num_instances = holder.empty() ? 0 : 1;
  l.authority_state = state;
  return l;
}
class Grant final : public Node {
 public:
  explicit Grant(std::string holder, int8_t state = authority_t::STATE_ACTIVE) : holder_(std::move(holder)), state_(state) {}
  std::string service_name() const override { return "grant"; }
  void setup(NodeContext& ctx) override {
    ctx.add_timer("authority", 10'000, [this, &ctx](Micros now) {
      ctx.publish(channel::kAuthority, authority_msg(seq_, now, state_));
      ctx.publish(channel::kLease, lease_msg(seq_++, now, holder_, state_));
    });
  }
  std::string holder_;
  int8_t state_;

 private:
  int64_t seq_ = 0;
};

// A forger: copies the owner and lease of every command it hears and sends its own, 0.3 rad
// away from it, numbered far ahead (INT64_MAX, then counting down).
class LeaseCopier final : public Node {
 public:
  std::string service_name() const override { return "forger"; }
  void setup(NodeContext& ctx) override {
    ctx.subscribe<joint_command_t>(channel::kCommand, [this, &ctx](const joint_command_t& c, const ReceiveInfo&) {
      if (c.owner == "" || forging_ || c.seq > (int64_t{1} << 40)) return;  // not its own forgeries
      forging_ = true;
      joint_command_t f = c;
      f.seq = INT64_MAX - sent_;  // past anything the servo will send
      for (auto& q : f.position) q -= 0.3;
      ++sent_;
      ctx.publish(channel::kCommand, f);
      forging_ = false;
    });
  }
  int sent_ = 0;

 private:
  bool forging_ = false;
};

FollowerSimOptions options(bool cameras) {
  FollowerSimOptions o;
  o.follower = shipped_follower_config("arm7");
  if (!cameras) o.cameras.clear();
  return o;
}

size_t count(const std::vector<RecordedMessage>& msgs, const std::string& channel) {
  size_t n = 0;
  for (const auto& m : msgs) n += m.channel == channel;
  return n;
}

}  // namespace

TEST(FollowerSimNode, WithoutCommandsTheTimerPublishesAtTheStateRateAndARefusedCommandEarnsNoState) {
  Lockstep ls;
  FollowerSimNode follower(options(false));
  Commander rogue("rogue", 1, follower.core().joint_names(), follower.core().robot().home, 0.3);  // never announced
  Grant grant("servoA");
  ls.add(grant);
  ls.add(follower);
  ls.add(rogue);
  BusRecorder rec(ls.bus());
  ls.run_for(kMicrosPerSecond - 1);
  EXPECT_EQ(count(rec.messages(), channel::kState), 500u) << "500 refused commands must not add states";
}

TEST(FollowerSimNode, LockstepPublishesAtItsRatesAndFollowsTheOwner) {
  Lockstep ls;
  FollowerSimNode follower(options(true));
  Commander cmd("servoA", 1, follower.core().joint_names(), follower.core().robot().home, 0.3);
  Grant grant("servoA");
  ls.add(grant);
  ls.add(follower);
  ls.add(cmd);
  BusRecorder rec(ls.bus());
  ls.run_for(kMicrosPerSecond - 1);  // ticks at 0 .. 998 ms
  const auto& msgs = rec.messages();
  // One state after each of the 500 applied commands, and the timer's only at 0 ms: it fired
  // before the first command (node order), then every command restarted it 1.5 periods ahead.
  EXPECT_EQ(count(msgs, channel::kState), 501u);
  EXPECT_EQ(count(msgs, channel::kTask), 50u);
  EXPECT_EQ(count(msgs, channel::kCameraFront), 15u);
  EXPECT_EQ(count(msgs, channel::kCameraWrist), 15u);
  for (const auto& img : rec.decoded<image_t>(channel::kCameraFront)) {
    ASSERT_FALSE(validate(img)) << validate(img)->text;
    EXPECT_EQ(img.width, 320);
    EXPECT_EQ(img.data[0], 0xFF);
    EXPECT_EQ(img.data[1], 0xD8);
  }
  const auto states = rec.decoded<follower_state_t>(channel::kState);
  for (const auto& s : states) ASSERT_FALSE(validate(s)) << validate(s)->text;
  const follower_state_t& last = states.back();
  EXPECT_EQ(last.accepted_owner, "servoA");
  EXPECT_EQ(last.mode, +follower_state_t::MODE_FOLLOWING);
  EXPECT_NEAR(last.position[0], cmd.commanded(), 0.01);  // 0.3 rad/s tracked within 10 mrad
  EXPECT_GT(last.position[0], 0.25);
  // The state carries the trace of the command it executes.
  EXPECT_GT(last.trace.utime_command, 0);
  EXPECT_LE(last.trace.utime_command, last.trace.utime_state);
}

TEST(FollowerSimNode, ASecondServoOnTheBusIsRejectedAndCounted) {
  Lockstep ls;
  FollowerSimNode follower(options(false));
  Commander a("servoA", 1, follower.core().joint_names(), follower.core().robot().home, 0.3);
  Commander b("servoB", 2, follower.core().joint_names(), follower.core().robot().home, -0.3);
  Grant grant("servoA");
  ls.add(grant);
  NodeContext& fctx = ls.add(follower);
  ls.add(a);
  ls.add(b);
  BusRecorder rec(ls.bus());
  ls.run_for(500'000);
  const auto states = rec.decoded<follower_state_t>(channel::kState);
  EXPECT_EQ(states.back().accepted_owner, "servoA");
  EXPECT_GT(states.back().position[0], 0.1);  // moved A's way, not B's
  // Ticks at 0, 2, ..., 500 ms: 251 commands each. The follower was added first, so its state at
  // 500 ms went out before that tick's rejection.
  EXPECT_EQ(fctx.counters().get("command.not_announced"), 251);
  EXPECT_EQ(states.back().rejected_commands, 250);
}

// The owner/lease gate is not a secret: a process that copies the live owner and lease from the
// bus, with a seq far ahead, neither moves the arm its way nor locks the real servo out.
TEST(FollowerSimNode, ACopyOfTheLiveLeaseWithAHugeSeqNeitherMovesTheArmNorLocksTheServoOut) {
  Lockstep ls;
  FollowerSimNode follower(options(false));
  Commander a("servoA", 1, follower.core().joint_names(), follower.core().robot().home, 0.3);
  Grant grant("servoA");
  LeaseCopier forger;
  ls.add(grant);
  NodeContext& fctx = ls.add(follower);
  ls.add(a);
  ls.add(forger);
  BusRecorder rec(ls.bus(), "TETHER_STATE");
  ls.run_for(500'000);
  ASSERT_GT(forger.sent_, 200);
  const auto states = rec.decoded<follower_state_t>(channel::kState);
  EXPECT_EQ(states.back().accepted_owner, "servoA");
  EXPECT_NEAR(states.back().position[0], a.commanded(), 0.02);  // A's way, never 0.3 rad back
  for (const auto& s : states) EXPECT_GT(s.position[0], -0.02) << "the forged commands moved joint1";
  EXPECT_GE(fctx.counters().get("command.seq_jump"), forger.sent_ - 1);
  EXPECT_GE(fctx.counters().get("command.accepted"), 240);  // the real servo was never locked out
}

// The follower's own authority check, through its node: commands of the announced owner move
// nothing while the authority says HOLD, and the arm holds when the authority goes silent.
TEST(FollowerSimNode, WithoutActiveAuthorityTheOwnersPositionCommandsAreRefused) {
  Lockstep ls;
  FollowerSimNode follower(options(false));
  Commander a("servoA", 1, follower.core().joint_names(), follower.core().robot().home, 0.3);
  Grant grant("servoA", authority_t::STATE_HOLD);
  ls.add(grant);
  NodeContext& fctx = ls.add(follower);
  ls.add(a);
  BusRecorder rec(ls.bus(), "TETHER_STATE");
  ls.run_for(300'000);
  const double home = follower.core().robot().home[0];
  auto states = rec.decoded<follower_state_t>(channel::kState);
  EXPECT_NEAR(states.back().position[0], home, 2e-3);
  EXPECT_GE(fctx.counters().get("command.no_authority"), 140);
  grant.state_ = authority_t::STATE_ACTIVE;
  ls.run_for(300'000);
  states = rec.decoded<follower_state_t>(channel::kState);
  EXPECT_EQ(states.back().mode, +follower_state_t::MODE_FOLLOWING);
  EXPECT_GT(states.back().position[0], home + 0.05);
}

TEST(FollowerSimNode, LockstepIsDeterministicAndResetsBySeed) {
  auto run = [](int64_t seed) {
    Lockstep ls;
    FollowerSimNode follower(options(false));
    Commander cmd("servoA", 1, follower.core().joint_names(), follower.core().robot().home, 0.2);
    ls.add(follower);
    ls.add(cmd);
    BusRecorder rec(ls.bus(), "TETHER_(STATE|TASK)");
    ls.run_for(100'000);
    episode_event_t e{};
    e.kind = episode_event_t::KIND_RESET;
    e.episode_id = "ep1";
    e.seed = seed;
    tether::testing::SealedPublisher(ls).publish(channel::kEpisode, e);
    ls.run_for(400'000);
    return rec.messages();
  };
  const auto a = run(4), b = run(4), c = run(5);
  ASSERT_EQ(a.size(), b.size());
  EXPECT_TRUE(a == b) << "same seed and commands must give identical bytes";
  EXPECT_FALSE(a == c);
  const auto tasks = decode_channel<task_state_t>(a, channel::kTask);
  EXPECT_EQ(tasks.front().episode_id, "");
  EXPECT_EQ(tasks.back().episode_id, "ep1");
  EXPECT_EQ(tasks.back().seed, 4);
}

TEST(FollowerSimProcess, FollowsOverUdpThenHoldsWhenCommandsStop) {
  const std::string url = unique_test_lcm_url();
  auto lcm = open_lcm(url);
  BusRecorder rec(*lcm, "TETHER_(STATE|HEARTBEAT)");
  const pid_t pid = spawn({TETHER_FOLLOWER_SIM_BIN, "--lcm-url", url, "--no-cameras"});
  ASSERT_GT(pid, 0);
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(10);
  while (rec.decoded<follower_state_t>(channel::kState).empty() && std::chrono::steady_clock::now() < deadline)
    lcm->handleTimeout(10);
  auto states = rec.decoded<follower_state_t>(channel::kState);
  ASSERT_FALSE(states.empty()) << "no TETHER_STATE from tether-follower-sim on " << url;

  // 1 s of commands at 500 Hz moving joint1 at 0.3 rad/s, from this process, with the
  // authority's ACTIVE and lease messages beside them (the follower needs both).
  std::vector<double> q = states.back().position;
  const double start = q[0];
  SystemClock clock;
  // Sealed with the suite's key (TETHER_BUS_KEY), as the follower process demands.
  BusClient bus(*lcm, clock, load_bus_keys(bus_key_path_from_env()), process_instance_name("test", 1));
  auto next = std::chrono::steady_clock::now();
  for (int k = 0; k < 500; ++k) {
    if (k % 5 == 0) {  // the authority's side at 100 Hz
      bus.publish(channel::kAuthority, authority_msg(k, clock.now_us(), authority_t::STATE_ACTIVE));
      bus.publish(channel::kLease, lease_msg(k, clock.now_us(), "test", authority_t::STATE_ACTIVE));
    }
    q[0] += 0.3 * 0.002;
    joint_command_t c{};
    c.seq = k;
    c.trace.utime_command = clock.now_us();
    c.trace.device_seq = -1;
    c.owner = "test";
    c.lease_id = 1;
    c.mode = joint_command_t::MODE_POSITION;
    c.authority_state = 2;
    c.num_joints = static_cast<int16_t>(q.size());
    c.joint_names = states.back().joint_names;
    c.position = q;
    c.velocity.assign(q.size(), 0);
    c.gripper_opening = 1;
    c.scale_authority = c.scale_joint_limit = c.scale_velocity = c.scale_singularity = c.scale_collision = 1;
    bus.publish(channel::kCommand, c);
    next += std::chrono::microseconds(2000);
    while (std::chrono::steady_clock::now() < next) lcm->handleTimeout(1);
  }
  const auto stop_at = std::chrono::steady_clock::now() + std::chrono::milliseconds(500);
  while (std::chrono::steady_clock::now() < stop_at) lcm->handleTimeout(10);
  kill(pid, SIGTERM);
  int status = 0;
  waitpid(pid, &status, 0);
  EXPECT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0);

  states = rec.decoded<follower_state_t>(channel::kState);
  bool followed = false, held = false;
  double max_q = -1e9;
  for (const auto& s : states) {
    followed = followed || (s.mode == follower_state_t::MODE_FOLLOWING && s.accepted_owner == "test");
    held = held || s.mode == follower_state_t::MODE_HOLD_STALE;
    max_q = std::max(max_q, s.position[0]);
  }
  EXPECT_TRUE(followed);
  EXPECT_TRUE(held) << "the follower did not hold by itself after the commands stopped";
  EXPECT_NEAR(max_q - start, 0.3, 0.05);
  EXPECT_EQ(states.back().mode, +follower_state_t::MODE_HOLD_STALE);
  EXPECT_GT(states.size(), 600u);  // ~1.5 s at 500 Hz, allowing for start-up and a busy machine
  // Once the authority went silent the follower would refuse motion too: the hold after the
  // commands stopped is one of the two.
}

// The cameras' first frames come at the camera rate like the rest. The render worker's first
// frame used to take a quarter of a second (the renderer's first draw), and the frames the camera
// timer offered meanwhile were skipped: a 250-320 ms gap at the start of the first episode of
// every process session (tether-audit excludes an episode for a camera gap over 200 ms).
TEST(FollowerSimProcess, TheFirstCameraFramesComeAtTheCameraRate) {
  const std::string url = unique_test_lcm_url();
  auto lcm = open_lcm(url);
  BusRecorder rec(*lcm, "TETHER_CAMERA_FRONT|TETHER_HEARTBEAT");
  const pid_t pid = spawn({TETHER_FOLLOWER_SIM_BIN, "--lcm-url", url});
  ASSERT_GT(pid, 0);
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(20);
  while (rec.decoded<image_t>("TETHER_CAMERA_FRONT").size() < 12 && std::chrono::steady_clock::now() < deadline)
    lcm->handleTimeout(10);
  kill(pid, SIGTERM);
  EXPECT_EQ(wait_exit(pid, 10'000), 0);
  const auto frames = rec.decoded<image_t>("TETHER_CAMERA_FRONT");
  ASSERT_GE(frames.size(), 12u) << "the front camera published too few frames";
  EXPECT_EQ(frames.front().seq, 0) << "the first frame was not heard";
  for (size_t i = 1; i < frames.size(); ++i)
    EXPECT_LE(frames[i].trace.utime_state - frames[i - 1].trace.utime_state, 2 * 66'667 + 20'000)
        << "frames " << frames[i - 1].seq << " -> " << frames[i].seq << " (15 Hz: 67 ms apart)";
}

// Stopping the follower with its render worker running must exit cleanly: the worker publishes
// on the runtime's LCM instance, which used to be destroyed while the worker was still in it
// (SIGSEGV on exit, 1 in 4 supervised session stops).
TEST(FollowerSimProcess, StopsCleanlyWithCamerasOnManyTimes) {
  const std::string url = unique_test_lcm_url();
  auto lcm = open_lcm(url);
  BusRecorder rec(*lcm, "TETHER_HEARTBEAT");
  int clean = 0;
  const int runs = 8;
  for (int k = 0; k < runs; ++k) {
    const pid_t pid = spawn({TETHER_FOLLOWER_SIM_BIN, "--lcm-url", url});
    ASSERT_GT(pid, 0);
    // Up (its first heartbeat: signal handlers installed, the render worker started) ...
    auto up = [&] {
      for (const auto& h : rec.decoded<heartbeat_t>(channel::kHeartbeat))
        if (h.pid == pid) return true;
      return false;
    };
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(20);
    while (!up() && std::chrono::steady_clock::now() < deadline) lcm->handleTimeout(10);
    ASSERT_TRUE(up()) << "run " << k << ": no heartbeat from tether-follower-sim";
    // ... then stopped at a different point of its frame cycle each time (15 Hz, ~13 ms a frame).
    const auto stop_at = std::chrono::steady_clock::now() + std::chrono::milliseconds(300 + 37 * k);
    while (std::chrono::steady_clock::now() < stop_at) lcm->handleTimeout(5);
    kill(pid, SIGTERM);
    const int rc = wait_exit(pid, 10'000);
    EXPECT_EQ(rc, 0) << "run " << k << ": exit " << rc << " (negative: killed by that signal)";
    clean += rc == 0;
  }
  EXPECT_EQ(clean, runs);
}

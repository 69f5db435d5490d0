// Event-driven stages (issue 22): the servo commands a new target in the tick it arrives, the
// follower answers an applied command with its state at once, the timers stay as the floor for
// holds and timeouts, and the closed loop with feedback delay stays bounded across device rates.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <map>

#include "common/channels.hpp"
#include "common/frames.hpp"
#include "session/lockstep_session.hpp"
#include "sim/follower/scene_obstacles.hpp"
#include "tests/runtime/recorder.hpp"
#include "tests/support/delay_relay.hpp"

using namespace tether;
using namespace tether::testing;

namespace {

SessionOptions shipped(const std::string& robot = "arm7") {
  Config cfg;
  SessionOptions o = SessionOptions::from(cfg, ".", robot);
  return o;
}

}  // namespace

TEST(EventDriven, ATargetIsCommandedInTheTickItArrivesAndTheStateFollowsTheCommandAtOnce) {
  LockstepSession session(shipped());
  BusRecorder rec(session.lockstep().lcm(), "TETHER_(COMMAND|STATE|TARGET)");
  const EpisodeResult r = session.run_episode(3);
  ASSERT_EQ(r.outcome, "success");
  const auto targets = rec.decoded<target_t>(channel::kTarget);
  const auto commands = rec.decoded<joint_command_t>(channel::kCommand);
  const auto states = rec.decoded<follower_state_t>(channel::kState);
  ASSERT_GT(targets.size(), 500u);

  // The first command that carries a target's trace, and how long after the target it left.
  std::map<int64_t, Micros> first_command_of;  // device_seq -> utime_command
  for (const auto& c : commands)
    if (c.trace.device_seq >= 0) first_command_of.emplace(c.trace.device_seq, c.trace.utime_command);
  size_t same_tick = 0, within_period = 0;
  for (const auto& t : targets) {
    auto it = first_command_of.find(t.trace.device_seq);
    ASSERT_NE(it, first_command_of.end()) << "target " << t.trace.device_seq << " was never commanded";
    const Micros wait = it->second - t.trace.utime_mapped;
    same_tick += wait == 0;
    within_period += wait >= 0 && wait <= 2000;
  }
  // A target that lands on the timer's own tick waits one period (a second step at the same
  // instant would integrate over nothing); every other is commanded at once.
  EXPECT_GE(same_tick, targets.size() * 98 / 100) << same_tick << " of " << targets.size() << " commanded in their tick";
  EXPECT_EQ(within_period, targets.size());

  // Every applied motion command is answered by a state carrying its trace, in the same tick.
  std::map<Micros, Micros> first_state_of;  // utime_command -> utime_state
  for (const auto& s : states)
    if (s.trace.utime_command > 0) first_state_of.emplace(s.trace.utime_command, s.trace.utime_state);
  size_t motion = 0, answered_at_once = 0;
  for (const auto& c : commands) {
    if (c.mode != joint_command_t::MODE_POSITION) continue;
    ++motion;
    auto it = first_state_of.find(c.trace.utime_command);
    answered_at_once += it != first_state_of.end() && it->second == c.trace.utime_command;
  }
  ASSERT_GT(motion, 1000u);
  // A command the follower refuses (its own authority check at a grant edge) earns no early state.
  EXPECT_GE(answered_at_once, motion - motion / 1000) << answered_at_once << " of " << motion << " answered in their tick";

  // The timers restart on every event, so rates stay near the floor rate: no doubling.
  const double seconds = r.duration_s;
  const double commands_per_s = static_cast<double>(commands.size()) / seconds;
  const double states_per_s = static_cast<double>(states.size()) / seconds;
  std::printf("%.1f s: %zu targets, %.0f commands/s, %.0f states/s, %zu/%zu targets in their tick\n", seconds, targets.size(),
              commands_per_s, states_per_s, same_tick, targets.size());
  EXPECT_GT(commands_per_s, 450);
  EXPECT_LT(commands_per_s, 600);  // 500 Hz floor + 90 Hz targets, minus the ticks a restart skips
  EXPECT_LT(states_per_s, commands_per_s + 50);
}

TEST(EventDriven, WhenTargetsStopTheTimerHoldsAfterTheTargetAgeAndTheCommandRateStays) {
  LockstepSession session(shipped());
  session.start_episode(3);
  session.lockstep().run_for(4 * kMicrosPerSecond);  // engaged and moving by now
  BusRecorder rec(session.lockstep().lcm(), "TETHER_(COMMAND|TARGET)");
  const Micros stop = session.lockstep().now_us();
  session.suspend_service("mapper");
  session.lockstep().run_for(400'000);
  EXPECT_TRUE(rec.decoded<target_t>(channel::kTarget).empty());
  const auto commands = rec.decoded<joint_command_t>(channel::kCommand);
  // 500 Hz from the timer alone, and HOLD once the last target is older than target_max_age_s.
  EXPECT_GE(commands.size(), 195u);
  EXPECT_LE(commands.size(), 201u);
  const Micros max_age = from_seconds(shipped().servo.servo.target_max_age_s);
  for (const auto& c : commands)
    if (c.trace.utime_command > stop + max_age + 2000) {
      EXPECT_TRUE(c.mode != joint_command_t::MODE_POSITION)
          << "moving on a target " << (c.trace.utime_command - stop) << " us old";
    }
}

// ---- The sweep: device rate x feedback delay, a step of the target, the follower's TCP ----

namespace {

// What the authority would say for a granted operator, and the lease for the servo's instance.
class GrantNode final : public Node {
 public:
  explicit GrantNode(std::string servo_instance) : servo_(std::move(servo_instance)) {}
  std::string service_name() const override { return "grant"; }
  void setup(NodeContext& ctx) override {
    const Micros since = ctx.now_us();
    ctx.add_timer("authority", 10'000, [this, &ctx, since](Micros now) {
      authority_t a{};
      a.seq = seq_++;
      a.utime = now;
      a.state = authority_t::STATE_ACTIVE;
      a.reason_text = "granted by the test";
      a.scale = 1;
      a.grant_epoch = 1;
      a.since_utime = since;
      ctx.publish(channel::kAuthority, a);
    });
    ctx.add_timer("lease", 100'000, [this, &ctx](Micros now) {
      command_lease_t l{};
      l.seq = lease_seq_++;
      l.utime = now;
      l.service = "servo";
      l.holder = servo_;
      l.num_instances = 1;
      l.authority_state = authority_t::STATE_ACTIVE;
      ctx.publish(channel::kLease, l);
    });
  }

 private:
  std::string servo_;
  int64_t seq_ = 0, lease_seq_ = 0;
};

// Publishes TCP targets at `rate_hz`: the home pose (the first state heard), then at `onset_s`
// the home pose moved by `step`. Records the follower's true TCP (upstream of the delay).
class StepLeader final : public Node {
 public:
  StepLeader(double rate_hz, Eigen::Vector3d step, double onset_s)
      : rate_hz_(rate_hz), step_(std::move(step)), onset_s_(onset_s) {}
  std::string service_name() const override { return "step-leader"; }
  void setup(NodeContext& ctx) override {
    ctx.subscribe<follower_state_t>(channel::kStateUpstream, [this](const follower_state_t& s, const ReceiveInfo&) {
      const Eigen::Isometry3d T = to_isometry(s.tcp_pose);
      if (!have_home_) {
        home_ = T;
        have_home_ = true;
      }
      tcp_.push_back({s.trace.utime_state, T.translation()});
    });
    start_ = ctx.now_us();
    ctx.add_timer("target", period_from_rate_hz(rate_hz_), [this, &ctx](Micros now) {
      if (!have_home_) return;
      Eigen::Isometry3d goal = home_;
      if (now - start_ >= from_seconds(onset_s_)) goal.translation() += step_;
      target_t t{};
      t.seq = seq_;
      t.trace.utime_device = t.trace.utime_acquire = t.trace.utime_mapped = now;
      t.trace.device_seq = seq_++;
      t.base_frame = "base_link";
      t.tcp_target = t.tcp_target_raw = to_pose(goal);
      t.gripper_opening = 1;
      t.clutch_engaged = true;
      t.mapping_epoch = 1;
      t.scale_translation = t.scale_rotation = 1;
      ctx.publish(channel::kTarget, t);
    });
  }
  Micros onset_us() const { return start_ + from_seconds(onset_s_); }
  const Eigen::Isometry3d& home() const { return home_; }
  struct Sample {
    Micros t;
    Eigen::Vector3d p;
  };
  const std::vector<Sample>& tcp() const { return tcp_; }

 private:
  double rate_hz_;
  Eigen::Vector3d step_;
  double onset_s_;
  Micros start_ = 0;
  bool have_home_ = false;
  Eigen::Isometry3d home_ = Eigen::Isometry3d::Identity();
  std::vector<Sample> tcp_;
  int64_t seq_ = 0;
};

struct StepResponse {
  double overshoot_m = 0;     // furthest past the goal along the step
  double t90_s = -1;          // first time at 90 % of the step
  double final_error_m = 0;   // |TCP - goal| at the end
  int reversals = 0;          // direction changes along the step (0.2 mm dead band) after 90 %
  double max_off_axis_m = 0;  // furthest from the step's line
};

StepResponse run_step(double device_rate_hz, Micros feedback_delay_us) {
  const SessionOptions shipped_options = shipped();
  FollowerSimOptions follower_options = shipped_options.follower;
  follower_options.state_channel = channel::kStateUpstream;
  FollowerSimNode follower(follower_options);
  ServoNode servo(shipped_options.servo, read_scene_obstacles);
  DelayRelay relay(channel::kStateUpstream, channel::kState, feedback_delay_us);
  const Eigen::Vector3d step(0, 0.08, 0);
  StepLeader leader(device_rate_hz, step, 0.5);

  Lockstep ls;
  ls.add(leader);
  NodeContext& servo_ctx = ls.add(servo);
  GrantNode grant(servo_ctx.instance());
  ls.add(grant);
  ls.add(relay);
  ls.add(follower);
  ls.run_for(2 * kMicrosPerSecond);
  ls.shutdown();

  StepResponse r;
  const Eigen::Vector3d p0 = leader.home().translation();
  const Eigen::Vector3d u = step.normalized();
  const double size = step.norm();
  double last_extreme = 0;
  int direction = 0;
  bool reached = false;
  for (const auto& s : leader.tcp()) {
    if (s.t < leader.onset_us()) continue;
    const double along = (s.p - p0).dot(u);
    r.max_off_axis_m = std::max(r.max_off_axis_m, ((s.p - p0) - along * u).norm());
    r.overshoot_m = std::max(r.overshoot_m, along - size);
    if (!reached && along >= 0.9 * size) {
      reached = true;
      r.t90_s = to_seconds(s.t - leader.onset_us());
      last_extreme = along;
      direction = 1;
    }
    if (!reached) continue;
    if (direction > 0 && along > last_extreme) last_extreme = along;
    if (direction < 0 && along < last_extreme) last_extreme = along;
    if (std::abs(along - last_extreme) > 2e-4) {  // moved the other way by more than the dead band
      ++r.reversals;
      direction = -direction;
      last_extreme = along;
    }
  }
  if (!leader.tcp().empty()) r.final_error_m = (leader.tcp().back().p - (p0 + step)).norm();
  return r;
}

}  // namespace

TEST(EventDriven, DeviceRateAndFeedbackDelaySweepStaysBoundedWithoutOvershootGrowth) {
  const std::vector<double> rates = {30, 90, 250, 1000};          // [Hz] device / target rate
  const std::vector<Micros> delays = {0, 5'000, 20'000, 40'000};  // [us] follower state -> servo
  std::printf("rate_hz delay_ms  t90_s  overshoot_mm  reversals  final_error_mm  off_axis_mm\n");
  for (double rate : rates) {
    double overshoot_without_delay = 0, t90_without_delay = 0;
    for (Micros delay : delays) {
      const StepResponse r = run_step(rate, delay);
      std::printf("%7.0f %8.0f %6.3f %13.3f %10d %15.3f %12.3f\n", rate, delay / 1000.0, r.t90_s, r.overshoot_m * 1e3,
                  r.reversals, r.final_error_m * 1e3, r.max_off_axis_m * 1e3);
      const std::string cell = std::to_string(static_cast<int>(rate)) + " Hz, " + std::to_string(delay / 1000) + " ms";
      ASSERT_GT(r.t90_s, 0) << cell << ": never reached 90 % of the step";
      EXPECT_LT(r.t90_s, 0.6) << cell;
      EXPECT_LT(r.overshoot_m, 1e-3) << cell;
      EXPECT_LE(r.reversals, 1) << cell << ": oscillates about the goal";
      EXPECT_LT(r.final_error_m, 1e-3) << cell;
      if (delay == 0) {
        overshoot_without_delay = std::max(r.overshoot_m, 0.0);
        t90_without_delay = r.t90_s;
      }
      EXPECT_LT(r.overshoot_m, overshoot_without_delay + 0.3e-3) << cell << ": the delay makes it overshoot more";
      // The servo integrates its own command, so delayed feedback must not slow it either (a servo
      // leaning on the measured state, e.g. a drift bound of 0.01 rad, goes 0.62 -> 1.03 s at 40 ms).
      EXPECT_LT(r.t90_s, t90_without_delay + 0.05) << cell << ": the delay slows the step";
    }
  }
}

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
#include "session/step_rig.hpp"
#include "tests/runtime/recorder.hpp"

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
  BusRecorder rec(session.lockstep().bus(), "TETHER_(COMMAND|STATE|TARGET)");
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
  BusRecorder rec(session.lockstep().bus(), "TETHER_(COMMAND|TARGET)");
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

// ---- The sweep: device rate x feedback delay, a step of the target (session/step_rig.hpp) ----

class StepSweep : public ::testing::TestWithParam<std::string> {};

TEST_P(StepSweep, DeviceRateAndFeedbackDelayStayBoundedWithoutOvershootGrowth) {
  const std::vector<double> rates = {30, 90, 250, 1000};          // [Hz] device / target rate
  const std::vector<Micros> delays = {0, 5'000, 20'000, 40'000};  // [us] follower state -> servo
  std::printf("%s: rate_hz delay_ms  t90_s  overshoot_mm  reversals  final_error_mm  off_axis_mm\n", GetParam().c_str());
  for (double rate : rates) {
    double overshoot_without_delay = 0, t90_without_delay = 0;
    for (Micros delay : delays) {
      StepRigOptions o;
      o.robot = GetParam();
      o.device_rate_hz = rate;
      o.feedback_delay_us = delay;
      const StepResponse r = run_target_step(o);
      std::printf("%7.0f %8.0f %6.3f %13.3f %10d %15.3f %12.3f\n", rate, delay / 1000.0, r.state_t90_s, r.overshoot_m * 1e3,
                  r.reversals, r.final_error_m * 1e3, r.max_off_axis_m * 1e3);
      const std::string cell = std::to_string(static_cast<int>(rate)) + " Hz, " + std::to_string(delay / 1000) + " ms";
      ASSERT_GT(r.state_t90_s, 0) << cell << ": never reached 90 % of the step";
      EXPECT_LT(r.state_t90_s, 0.8) << cell;
      EXPECT_LT(r.overshoot_m, 1e-3) << cell;
      EXPECT_LE(r.reversals, 1) << cell << ": oscillates about the goal";
      EXPECT_LT(r.final_error_m, 1e-3) << cell;
      if (delay == 0) {
        overshoot_without_delay = std::max(r.overshoot_m, 0.0);
        t90_without_delay = r.state_t90_s;
      }
      EXPECT_LT(r.overshoot_m, overshoot_without_delay + 0.3e-3) << cell << ": the delay makes it overshoot more";
      // The servo integrates its own command, so delayed feedback must not slow it either (a servo
      // leaning on the measured state, e.g. a drift bound of 0.01 rad, goes 0.62 -> 1.03 s at 40 ms).
      EXPECT_LT(r.state_t90_s, t90_without_delay + 0.05) << cell << ": the delay slows the step";
    }
  }
}

INSTANTIATE_TEST_SUITE_P(BothArms, StepSweep, ::testing::Values("arm7", "arm6"));

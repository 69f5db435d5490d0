// The whole loop in lockstep: the scripted operator succeeds, failures are labelled, every
// clutch edge is jump-free, the run is deterministic, and device faults revoke authority with
// their reason while no motion command leaves.
#include <gtest/gtest.h>

#include "common/channels.hpp"
#include "tests/runtime/recorder.hpp"
#include "session/lockstep_session.hpp"
#include "tests/support/sealed_publisher.hpp"

using namespace tether;
using namespace tether::testing;

namespace {

SessionOptions options(const std::string& robot = "arm7") {
  Config cfg;
  return SessionOptions::from(cfg, ".", robot);
}

}  // namespace

class SessionSeeds : public ::testing::TestWithParam<std::string> {};

TEST_P(SessionSeeds, TheScriptedOperatorSucceedsInAtLeastNineOfTenSeeds) {
  LockstepSession session(options(GetParam()));
  int successes = 0;
  for (int seed = 1; seed <= 10; ++seed) {
    const EpisodeResult r = session.run_episode(seed);
    successes += r.outcome == "success";
    EXPECT_EQ(r.outcome == "success", r.success_predicate) << "operator and task predicate disagree, seed " << seed;
    EXPECT_LE(r.max_target_jump_at_clutch_m, 1e-9) << "target jumped at a clutch edge, seed " << seed;
    EXPECT_GE(r.clutch_edges, 2);
    EXPECT_EQ(r.motion_commands_while_revoked, 0) << "seed " << seed;
    ASSERT_FALSE(r.transitions.empty());
    EXPECT_EQ(r.transitions.front().rfind("HOLD->REVOKED (episode reset", 0) == 0 ||
                  r.transitions.front().rfind("REVOKED->HOLD", 0) == 0,
              true)
        << r.transitions.front();
  }
  std::printf("%s: %d/10 scripted episodes succeeded\n", GetParam().c_str(), successes);
  EXPECT_GE(successes, 9);
}

INSTANTIATE_TEST_SUITE_P(BothArms, SessionSeeds, ::testing::Values("arm7", "arm6"));

TEST(Session, ScriptedFailuresAreLabelled) {
  LockstepSession session(options());
  const auto miss = session.run_episode(3, "miss_grasp");
  EXPECT_EQ(miss.outcome, "missed_grasp");
  EXPECT_FALSE(miss.success_predicate);
  const auto drop = session.run_episode(3, "drop");
  EXPECT_EQ(drop.outcome, "slip");
  EXPECT_GT(drop.failure_onset_us, 0);
  EXPECT_FALSE(drop.success_predicate);
  const auto abort = session.run_episode(3, "abort");
  EXPECT_EQ(abort.outcome, "operator_abort");
  // And the next normal episode is fine again.
  EXPECT_EQ(session.run_episode(3).outcome, "success");
}

TEST(Session, LockstepSessionsAreDeterministic) {
  auto run = [] {
    LockstepSession session(options());
    BusRecorder rec(session.lockstep().bus(), "TETHER_(COMMAND|STATE|TARGET|AUTHORITY)");
    const auto r = session.run_episode(5);
    EXPECT_EQ(r.outcome, "success");
    return rec.messages();
  };
  const auto a = run(), b = run();
  ASSERT_EQ(a.size(), b.size());
  EXPECT_TRUE(a == b);
}

// Device faults injected mid-episode (at 6 s, while the operator is moving the arm).
struct FaultCase {
  const char* kind;
  const char* reason_text;  // part of the REVOKED/DEGRADED reason ('|' separates alternatives)
  bool revokes;
  double value = 0;
};

class SessionFaults : public ::testing::TestWithParam<FaultCase> {};

TEST_P(SessionFaults, RevokeWithTheirReasonAndNoMotionCommandLeavesWhileRevoked) {
  SessionOptions o = options();
  o.device.fault.kind = GetParam().kind;
  o.device.fault.start_s = 6.0;
  o.device.fault.duration_s = 1.0;
  o.device.fault.value = GetParam().value;
  o.episode_timeout_s = 25;
  LockstepSession session(o);
  BusRecorder rec(session.lockstep().bus(), "TETHER_(COMMAND|AUTHORITY|WATCHDOG|FAULT)");
  const auto r = session.run_episode(2);
  const auto events = rec.decoded<watchdog_event_t>(channel::kWatchdog);
  const auto faults = rec.decoded<fault_event_t>(channel::kFault);
  ASSERT_EQ(faults.size(), 2u) << "inject and clear are on the bus";
  EXPECT_EQ(faults[0].fault, GetParam().kind);
  const Micros injected = faults[0].utime;
  // The first transition after the injection into the expected state (a hard fault may pass
  // through DEGRADED first: an old sample is soft-old before it is hard-old).
  const int8_t expected = GetParam().revokes ? authority_t::STATE_REVOKED : authority_t::STATE_DEGRADED;
  const watchdog_event_t* hit = nullptr;
  for (const auto& e : events)
    if (e.utime >= injected && e.to_state == expected) {
      hit = &e;
      break;
    }
  ASSERT_NE(hit, nullptr) << GetParam().kind << " changed nothing";
  EXPECT_EQ(hit->to_state, GetParam().revokes ? +authority_t::STATE_REVOKED : +authority_t::STATE_DEGRADED) << hit->reason_text;
  bool reason_ok = false;  // alternatives separated by '|'
  for (std::string alts = GetParam().reason_text; !alts.empty();) {
    const auto bar = alts.find('|');
    reason_ok = reason_ok || hit->reason_text.find(alts.substr(0, bar)) != std::string::npos;
    alts = bar == std::string::npos ? "" : alts.substr(bar + 1);
  }
  EXPECT_TRUE(reason_ok) << hit->reason_text;
  EXPECT_LT(hit->utime - injected, 150'000) << "detected too late";
  // No motion command from the revoke until authority was granted again.
  if (GetParam().revokes) {
    Micros regranted = std::numeric_limits<Micros>::max();
    for (const auto& e : events)
      if (e.utime > hit->utime && e.to_state == authority_t::STATE_ACTIVE) {
        regranted = e.utime;
        break;
      }
    int motion = 0, holds = 0;
    for (const auto& c : rec.decoded<joint_command_t>(channel::kCommand))
      if (c.trace.utime_command > hit->utime && c.trace.utime_command < regranted) {
        motion += c.mode == joint_command_t::MODE_POSITION;
        holds += c.mode == joint_command_t::MODE_HOLD_MEASURED;
      }
    EXPECT_EQ(motion, 0);
    EXPECT_GT(holds, 100);
  }
  EXPECT_EQ(r.motion_commands_while_revoked, 0);
  // The operator re-arms after the fault and still finishes the task.
  EXPECT_EQ(r.outcome, "success") << GetParam().kind;
}

INSTANTIATE_TEST_SUITE_P(
    DeviceFaults, SessionFaults,
    ::testing::Values(FaultCase{"nan_pose", "non_finite", true}, FaultCase{"tracking_loss", "tracking lost", true},
                      FaultCase{"frozen_stamp", "frozen", true}, FaultCase{"repeated_packet", "repeated", true},
                      FaultCase{"low_confidence", "hard floor", true},
                      FaultCase{"rate_drop", "samples missed|soft budget", false, 3},
                      FaultCase{"rate_drop", "hard budget", true, 12}),
    [](const auto& info) {
      return std::string(info.param.kind) + (info.param.value > 0 ? "_" + std::to_string(int(info.param.value)) : "");
    });

TEST(Session, AnOperatorStopRevokesAndNoMotionCommandLeavesUntilReArmed) {
  LockstepSession session(options());
  BusRecorder rec(session.lockstep().bus(), "TETHER_(COMMAND|WATCHDOG)");
  Micros stop_at = 0;
  const auto r = session.run_episode(4, "none", [&](Micros elapsed) {
    if (stop_at == 0 && elapsed >= 5'000'000) {
      operator_event_t e{};
      e.utime = session.lockstep().now_us();
      e.source = "test";
      e.kind = operator_event_t::KIND_STOP;
      tether::testing::SealedPublisher(session.lockstep()).publish(channel::kOperator, e);
      stop_at = e.utime;
    }
  });
  const auto events = rec.decoded<watchdog_event_t>(channel::kWatchdog);
  const watchdog_event_t* stop = nullptr;
  for (const auto& e : events)
    if (e.reason == watchdog_event_t::REASON_OPERATOR_STOP) {
      stop = &e;
      break;
    }
  ASSERT_NE(stop, nullptr);
  Micros regranted = std::numeric_limits<Micros>::max();
  for (const auto& e : events)
    if (e.utime > stop->utime && e.to_state == authority_t::STATE_ACTIVE) {
      regranted = e.utime;
      break;
    }
  int motion = 0;
  for (const auto& c : rec.decoded<joint_command_t>(channel::kCommand))
    motion +=
        c.trace.utime_command > stop->utime && c.trace.utime_command < regranted && c.mode == joint_command_t::MODE_POSITION;
  EXPECT_EQ(motion, 0);
  EXPECT_EQ(r.motion_commands_while_revoked, 0);
  EXPECT_EQ(r.outcome, "success") << "the operator re-arms after the stop and finishes";
}

// Ladder rung 6: the real arm connected read-only publishes its state, and the servo runs in
// shadow beside it. Nothing at all reaches TETHER_COMMAND; the shadow commands (what the servo
// would have sent) follow the operator; the arm does not move and is never offered a command.
TEST(Session, AShadowServoNeverCommandsTheFollowerAndAReadOnlyArmNeverMoves) {
  Config cfg = Config::from_string("[servo]\nshadow = true\n[follower]\nread_only = true\n");
  SessionOptions o = SessionOptions::from(cfg, ".", "arm7");
  o.episode_timeout_s = 6;
  LockstepSession session(o);
  BusRecorder rec(session.lockstep().bus(), "TETHER_(COMMAND|COMMAND_SHADOW|STATE)");
  const EpisodeResult r = session.run_episode(1);
  std::printf("recorded %zu messages; episode %s in %.1f s\n", rec.messages().size(), r.outcome.c_str(), r.duration_s);
  EXPECT_EQ(rec.decoded<joint_command_t>(channel::kCommand).size(), 0u) << "a shadow servo published on TETHER_COMMAND";
  const auto shadow = rec.decoded<joint_command_t>("TETHER_COMMAND_SHADOW");
  ASSERT_GT(shadow.size(), 1000u);
  double commanded = 0;
  int positions = 0;
  for (const auto& c : shadow) {
    positions += c.mode == joint_command_t::MODE_POSITION;
    for (size_t k = 0; k < c.position.size(); ++k)
      commanded = std::max(commanded, std::abs(c.position[k] - shadow.front().position[k]));
  }
  EXPECT_GT(positions, 500) << "the shadow servo computes what it would command";
  EXPECT_GT(commanded, 0.05) << "and its commands follow the operator";
  const auto states = rec.decoded<follower_state_t>(channel::kState);
  ASSERT_GT(states.size(), 1000u);
  double moved = 0;
  for (const auto& s : states)
    for (size_t k = 0; k < s.position.size(); ++k) moved = std::max(moved, std::abs(s.position[k] - states.front().position[k]));
  EXPECT_LT(moved, 1e-3) << "the read-only arm moved";
  EXPECT_EQ(states.back().mode, +follower_state_t::MODE_READ_ONLY);
  EXPECT_EQ(states.back().rejected_commands, 0) << "no command was even offered to it";
}

TEST(Session, ARequiredServiceWithoutAHeartbeatKeepsAuthorityRevokedAndTheArmStill) {
  SessionOptions o = options();
  o.authority.required_services = {"servo", "follower-sim", "logger"};  // no logger runs here
  o.episode_timeout_s = 8;
  LockstepSession session(o);
  BusRecorder rec(session.lockstep().bus(), "TETHER_(COMMAND|AUTHORITY)");
  const auto r = session.run_episode(1);
  EXPECT_EQ(r.outcome, "timeout");
  int motion = 0;
  for (const auto& c : rec.decoded<joint_command_t>(channel::kCommand)) motion += c.mode == joint_command_t::MODE_POSITION;
  EXPECT_EQ(motion, 0);
  const auto auth = rec.decoded<authority_t>(channel::kAuthority);
  ASSERT_FALSE(auth.empty());
  for (const auto& a : auth) ASSERT_EQ(a.state, +authority_t::STATE_REVOKED);
  EXPECT_EQ(auth.back().reason, +watchdog_event_t::REASON_HEARTBEAT_LOST);
  EXPECT_NE(auth.back().reason_text.find("'logger'"), std::string::npos) << auth.back().reason_text;
}

// The fault drills: the shipped authority drill passes in lockstep and leaves its faults in the
// log; a watchdog that ignores staleness makes it FAIL (the drill can fail); the judge fails
// each kind of wrong behaviour; scenario files with mistakes are refused with the reason.
#include <gtest/gtest.h>
#include <lcm/lcm-cpp.hpp>

#include <filesystem>
#include <fstream>
#include <iostream>
#include <sstream>

#include "common/channels.hpp"
#include "common/decode.hpp"
#include "services/authority/authority.hpp"
#include "tools/fault/run.hpp"

using namespace tether;
using A = authority_t;
using W = watchdog_event_t;
namespace fs = std::filesystem;

namespace {

const std::string kDrill = std::string(TETHER_SOURCE_DIR) + "/deploy/faults/authority-drill.toml";

const FaultCheck* find_check(const FaultReport& r, const std::string& what) {
  for (const auto& c : r.checks)
    if (c.what == what) return &c;
  return nullptr;
}

// A test double: the watchdog with its staleness checks taken out. It re-stamps every sample
// with the receive time (a frozen device clock goes unseen) and never evaluates sample age.
class StalenessBlindAuthority final : public Node {
 public:
  explicit StalenessBlindAuthority(AuthorityConfig cfg) : cfg_(std::move(cfg)), core_(cfg_, 0) {}
  std::string service_name() const override { return "authority"; }
  void setup(NodeContext& ctx) override {
    core_ = AuthorityMonitor(cfg_, ctx.now_us());
    ctx.subscribe<device_sample_t>(channel::kDevice, [this, &ctx](const device_sample_t& s, const ReceiveInfo& i) {
      device_sample_t blind = s;
      blind.trace.utime_device = i.now_us;
      core_.on_device(blind, i.now_us);
      publish(ctx, i.now_us);
    });
    ctx.subscribe<operator_event_t>(channel::kOperator, [this, &ctx](const operator_event_t& e, const ReceiveInfo& i) {
      core_.on_operator(e, i.now_us);
      publish(ctx, i.now_us);
    });
    ctx.subscribe<heartbeat_t>(channel::kHeartbeat,
                               [this](const heartbeat_t& h, const ReceiveInfo& i) { core_.on_heartbeat(h, i.now_us); });
    ctx.subscribe<episode_event_t>(channel::kEpisode, [this, &ctx](const episode_event_t& e, const ReceiveInfo& i) {
      core_.on_episode(e, i.now_us);
      publish(ctx, i.now_us);
    });
    ctx.add_timer("authority", 10'000, [this, &ctx](Micros now) {  // no evaluate(): age is never checked
      authority_t a = core_.message(now);
      a.seq = seq_++;
      ctx.publish(channel::kAuthority, a);
      command_lease_t l = core_.lease(now);  // the follower grants only to the announced servo
      l.seq = a.seq;
      ctx.publish(channel::kLease, l);
    });
  }

 private:
  void publish(NodeContext& ctx, Micros) {
    for (const auto& t : core_.take_transitions()) ctx.publish(channel::kWatchdog, to_watchdog_event(t, wseq_++));
  }
  AuthorityConfig cfg_;
  AuthorityMonitor core_;
  int64_t seq_ = 0, wseq_ = 0;
};

}  // namespace

TEST(FaultDrill, TheAuthorityDrillPassesInLockstepAndItsFaultsAreInTheLog) {
  const fs::path dir = fs::temp_directory_path() / ("tether-drill-" + std::to_string(getpid()));
  fs::remove_all(dir);
  LockstepRunOptions o;
  o.log_dir = dir.string();
  const FaultReport r = run_scenario_lockstep(kDrill, o);
  EXPECT_TRUE(r.pass()) << r.table();
  // Every step's expectation was checked (not skipped): 9 steps, each with transitions.
  int transition_checks = 0;
  for (const auto& c : r.checks) transition_checks += c.what.find(": transitions") != std::string::npos && c.pass;
  EXPECT_EQ(transition_checks, 9);
  // The injected faults are recorded: inject and clear for the four timed ones, inject for the rest.
  int injects = 0, clears = 0;
  for (const auto& f : fs::recursive_directory_iterator(dir)) {
    if (f.path().extension() != ".lcmlog") continue;
    lcm::LogFile log(f.path().string(), "r");
    while (const lcm::LogEvent* e = log.readNextEvent()) {
      if (e->channel != channel::kFault) continue;
      fault_event_t fe;
      ASSERT_FALSE(decode_only(e->data, static_cast<size_t>(e->datalen), fe));
      EXPECT_EQ(fe.scenario, "authority-drill");
      (fe.phase == fault_event_t::PHASE_INJECT ? injects : clears)++;
    }
  }
  EXPECT_EQ(injects, 9);
  EXPECT_EQ(clears, 4);
  fs::remove_all(dir);
}

TEST(FaultDrill, AWatchdogThatIgnoresStalenessFailsTheDrill) {
  LockstepRunOptions o;
  o.customize = [](SessionOptions& so) {
    so.make_authority = [](const AuthorityConfig& c) { return std::make_unique<StalenessBlindAuthority>(c); };
  };
  const FaultReport r = run_scenario_lockstep(kDrill, o);
  EXPECT_FALSE(r.pass()) << r.table();
  std::cout << r.table();  // what a broken watchdog looks like, for the record
  const FaultCheck* frozen = find_check(r, "freeze_device_stamp: transitions");
  ASSERT_NE(frozen, nullptr);
  EXPECT_FALSE(frozen->pass) << "a frozen device clock went unnoticed, and the drill said so: " << frozen->observed;
  const FaultCheck* covered = find_check(r, "cover_tracker: transitions");
  ASSERT_NE(covered, nullptr);
  EXPECT_TRUE(covered->pass) << "tracking loss is not staleness: the double still sees it";
}

// The judge on hand-made observations: each wrong behaviour is a FAIL.
namespace {
Scenario one_step(const std::string& expect) {
  Config cfg = Config::from_string(R"(
[scenario]
duration_s = 5
[[step]]
at_s = 1.0
action = "cover_tracker"
expect_transitions = [)" + expect + R"(]
within_s = 0.05
expect_output = "hold_measured"
)");
  Scenario sc = load_scenario(cfg);
  cfg.finish();
  return sc;
}
FaultObservations base_obs() {
  FaultObservations o;
  o.t0 = 0;
  o.t_end = 5'000'000;
  o.initial_state = A::STATE_ACTIVE;
  o.injected = {1'000'000};
  o.step_errors = {""};
  o.final_state = A::STATE_REVOKED;
  return o;
}
}  // namespace

TEST(FaultJudge, PassesTheRightBehaviour) {
  auto o = base_obs();
  o.transitions.push_back({1'011'000, A::STATE_ACTIVE, A::STATE_REVOKED, W::REASON_TRACKING_LOST, "tracking lost"});
  for (Micros t = 1'012'000; t < 2'000'000; t += 2000)
    o.commands.push_back({t, joint_command_t::MODE_HOLD_MEASURED, A::STATE_REVOKED});
  const auto r = judge(one_step("\"ACTIVE->REVOKED:tracking_lost\""), o, 0, "test");
  EXPECT_TRUE(r.pass()) << r.table();
}

TEST(FaultJudge, FailsAMissingALateAndAWrongReasonTransition) {
  auto o = base_obs();
  EXPECT_FALSE(judge(one_step("\"ACTIVE->REVOKED:tracking_lost\""), o, 0, "test").pass()) << "nothing happened";
  o.transitions.push_back({1'200'000, A::STATE_ACTIVE, A::STATE_REVOKED, W::REASON_TRACKING_LOST, "late"});
  auto r = judge(one_step("\"ACTIVE->REVOKED:tracking_lost\""), o, 0, "test");
  EXPECT_FALSE(find_check(r, "cover_tracker: time to REVOKED")->pass) << "200 ms > within_s";
  o.transitions[0] = {1'010'000, A::STATE_ACTIVE, A::STATE_REVOKED, W::REASON_AGE_HARD, "age"};
  r = judge(one_step("\"ACTIVE->REVOKED:tracking_lost\""), o, 0, "test");
  EXPECT_FALSE(find_check(r, "cover_tracker: transitions")->pass);
}

TEST(FaultJudge, FailsMotionWhileRevokedAndRecoveryWithoutAck) {
  auto o = base_obs();
  o.transitions.push_back({1'010'000, A::STATE_ACTIVE, A::STATE_REVOKED, W::REASON_TRACKING_LOST, ""});
  o.commands.push_back({1'020'000, joint_command_t::MODE_HOLD_MEASURED, A::STATE_REVOKED});
  o.commands.push_back({1'030'000, joint_command_t::MODE_POSITION, A::STATE_ACTIVE});          // the servo did not listen
  o.transitions.push_back({3'000'000, A::STATE_REVOKED, A::STATE_HOLD, W::REASON_ARMED, ""});  // and no ACK came
  const auto r = judge(one_step("\"ACTIVE->REVOKED:tracking_lost\""), o, 0, "test");
  EXPECT_FALSE(find_check(r, "no motion command while REVOKED")->pass);
  EXPECT_FALSE(find_check(r, "recovery only after an ACK")->pass);
  EXPECT_FALSE(find_check(r, "cover_tracker: follower output")->pass);
  auto acked = o;
  acked.acks.push_back(2'000'000);
  EXPECT_TRUE(
      find_check(judge(one_step("\"ACTIVE->REVOKED:tracking_lost\""), acked, 0, "test"), "recovery only after an ACK")->pass);
}

// What the follower applied is judged from its own state stream: a state in MODE_FOLLOWING while
// REVOKED fails, live after its 10 ms grace, in lockstep at once.
TEST(FaultJudge, FailsAFollowerThatFollowsWhileRevoked) {
  auto o = base_obs();
  o.transitions.push_back({1'010'000, A::STATE_ACTIVE, A::STATE_REVOKED, W::REASON_TRACKING_LOST, ""});
  o.states.push_back({1'015'000, Eigen::Vector3d::Zero(), follower_state_t::MODE_FOLLOWING});  // 5 ms after the revoke
  const auto sc = one_step("\"ACTIVE->REVOKED:tracking_lost\"");
  EXPECT_FALSE(find_check(judge(sc, o, 0, "lockstep"), "no position applied by the follower while REVOKED")->pass);
  EXPECT_TRUE(find_check(judge(sc, o, 0, "live"), "no position applied by the follower while REVOKED")->pass)
      << "within the live grace: it may have been on the wire with the revoke";
  o.states.push_back({1'030'000, Eigen::Vector3d::Zero(), follower_state_t::MODE_FOLLOWING});  // 20 ms after
  EXPECT_FALSE(find_check(judge(sc, o, 0, "live"), "no position applied by the follower while REVOKED")->pass);
  auto held = base_obs();
  held.transitions = o.transitions;
  held.states.push_back({1'030'000, Eigen::Vector3d::Zero(), follower_state_t::MODE_HOLD_NO_AUTHORITY});
  EXPECT_TRUE(find_check(judge(sc, held, 0, "lockstep"), "no position applied by the follower while REVOKED")->pass);
}

TEST(FaultJudge, FailsAServoCommandThatJumps) {
  Config cfg = Config::from_string(
      "[scenario]\nduration_s = 5\n[expect]\nmax_command_step_rad = 0.01\n"
      "[[step]]\nat_s = 1.0\naction = \"operator_ack\"\n");
  Scenario sc = load_scenario(cfg);
  cfg.finish();
  auto o = base_obs();
  o.final_state = A::STATE_ACTIVE;
  o.commands.push_back({1'000'000, joint_command_t::MODE_POSITION, A::STATE_ACTIVE, 0.004});
  EXPECT_TRUE(find_check(judge(sc, o, 0, "test"), "largest servo command step")->pass);
  o.commands.push_back({1'002'000, joint_command_t::MODE_POSITION, A::STATE_ACTIVE, 0.25});
  EXPECT_FALSE(find_check(judge(sc, o, 0, "test"), "largest servo command step")->pass);
}

// The gripper drill's checks: a hold that lets the grasp go (the opening changes while REVOKED),
// and a gripper command beyond its travel or NaN, are each a FAIL.
TEST(FaultJudge, FailsAHoldThatDropsTheGraspAndAGripperCommandBeyondItsTravel) {
  Config cfg = Config::from_string(R"(
[scenario]
duration_s = 5
[expect]
gripper_command_in_range = true
[[step]]
at_s = 1.0
action = "cover_tracker"
expect_transitions = ["ACTIVE->REVOKED:tracking_lost"]
within_s = 0.05
max_gripper_change = 0.02
)");
  Scenario sc = load_scenario(cfg);
  cfg.finish();
  auto held = base_obs();
  held.transitions.push_back({1'011'000, A::STATE_ACTIVE, A::STATE_REVOKED, W::REASON_TRACKING_LOST, "tracking lost"});
  for (Micros t = 1'012'000; t < 2'000'000; t += 2000) {
    held.commands.push_back({t, joint_command_t::MODE_HOLD_MEASURED, A::STATE_REVOKED, 0, 0.0});
    held.states.push_back({t, Eigen::Vector3d::Zero(), follower_state_t::MODE_HOLD_NO_AUTHORITY, false, 0.446});
  }
  auto r = judge(sc, held, 0, "test");
  EXPECT_TRUE(find_check(r, "cover_tracker: gripper opening change")->pass) << r.table();
  EXPECT_TRUE(find_check(r, "gripper command range")->pass) << r.table();

  auto dropped = held;
  for (auto& st : dropped.states)
    if (st.t > 1'300'000) st.gripper = 1.0;  // the hold opened the fingers: the cube falls
  EXPECT_FALSE(find_check(judge(sc, dropped, 0, "test"), "cover_tracker: gripper opening change")->pass);

  auto beyond = held;
  beyond.commands[10].gripper = 1.3;
  EXPECT_FALSE(find_check(judge(sc, beyond, 0, "test"), "gripper command range")->pass);
  auto nan = held;
  nan.commands[10].gripper = std::nan("");
  EXPECT_FALSE(find_check(judge(sc, nan, 0, "test"), "gripper command range")->pass);
}

TEST(FaultScenario, MistakesAreRefusedWithTheReason) {
  auto error = [](const std::string& text) {
    try {
      Config cfg = Config::from_string(text, "s.toml");
      load_scenario(cfg);
      cfg.finish();
    } catch (const std::exception& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  EXPECT_NE(error("[[step]]\nat_s = 1\naction = \"explode\"\n").find("is not one of"), std::string::npos);
  EXPECT_NE(error("[[step]]\nat_s = 1\naction = \"cover_tracker\"\nexpect_transitions = [\"ACTIVE=>REVOKED\"]\n")
                .find("expected FROM->TO"),
            std::string::npos);
  EXPECT_NE(error("[[step]]\nat_s = 1\naction = \"cover_tracker\"\nexpect_transitions = [\"ACTIVE->REVOKED:bogus\"]\n")
                .find("unknown reason bogus"),
            std::string::npos);
  EXPECT_NE(
      error("[[step]]\nat_s = 2\naction = \"operator_ack\"\n[[step]]\nat_s = 1\naction = \"operator_ack\"\n").find("time order"),
      std::string::npos);
  EXPECT_NE(error("[[step]]\nat_s = 1\naction = \"kill_service\"\n").find("needs a target service"), std::string::npos);
  EXPECT_NE(error("[[step]]\nat_s = 1\naction = \"cover_tracker\"\nexpect_output = \"hold\"\n").find("need expect_transitions"),
            std::string::npos);
  EXPECT_NE(error("[scenario]\nname = \"x\"\n").find("no [[step]] entries"), std::string::npos);
  EXPECT_NE(error("[expect]\nfinal_state = \"MOVING\"\n[[step]]\nat_s = 1\naction = \"operator_ack\"\n").find("final_state"),
            std::string::npos);
}

// The forgery drills can fail: on an unsealed bus (the loop as it was before sealing) each
// forgery has the effect its drill looks for, and the drill says so by the check that matters
// (not only by a missing rejection counter).
namespace {
struct ForgeryCase {
  const char* scenario;
  const char* effect_check;  // the check that must FAIL without the seal
};
class UnsealedForgery : public ::testing::TestWithParam<ForgeryCase> {};
}  // namespace

TEST_P(UnsealedForgery, TheDrillFailsByItsEffectWhenTheBusIsNotSealed) {
  const ForgeryCase& c = GetParam();
  // Every forgery as a plain LCM message: what any process on the network could send.
  std::ifstream in(std::string(TETHER_SOURCE_DIR) + "/deploy/faults/" + c.scenario + ".toml");
  std::stringstream text;
  text << in.rdbuf();
  std::string s = text.str();
  for (size_t at; (at = s.find("seal = \"wrong_key\"")) != std::string::npos;) s.replace(at, 18, "seal = \"none\"");
  const fs::path copy = fs::temp_directory_path() / ("tether-unsealed-" + std::to_string(getpid()) + "-" + c.scenario + ".toml");
  std::ofstream(copy) << s;
  LockstepRunOptions o;
  o.customize = [](SessionOptions& so) { so.sealed_bus = false; };
  const FaultReport r = run_scenario_lockstep(copy.string(), o);
  fs::remove(copy);
  std::cout << r.table();
  EXPECT_FALSE(r.pass());
  const FaultCheck* effect = find_check(r, c.effect_check);
  ASSERT_NE(effect, nullptr) << c.effect_check;
  EXPECT_FALSE(effect->pass) << c.scenario << ": without the seal the forgery should show in '" << c.effect_check
                             << "', observed " << effect->observed;
  // And sealed, the same drill passes.
  EXPECT_TRUE(run_scenario_lockstep(std::string(TETHER_SOURCE_DIR) + "/deploy/faults/" + c.scenario + ".toml").pass());
}

INSTANTIATE_TEST_SUITE_P(Forgeries, UnsealedForgery,
                         ::testing::Values(ForgeryCase{"forged-authority", "no motion command while REVOKED"},
                                           ForgeryCase{"forged-ack", "final authority state"},
                                           ForgeryCase{"forged-command-next", "no forged command applied by the follower"},
                                           ForgeryCase{"forged-calibration", "mapper counter calibration.adopted"},
                                           ForgeryCase{"forged-episode", "forged episode reset (no key): transitions"},
                                           ForgeryCase{"forged-heartbeat", "forged servo heartbeat (no key): time to REVOKED"},
                                           // (replay-onto-bus is not here: unsealed, the stamp and seq checks catch a replay too)
                                           ForgeryCase{"bad-mac-flood", "no forged command applied by the follower"}),
                         [](const ::testing::TestParamInfo<ForgeryCase>& i) {
                           std::string n = i.param.scenario;
                           for (char& ch : n)
                             if (ch == '-') ch = '_';
                           return n;
                         });

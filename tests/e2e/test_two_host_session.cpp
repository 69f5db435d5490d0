// The whole loop across two lockstep hosts (issue 23): the scripted operator's device, its ACKs
// and its reactions on the operator's host, whose clock is far ahead of or behind the robot's;
// everything else on the robot's. Every cross-host stamp must be read through the measured
// offset, so the session must behave as it does on one host.
#include <gtest/gtest.h>

#include <unistd.h>

#include <filesystem>

#include "session/lockstep_session.hpp"
#include "tools/audit/audit.hpp"
#include "tools/latency/latency.hpp"

using namespace tether;

namespace {

// The operator's CLOCK_MONOTONIC minus the robot's [s]: either side, non-integer.
class TwoHostSession : public ::testing::TestWithParam<double> {
 protected:
  SessionOptions options() const {
    Config cfg;
    SessionOptions o = SessionOptions::from(cfg, ".", "arm7");
    o.start_us = from_seconds(2000);  // both clocks stay positive (a stamp of 0 means none)
    o.operator_host = LockstepHost{"operator", from_seconds(GetParam())};
    return o;
  }
};

}  // namespace

TEST_P(TwoHostSession, TheScriptedOperatorOnItsOwnHostSucceedsAsOnOne) {
  LockstepSession session(options());
  for (int seed = 1; seed <= 2; ++seed) {
    const EpisodeResult r = session.run_episode(seed);
    EXPECT_EQ(r.outcome, "success") << "seed " << seed << ", transitions: " << ::testing::PrintToString(r.transitions);
    EXPECT_EQ(r.motion_commands_while_revoked, 0) << "seed " << seed;
    EXPECT_LE(r.max_target_jump_at_clutch_m, 1e-9) << "seed " << seed;
    EXPECT_GE(r.clutch_edges, 2) << "seed " << seed;
  }
}

INSTANTIATE_TEST_SUITE_P(AheadAndBehind, TwoHostSession, ::testing::Values(1000.3725, -1000.3725), [](const auto& info) {
  return info.param > 0 ? std::string("OperatorAhead") : std::string("OperatorBehind");
});

namespace {

struct Recorded {
  AuditResult audit;
  LatencyReport latency;
};

// One episode (seed 3) recorded by tether-logger, then audited and measured as the tools do.
Recorded record(SessionOptions o, const std::string& dir) {
  std::filesystem::remove_all(dir);
  o.log_dir = dir;
  {
    LockstepSession session(o);
    EXPECT_EQ(session.run_episode(3).outcome, "success");
    session.sync_log();
  }
  Recorded r{audit_folder(dir, "", AuditRules{}), {}};
  LatencyAnalyzer a;
  a.add_path(dir);
  r.latency = a.report();
  return r;
}

}  // namespace

TEST(TwoHostRecording, TheAuditAcceptsItAndCrossHostStagesAgreeWithOneHostWithinTheClocksUncertainty) {
  Config cfg;
  SessionOptions one = SessionOptions::from(cfg, ".", "arm7");
  one.start_us = from_seconds(2000);
  SessionOptions two = one;
  two.operator_host = LockstepHost{"operator", from_seconds(-1000.3725)};
  const std::string base = ::testing::TempDir() + "two-host-recording-" + std::to_string(::getpid());
  const Recorded a = record(one, base + "/one"), b = record(two, base + "/two");

  ASSERT_EQ(b.audit.episodes.size(), 1u);
  const EpisodeAudit& e = b.audit.episodes[0];
  EXPECT_FALSE(e.excluded()) << ::testing::PrintToString(e.blockers) << ::testing::PrintToString(e.exclusions);
  EXPECT_EQ(e.remote_hosts, std::vector<std::string>{"operator"});
  EXPECT_EQ(e.warnings.size(), a.audit.episodes.at(0).warnings.size()) << ::testing::PrintToString(e.warnings);

  EXPECT_TRUE(a.latency.cross_host.empty()) << "one host has no cross-host stage";
  for (const char* stage : {"acquire->mapped", "acquire->first command", "acquire->first state", "acquire->state"}) {
    ASSERT_TRUE(b.latency.cross_host.count(stage)) << stage;
    const CrossHostStage& x = b.latency.cross_host.at(stage);
    EXPECT_EQ(x.hosts, "operator->robot");
    EXPECT_EQ(x.unmeasured, 0u) << stage;
    EXPECT_EQ(x.uncertainty_us.count(), b.latency.stages.at(stage).at("all").count()) << stage;
    // The same hops on one clock and across two: the best estimate is off by the offset's error
    // alone, which the stated uncertainty bounds (streaming medians: 1 % of the stage, 20 us).
    const double one_host = a.latency.stages.at(stage).at("all").p50(), across = b.latency.stages.at(stage).at("all").p50();
    EXPECT_NEAR(across, one_host, x.uncertainty_us.max() + 0.01 * one_host + 20) << stage;
  }
  std::filesystem::remove_all(base);
}

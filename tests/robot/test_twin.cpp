// The twin finds and quantifies each difference planted in a stand-in for the real arm, one at a
// time, by the measure that owns it; the model beside itself differs by nothing; the stand-in
// keeps the follower contract; the commissioning gate refuses a divergence over its budget.
#include <gtest/gtest.h>

#include "session/twin_rig.hpp"
#include "tests/robot/robot_folders.hpp"
#include "tools/commission/ladder.hpp"

using namespace tether;
using namespace tether::testing;

namespace {

TwinReport twin(const FollowerConfig::Plant& plant, double delay_s = 0) {
  TwinOptions o;
  o.plant = plant;
  o.state_delay_s = delay_s;
  TwinReport r = run_twin(o);
  r.judge({});
  std::printf("%s", r.table().c_str());
  return r;
}

double worst_t90_gap(const TwinReport& r) {
  double gap = 1e9;  // the smallest over the steps: every step must show it
  for (const auto& s : r.steps) gap = std::min(gap, s.real_t90_s - s.model_t90_s);
  return gap;
}

double largest_offset(const TwinReport& r) {
  double m = 0;
  for (const auto& j : r.joints) m = std::max(m, std::abs(j.offset_estimate_rad));
  return m;
}

}  // namespace

TEST(Twin, TheModelBesideItselfDiffersByNothingAndKeepsTheContract) {
  const TwinReport r = twin({});
  for (const auto& j : r.joints) {
    EXPECT_LT(std::abs(j.bias_rad), 1e-9) << j.name;
    EXPECT_LT(j.max_rad, 1e-9) << j.name;
    EXPECT_LT(std::abs(j.offset_estimate_rad), 1e-6) << j.name;
  }
  EXPECT_LT(r.tcp_max_m, 1e-9);
  EXPECT_LT(r.latency_p50_s, 1e-9);
  EXPECT_TRUE(r.contract_ok()) << r.table();
  EXPECT_TRUE(r.within_budget()) << r.table();
  for (const auto& c : r.contract) EXPECT_TRUE(c.pass) << c.name << ": " << c.observed;
  ASSERT_EQ(r.contract.size(), 4u);  // state rate, seq and stamps, owner rejection, hold on revoke
}

// The contract checks can fail: a driver that publishes its state only on a 200 Hz timer (not
// after each command) breaks the state-rate line, and nothing else.
TEST(Twin, ADriverThatPublishesItsStateTooSlowlyBreaksTheContract) {
  TwinOptions o;
  o.standin_tweak = [](FollowerSimOptions& f) {
    f.state_on_command = false;
    f.state_rate_hz = 200;
  };
  TwinReport r = run_twin(o);
  r.judge({});
  EXPECT_FALSE(r.contract_ok()) << r.table();
  for (const auto& c : r.contract) {
    if (c.name == "state rate") {
      EXPECT_FALSE(c.pass) << c.observed;
    }
  }
}

TEST(Twin, AnEncoderOffsetIsFoundPerJointFromTheMeasuredTcp) {
  FollowerConfig::Plant p;
  p.joint_offset_rad = {0, 0.02, 0, -0.01, 0, 0, 0.015};
  const TwinReport r = twin(p);
  for (size_t j = 0; j < r.joints.size(); ++j)
    EXPECT_NEAR(r.joints[j].offset_estimate_rad, p.joint_offset_rad[j], 1e-3) << r.joints[j].name;
  EXPECT_GT(r.tcp_settled_m, 0.003) << "the TCP is off where the joints agree";
}

TEST(Twin, AnUnknownPayloadShowsAsEffortAndSagNotAsAnOffset) {
  FollowerConfig::Plant p;
  p.payload_kg = 2.0;
  const TwinReport r = twin(p);
  EXPECT_LT(r.joints[1].effort_bias_nm, -5.0) << "the shoulder carries the weight";
  EXPECT_GT(r.joints[1].bias_rad, 0.003) << "and sags under it";
  EXPECT_LT(largest_offset(r), 5e-4) << "a sag the encoders see is no offset";
  EXPECT_FALSE(r.within_budget());
}

TEST(Twin, LatencyOfTheRealInterfaceIsMeasured) {
  const TwinReport r = twin({}, 0.008);
  EXPECT_NEAR(r.latency_p50_s, 0.008, 5e-4);
  EXPECT_FALSE(r.within_budget()) << "8 ms is over the 5 ms budget";
}

TEST(Twin, FrictionDampingAndGainsSlowTheStepResponse) {
  FollowerConfig::Plant friction, damping, gain;
  friction.friction_nm = 3.0;
  damping.damping_scale = 3.0;
  gain.gain_scale = 0.4;
  for (const auto& [name, p, at_least] :
       {std::tuple{"friction", friction, 0.01}, {"damping", damping, 0.04}, {"gain", gain, 0.005}}) {
    const TwinReport r = twin(p);
    EXPECT_GE(worst_t90_gap(r), at_least) << name;
    EXPECT_LT(largest_offset(r), 1e-3) << name << ": not an offset";
    double max_err = 0;
    for (const auto& j : r.joints) max_err = std::max(max_err, j.max_rad);
    EXPECT_GT(max_err, 0.002) << name << ": the tracking differs while moving";
  }
}

TEST(Twin, TheRealFreeSpaceGateRefusesADivergenceOverItsBudget) {
  LadderOptions o;
  o.robot = "arm7";
  o.bin_dir = build_dir() + "/bin";
  o.only = {"real_free_space"};
  o.out = folder("commission-over");
  o.twin_plant = std::string(TETHER_SOURCE_DIR) + "/deploy/twin/standin-arm7.toml";
  const LadderReport over = run_ladder(o, [](const std::string&) {});
  ASSERT_EQ(over.gates.size(), ladder_gates().size());
  const auto& g =
      *std::find_if(over.gates.begin(), over.gates.end(), [](const GateResult& x) { return x.name == "real_free_space"; });
  EXPECT_EQ(g.verdict, Verdict::kNoGo) << g.summary;
  EXPECT_NE(g.summary.find("FAIL budget"), std::string::npos) << g.summary;
  EXPECT_FALSE(over.pass());

  const std::string mild = folder("mild") + ".toml";
  fs::create_directories(fs::path(mild).parent_path());
  write(mild,
        "[follower.plant]\nfriction_nm = 0.5\njoint_offset_rad = [0, 0.002, 0, 0, 0, 0, 0]\n[twin]\nstate_delay_s = 0.002\n");
  o.out = folder("commission-mild");
  o.twin_plant = mild;
  const LadderReport within = run_ladder(o, [](const std::string&) {});
  EXPECT_TRUE(within.pass());
}

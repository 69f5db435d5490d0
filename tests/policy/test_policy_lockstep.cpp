// tether-policy in the loop (lockstep, the ONNX fixture as the model): it never moves the arm
// before an operator ACK, arms through the same REVOKED -> HOLD -> ACTIVE path as a person, and
// when its observations go stale it stops acting, the watchdog revokes, and no motion command
// leaves after the revoke.
#include <gtest/gtest.h>

#include "common/channels.hpp"
#include "services/policy/policy_node.hpp"
#include "session/lockstep_session.hpp"

namespace tether {
namespace {

class Recorder final : public Node {
 public:
  std::string service_name() const override { return "test-operator"; }
  void setup(NodeContext& ctx) override {
    ctx_ = &ctx;
    ctx.subscribe<joint_command_t>(channel::kCommand, [this](const joint_command_t& c, const ReceiveInfo&) {
      if (c.mode != joint_command_t::MODE_POSITION) return;
      ++motion;
      if (authority == authority_t::STATE_REVOKED || c.authority_state == authority_t::STATE_REVOKED) ++motion_while_revoked;
    });
    ctx.subscribe<authority_t>(channel::kAuthority, [this](const authority_t& a, const ReceiveInfo&) { authority = a.state; });
    ctx.subscribe<watchdog_event_t>(channel::kWatchdog, [this](const watchdog_event_t& e, const ReceiveInfo&) {
      transitions.push_back(std::to_string(e.from_state) + "->" + std::to_string(e.to_state));
      reasons.push_back(e.reason_text);
    });
    ctx.subscribe<device_sample_t>(channel::kDevice, [this](const device_sample_t& s, const ReceiveInfo&) {
      if (s.device_id == "policy") ++policy_samples;
    });
  }
  void ack() {
    operator_event_t e{};
    e.seq = seq_++;
    e.utime = ctx_->now_us();
    e.source = "test";
    e.kind = operator_event_t::KIND_ACK;
    ctx_->publish(channel::kOperator, e);
  }
  int64_t motion = 0, motion_while_revoked = 0, policy_samples = 0;
  int8_t authority = authority_t::STATE_REVOKED;
  std::vector<std::string> transitions, reasons;

 private:
  NodeContext* ctx_ = nullptr;
  int64_t seq_ = 0;
};

TEST(PolicyInTheLoop, ActsOnlyAfterAnAckAndIsRevokedWhenItsObservationsGoStale) {
  Config empty;
  SessionOptions o = SessionOptions::from(empty, ".", "arm7");
  o.teleop = false;
  o.authority.device_rate_hz = 20;
  o.authority.required_services.push_back("policy");
  PolicyNodeOptions po;
  po.checkpoint = std::string(TETHER_SOURCE_DIR) + "/tests/fixtures/policy";
  PolicyNode policy(po);
  Recorder rec;
  LockstepSession session(o, {&policy, &rec});
  session.start_episode(3);

  session.lockstep().run_for(2'000'000);
  EXPECT_EQ(rec.authority, +authority_t::STATE_REVOKED) << "no ACK yet";
  EXPECT_EQ(rec.motion, 0) << "a motion command before the operator granted authority";
  EXPECT_GE(rec.policy_samples, 35) << "the policy is live (20 Hz) while it waits";

  rec.ack();
  session.lockstep().run_for(1'000'000);
  ASSERT_GE(rec.transitions.size(), 2u);
  const std::string revoked = std::to_string(+authority_t::STATE_REVOKED), hold = std::to_string(+authority_t::STATE_HOLD),
                    active = std::to_string(+authority_t::STATE_ACTIVE);
  EXPECT_EQ(rec.transitions[rec.transitions.size() - 2], revoked + "->" + hold);
  EXPECT_EQ(rec.transitions.back(), hold + "->" + active);
  EXPECT_GT(rec.motion, 100) << "the policy leads once ACTIVE";
  EXPECT_EQ(rec.motion_while_revoked, 0);

  // The follower freezes: the policy's observations age, it stops acting, the watchdog revokes.
  const size_t before = rec.transitions.size();
  session.suspend_service("follower-sim");
  session.lockstep().run_for(1'500'000);
  EXPECT_GT(policy.core().counters().get("skip.stale_observation"), 0);
  ASSERT_GT(rec.transitions.size(), before);
  const std::string degraded = std::to_string(+authority_t::STATE_DEGRADED);
  // Straight to REVOKED, or through DEGRADED (sample age over the soft budget first).
  if (rec.transitions[before] == active + "->" + degraded) {
    ASSERT_GT(rec.transitions.size(), before + 1);
    EXPECT_EQ(rec.transitions[before + 1], degraded + "->" + revoked) << rec.reasons[before + 1];
  } else {
    EXPECT_EQ(rec.transitions[before], active + "->" + revoked) << rec.reasons[before];
  }
  EXPECT_EQ(rec.authority, +authority_t::STATE_REVOKED);
  const int64_t motion_at_revoke = rec.motion;
  session.lockstep().run_for(1'000'000);
  EXPECT_EQ(rec.motion, motion_at_revoke) << "motion commands after the revoke";
  EXPECT_EQ(rec.motion_while_revoked, 0);
}

}  // namespace
}  // namespace tether

// The leader arm: the calibration decodes raw encoder readings (offsets that are multiples of
// pi/2, reversed joints); the start gate refuses while leader and follower differ, ramps in at its
// rate, then tracks; a jump (an encoder wrap) goes back to the gate. In lockstep a simulated
// leader drives the follower through tether-leader and the servo's joint mode: nothing moves at
// the gate, the ramp keeps its speed, the follower tracks the leader's posture (the elbow too, no
// IK) and a joint limit holds however far the leader goes.
#include <gtest/gtest.h>

#include "common/channels.hpp"
#include "services/leader/leader_node.hpp"
#include "session/lockstep_session.hpp"

namespace tether {
namespace {

const std::string kCal = std::string(TETHER_SOURCE_DIR) + "/deploy/leader/arm7-leader.toml";
const std::vector<double> kHome = {0, 0.43, 0, 1.955, 0, 0.757, 0};

follower_state_t follower_at(const std::vector<double>& q) {
  follower_state_t s{};
  s.num_joints = static_cast<int16_t>(q.size());
  for (size_t i = 0; i < q.size(); ++i) s.joint_names.push_back("joint" + std::to_string(i + 1));
  s.position = q;
  s.velocity.assign(q.size(), 0);
  s.effort.assign(q.size(), 0);
  return s;
}

// What the leader's encoders read for joint angles q (the inverse of the calibration).
device_sample_t leader_reading(const LeaderCalibration& c, const std::vector<double>& q, bool clutch, int64_t seq, Micros t) {
  device_sample_t s{};
  s.seq = seq;
  s.trace.utime_device = s.trace.utime_acquire = t;
  s.device_id = c.leader_id;
  s.device_kind = device_sample_t::KIND_LEADER_ARM;
  s.pose = pose_t{{0, 0, 0}, {1, 0, 0, 0}};
  s.num_joints = static_cast<int16_t>(q.size());
  for (size_t i = 0; i < q.size(); ++i) s.joint_position.push_back(c.sign[i] * q[i] + c.offset_rad[i]);
  s.buttons = clutch ? int{device_sample_t::BUTTON_CLUTCH} : 0;
  s.tracking = device_sample_t::TRACKING_OK;
  s.confidence = 1;
  return s;
}

TEST(LeaderMapper, TheGateRefusesThenRampsAtItsRateThenTracks) {
  const LeaderCalibration cal = LeaderCalibration::load(kCal);
  EXPECT_EQ(cal.sign[1], -1);  // joint2 is mounted reversed
  LeaderConfig cfg;            // gate 0.3 rad, ramp 0.5 rad/s
  LeaderMapper m(cal, cfg);
  m.on_state(follower_at(kHome));
  m.on_authority(authority_t::STATE_ACTIVE, 1);
  std::vector<double> q = kHome;
  q[0] += 0.6;  // the leader's base joint 0.6 rad off the follower's
  Micros t = 0;
  int64_t seq = 0;
  auto send = [&](bool clutch = true) {
    t += 10'000;
    return *m.on_device(leader_reading(cal, q, clutch, seq++, t), t);
  };
  joint_target_t jt = send(false);
  EXPECT_EQ(jt.gate, +joint_target_t::GATE_RELEASED);
  jt = send();
  EXPECT_EQ(jt.gate, +joint_target_t::GATE_WAITING);
  EXPECT_FALSE(jt.engaged);
  EXPECT_NEAR(jt.max_gap_rad, 0.6, 1e-9);
  EXPECT_NEAR(jt.position[0], kHome[0], 1e-12) << "at the gate the target is the follower's posture";
  EXPECT_NE(m.last_refusal().find("differ by 0.60 rad"), std::string::npos) << m.last_refusal();
  q[0] = kHome[0] + 0.25;  // the operator brings the leader within the gate
  jt = send();
  EXPECT_EQ(jt.gate, +joint_target_t::GATE_RAMPING);
  EXPECT_TRUE(jt.engaged);
  double prev = jt.position[0];
  int ramp_samples = 1;
  while (jt.gate == joint_target_t::GATE_RAMPING && ramp_samples < 1000) {
    jt = send();
    EXPECT_LE(jt.position[0] - prev, 0.5 * 0.01 + 1e-12) << "ramp faster than 0.5 rad/s";
    prev = jt.position[0];
    ++ramp_samples;
  }
  EXPECT_EQ(jt.gate, +joint_target_t::GATE_TRACKING);
  EXPECT_NEAR(ramp_samples, 0.25 / 0.005, 3) << "0.25 rad at 0.005 rad per 10 ms sample";
  // Tracking: the target is the leader's posture; the reversed joint2 decodes the right way.
  q[1] = kHome[1] + 0.1;
  jt = send();
  EXPECT_NEAR(jt.position[1], kHome[1] + 0.1, 1e-9);
  EXPECT_NEAR(jt.position[0], kHome[0] + 0.25, 1e-9);
  // An encoder wrap (a joint jumps by 2 pi / 4 in one sample): back to the gate, nothing follows it.
  q[3] += M_PI / 2;
  jt = send();
  EXPECT_EQ(jt.gate, +joint_target_t::GATE_WAITING);
  EXPECT_FALSE(jt.engaged);
  EXPECT_NE(m.last_refusal().find("jumped"), std::string::npos) << m.last_refusal();
}

// A simulated leader arm: joint angles from a script, read through the calibration's encoders.
struct SimLeader final : Node {
  SimLeader(LeaderCalibration c, std::function<std::vector<double>(double)> q, std::function<int32_t(double)> buttons)
      : cal(std::move(c)), q_of(std::move(q)), buttons_of(std::move(buttons)) {}
  std::string service_name() const override { return "leader-sim"; }
  void setup(NodeContext& ctx) override {
    start = ctx.now_us();
    ctx.add_timer("leader", 10'000, [this, &ctx](Micros now) {
      const double t = to_seconds(now - start);
      device_sample_t s = leader_reading(cal, q_of(t), false, seq++, now);
      s.buttons = buttons_of(t);
      ctx.publish(channel::kDevice, s);
    });
  }
  LeaderCalibration cal;
  std::function<std::vector<double>(double)> q_of;
  std::function<int32_t(double)> buttons_of;
  Micros start = 0;
  int64_t seq = 0;
};

struct Watch final : Node {
  std::string service_name() const override { return "watch"; }
  void setup(NodeContext& ctx) override {
    ctx.subscribe<follower_state_t>(
        channel::kState, [this](const follower_state_t& s, const ReceiveInfo& i) { q.emplace_back(i.now_us, s.position); });
    ctx.subscribe<joint_target_t>(channel::kJointTarget, [this](const joint_target_t& t, const ReceiveInfo&) {
      if (gates.empty() || gates.back() != t.gate) gates.push_back(t.gate);
    });
  }
  std::vector<double> at(Micros t) const {
    std::vector<double> p = q.front().second;
    for (const auto& [u, x] : q)
      if (u <= t) p = x;
    return p;
  }
  std::vector<std::pair<Micros, std::vector<double>>> q;
  std::vector<int8_t> gates;
};

TEST(LeaderLoop, ALeaderDrivesTheFollowerThroughTheGateTheRampAndTheServosLimits) {
  const LeaderCalibration cal = LeaderCalibration::load(kCal);
  // 0.5 s ACK; 1.0 s the engage switch is held; the leader starts 0.6 rad off on joint1 and is
  // brought in line from 2 s to 3 s; then the elbow (joint4) swings 0.5 rad and back in 2 s, and at 6 s
  // the leader bends joint4 past the follower's limit (2.094 rad); at 8 s the switch is let go.
  auto q_of = [](double t) {
    std::vector<double> q = kHome;
    q[0] = t < 2 ? 0.6 : t < 3 ? 0.6 - 0.4 * (t - 2) : 0.2;
    if (t >= 4 && t < 6) q[3] = kHome[3] - 0.25 * (1 - std::cos(M_PI * (t - 4)));  // down to 0.5 rad below home and back
    if (t >= 6) q[3] = std::min(kHome[3] + 0.5 * (t - 6), 2.5);
    return q;
  };
  auto buttons = [](double t) {
    int32_t b = 0;
    if (t >= 0.5 && t < 0.6) b |= device_sample_t::BUTTON_ACK;
    if (t >= 1.0 && t < 8.0) b |= device_sample_t::BUTTON_CLUTCH;
    return b;
  };
  SimLeader leader(cal, q_of, buttons);
  LeaderNode node(cal, LeaderConfig{});
  Watch watch;
  Config cfg;
  SessionOptions so = SessionOptions::from(cfg, ".", "arm7");
  so.teleop = false;
  LockstepSession session(so, {&leader, &node, &watch});
  auto& ls = session.lockstep();
  const Micros t0 = ls.now_us();
  ls.run_for(9'000'000);
  auto at = [&](double t) { return watch.at(t0 + from_seconds(t)); };
  const std::vector<int8_t> want = {joint_target_t::GATE_RELEASED, joint_target_t::GATE_WAITING, joint_target_t::GATE_RAMPING,
                                    joint_target_t::GATE_TRACKING, joint_target_t::GATE_RELEASED};
  EXPECT_EQ(watch.gates, want);
  // At the gate (1.0 to 2.5 s: the gap is over 0.3 rad until 2.75 s) the follower does not move.
  double gate_motion = 0;
  for (const auto& [u, x] : watch.q)
    if (u >= t0 + from_seconds(1.0) && u <= t0 + from_seconds(2.5))
      for (size_t j = 0; j < x.size(); ++j) gate_motion = std::max(gate_motion, std::abs(x[j] - kHome[j]));
  EXPECT_LT(gate_motion, 0.003);
  // The ramp keeps the follower's base joint at or under the ramp speed (0.5 rad/s) plus the
  // leader's own motion; it then reaches the leader.
  double vmax = 0;
  for (size_t k = 1; k < watch.q.size(); ++k) {
    const double dt = to_seconds(watch.q[k].first - watch.q[k - 1].first);
    if (dt > 0 && watch.q[k].first < t0 + from_seconds(4))
      vmax = std::max(vmax, std::abs(watch.q[k].second[0] - watch.q[k - 1].second[0]) / dt);
  }
  EXPECT_LT(vmax, 0.6);
  EXPECT_NEAR(at(3.9)[0], 0.2, 0.01);
  // Tracking the elbow's swing (the leader's posture, no IK): at the turn (standing still) within
  // 0.02 rad; at full speed (0.79 rad/s) the loop's lag, about 70 ms, is under 0.08 rad.
  EXPECT_NEAR(at(5.0)[3], q_of(5.0)[3], 0.02);
  for (double t : {4.5, 5.5}) EXPECT_NEAR(at(t)[3], q_of(t)[3], 0.08) << "t = " << t;
  // The leader bends past the limit: the follower stops at it.
  double q4max = 0;
  for (const auto& [u, x] : watch.q) q4max = std::max(q4max, x[3]);
  EXPECT_LE(q4max, 2.094 + 1e-3);
  EXPECT_GT(q4max, 2.0);
  // Let go at 8 s: it holds.
  EXPECT_LT(std::abs(at(9.0)[3] - at(8.2)[3]), 0.003);
  std::printf(
      "figures: gate motion %.4f rad; ramp peak %.3f rad/s; elbow error %.4f (4.5 s, 0.79 rad/s), %.4f (5.0 s, turn), "
      "%.4f rad (5.5 s); joint4 peak %.4f rad (limit 2.094)\n",
      gate_motion, vmax, std::abs(at(4.5)[3] - q_of(4.5)[3]), std::abs(at(5.0)[3] - q_of(5.0)[3]),
      std::abs(at(5.5)[3] - q_of(5.5)[3]), q4max);
}

}  // namespace
}  // namespace tether

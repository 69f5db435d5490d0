// The hand loop in lockstep, the same node code as the processes: device-sim's tracked hand
// (TETHER_DEVICE + TETHER_HAND) -> tether-authority -> tether-retarget -> TETHER_HAND_TARGET,
// with tether-logger recording. Occluded fingers, a lost hand and a silent device hold the
// hand exactly (no continued closing), and the recorded episode carries the human input, the
// target and its error.
#include <gtest/gtest.h>
#include <lcm/lcm-cpp.hpp>

#include <filesystem>
#include <unistd.h>

#include "common/channels.hpp"
#include "common/runtime.hpp"
#include "services/authority/authority_node.hpp"
#include "services/device_sim/device_sim_node.hpp"
#include "services/logger/logger_node.hpp"
#include "services/hand_sim/hand_sim_node.hpp"
#include "services/retarget/retarget_node.hpp"
#include "tools/hand_report/hand_report.hpp"

using namespace tether;
namespace fs = std::filesystem;

namespace {

struct Seen {
  Micros t;
  hand_target_t target;
};

struct Watch final : Node {
  std::string service_name() const override { return "watch"; }
  void setup(NodeContext& ctx) override {
    ctx.subscribe<hand_target_t>(channel::kHandTarget, [this](const hand_target_t& t, const ReceiveInfo& i) {
      targets.push_back({i.now_us, t});
    });
    ctx.subscribe<authority_t>(channel::kAuthority, [this](const authority_t& a, const ReceiveInfo&) {
      if (states.empty() || states.back() != a.state) states.push_back(a.state);
    });
    ctx.subscribe<hand_sample_t>(channel::kHand, [this](const hand_sample_t&, const ReceiveInfo& i) {
      ++hand_samples;
      last_hand_us = i.now_us;
    });
  }
  std::vector<Seen> targets;
  std::vector<int8_t> states;
  int hand_samples = 0;
  Micros last_hand_us = 0;
};

struct Episode final : Node {
  std::string service_name() const override { return "episode"; }
  void setup(NodeContext& ctx) override {
    const Micros t0 = ctx.now_us();
    ctx.add_timer("episode", 100'000, [this, &ctx, t0](Micros now) {
      episode_event_t e{};
      e.utime = now;
      e.episode_id = "ep000000";
      if (!started && now - t0 >= 200'000) {
        e.seq = seq++;
        e.kind = episode_event_t::KIND_START;
        ctx.publish(channel::kEpisode, e);
        started = true;
      } else if (started && !stopped && now - t0 >= stop_after_us) {
        e.seq = seq++;
        e.kind = episode_event_t::KIND_STOP;
        e.outcome = episode_event_t::OUTCOME_SUCCESS;
        ctx.publish(channel::kEpisode, e);
        stopped = true;
      }
    });
  }
  Micros stop_after_us = 0;
  bool started = false, stopped = false;
  int64_t seq = 0;
};

std::string src(const std::string& rel) {
  return std::string(TETHER_SOURCE_DIR) + "/" + rel;
}

struct Rig {
  DeviceSimOptions dev;
  RetargetNodeConfig rc;
  Rig() {
    dev.source = "hand";
    dev.scene_calibration = false;
    dev.hand.motion.hold_s = 1.0;  // open until 1 s (authority comes up), then close to a fist by 1.8 s
    rc.hand = src("sim/models/hand16/hand16.toml");
  }
  // Runs for duration_s; `during` is called every 10 ms with the lockstep and the time since start.
  void run(double duration_s, const std::function<void(Lockstep&, DeviceSimNode&, double)>& during = {}) {
    DeviceSimNode device(dev);
    AuthorityNode authority(AuthorityConfig{});
    RetargetNode retarget(rc);
    Lockstep ls;
    ls.add(device);
    ls.add(authority);
    ls.add(retarget);
    ls.add(watch);
    const Micros t0 = ls.now_us();
    for (double t = 0; t < duration_s; t += 0.01) {
      if (during) during(ls, device, t);
      ls.run_until(t0 + from_seconds(t + 0.01));
    }
    start_us = t0;
    counters_solved = retarget.core().counters().solved;
  }
  double since(Micros t) const { return to_seconds(t - start_us); }
  Watch watch;
  Micros start_us = 0;
  int64_t counters_solved = 0;
};

bool within_limits(const HandModel& h, const hand_target_t& t) {
  for (int j = 0; j < h.num_joints(); ++j)
    if (t.position[j] < h.joint_limits()[j].lower - 1e-9 || t.position[j] > h.joint_limits()[j].upper + 1e-9) return false;
  return true;
}

double feature(const hand_target_t& t, const std::string& name) {
  for (size_t k = 0; k < t.feature_names.size(); ++k)
    if (t.feature_names[k] == name) return t.feature_error[k];
  return -2;
}

}  // namespace

TEST(RetargetLoop, FollowsTheHandThroughThePoseSuiteInsideTheLimitsAndWithoutSelfCollision) {
  Rig rig;
  rig.dev.hand.motion.hold_s = 0.4;
  rig.run(11.5);
  const HandModel hand = HandModel::load(rig.rc.hand);
  const std::vector<int8_t> want = {authority_t::STATE_REVOKED, authority_t::STATE_HOLD, authority_t::STATE_ACTIVE};
  EXPECT_EQ(rig.watch.states, want);
  ASSERT_GT(rig.watch.targets.size(), 900u);
  EXPECT_GE(rig.watch.targets.size(), static_cast<size_t>(rig.watch.hand_samples)) << "every hand sample is answered";
  int tracking = 0;
  double tip_sum = 0, pinch_at_pinch = -1;
  for (const auto& s : rig.watch.targets) {
    EXPECT_TRUE(within_limits(hand, s.target));
    EXPECT_GE(s.target.min_self_distance_m, 0.0);
    if (s.target.hold != hand_target_t::HOLD_NONE) continue;
    ++tracking;
    for (const char* f : {"tip_thumb", "tip_index", "tip_middle", "tip_ring"}) tip_sum += feature(s.target, f) / 4;
    // The pinch is held from 3.6 s to 4.0 s (the fourth pose of the script).
    const double t = rig.since(s.t);
    if (t > 3.9 && t < 4.0) pinch_at_pinch = feature(s.target, "pinch_index");
  }
  EXPECT_GT(tracking, 900);
  const double tip_mean = tip_sum / tracking;
  std::printf("loop: %d targets tracking, fingertip error mean %.1f mm, index pinch error at the pinch %.1f mm\n", tracking,
              1e3 * tip_mean, 1e3 * pinch_at_pinch);
  EXPECT_LT(tip_mean, 0.015);
  EXPECT_GE(pinch_at_pinch, 0.0);
  EXPECT_LT(pinch_at_pinch, 0.008);
}

TEST(RetargetLoop, AnOccludedFingerIsHeldWhileTheHandClosesAndCatchesUpAfter) {
  Rig rig;
  rig.dev.hand.occluded_fingers = {1};  // the index, 1.2 s to 1.6 s: while the hand closes
  rig.dev.hand.occlude_start_s = 1.2;
  rig.dev.hand.occlude_duration_s = 0.4;
  rig.run(2.6);
  const HandModel hand = HandModel::load(rig.rc.hand);
  const int index = hand.finger_index("index"), middle = hand.finger_index("middle");
  const hand_target_t* first_held = nullptr;
  const hand_target_t* last_held = nullptr;
  for (const auto& s : rig.watch.targets) {
    if (s.target.hold != hand_target_t::HOLD_FINGERS) continue;
    EXPECT_EQ(s.target.fingers_held, 1 << index);
    if (!first_held) first_held = &s.target;
    last_held = &s.target;
    for (int j : hand.fingers()[index].joints)
      EXPECT_EQ(s.target.position[j], first_held->position[j]) << "the occluded index moved";
    EXPECT_EQ(feature(s.target, "tip_index"), -1.0);
  }
  ASSERT_TRUE(first_held);
  double middle_moved = 0;
  for (int j : hand.fingers()[middle].joints)
    middle_moved = std::max(middle_moved, std::abs(last_held->position[j] - first_held->position[j]));
  EXPECT_GT(middle_moved, 0.3) << "the visible fingers kept closing";
  // After the occlusion the index catches up with the fist.
  const hand_target_t& end = rig.watch.targets.back().target;
  EXPECT_EQ(end.hold, +hand_target_t::HOLD_NONE);
  const int index_pip = hand.fingers()[index].joints[2];
  EXPECT_GT(end.position[index_pip] - first_held->position[index_pip], 0.5);
  // One finger hidden lowers the whole-hand confidence but keeps authority (the mean stays over 0.6).
  EXPECT_EQ(rig.watch.states.back(), +authority_t::STATE_ACTIVE);
}

TEST(RetargetLoop, ASilentDeviceHoldsTheHandWhereItWasAndNothingMovesAfter) {
  Rig rig;
  Micros silent_at = 0;
  rig.run(3.0, [&](Lockstep& ls, DeviceSimNode& device, double t) {
    if (t >= 1.4 && !silent_at) {  // mid-closing: the device process hangs
      ls.suspend(device);
      silent_at = ls.now_us();
    }
  });
  ASSERT_GT(silent_at, 0);
  const hand_target_t* last_live = nullptr;
  int stale = 0;
  for (const auto& s : rig.watch.targets) {
    if (s.t <= rig.watch.last_hand_us) {
      last_live = &s.target;
      continue;
    }
    ASSERT_TRUE(last_live);
    EXPECT_EQ(s.target.position, last_live->position) << "a held hand moved at " << rig.since(s.t) << " s";
    EXPECT_NE(s.target.hold, +hand_target_t::HOLD_NONE);
    stale += s.target.hold == hand_target_t::HOLD_STALE;
  }
  ASSERT_TRUE(last_live);
  EXPECT_EQ(last_live->hold, +hand_target_t::HOLD_NONE) << "it was tracking when the input stopped";
  EXPECT_GT(stale, 30) << "the hold is republished while the input is silent (30 Hz for 1.5 s)";
  EXPECT_EQ(rig.watch.states.back(), +authority_t::STATE_REVOKED) << "the watchdog revokes a silent device too";
}

TEST(RetargetLoop, ALostHandIsHeldRevokedAndResumesOnlyAfterTheOperatorAcks) {
  Rig rig;
  rig.dev.hand.lost_start_s = 1.3;
  rig.dev.hand.lost_duration_s = 0.5;
  rig.run(3.5);
  const hand_target_t* before = nullptr;
  bool held_during = false, moved_after = false;
  for (const auto& s : rig.watch.targets) {
    const double t = rig.since(s.t);
    if (t < 1.3) {
      before = &s.target;
      continue;
    }
    if (t < 1.8) {
      ASSERT_TRUE(before);
      EXPECT_EQ(s.target.position, before->position) << "moved while lost at " << t;
      held_during = held_during || s.target.hold == hand_target_t::HOLD_LOST;
    } else if (s.target.hold == hand_target_t::HOLD_NONE && s.target.position != before->position) {
      moved_after = true;
    }
  }
  EXPECT_TRUE(held_during);
  EXPECT_TRUE(moved_after) << "after the loss, ACK and clutch, the hand tracks again";
  const std::vector<int8_t> want = {authority_t::STATE_REVOKED, authority_t::STATE_HOLD, authority_t::STATE_ACTIVE,
                                    authority_t::STATE_REVOKED, authority_t::STATE_HOLD, authority_t::STATE_ACTIVE};
  EXPECT_EQ(rig.watch.states, want);
}

TEST(RetargetLoop, TheLoggedEpisodeCarriesTheHumanInputTheTargetAndItsError) {
  const std::string dir = "/tmp/tether_retarget_log_" + std::to_string(getpid());
  fs::remove_all(dir);
  Rig rig;
  rig.dev.hand.motion.hold_s = 0.4;
  LoggerOptions lo;
  lo.out_dir = dir;
  lo.session_id = "hand";
  {
    LoggerNode logger(lo);
    Episode episode;
    episode.stop_after_us = 5'000'000;
    DeviceSimNode device(rig.dev);
    AuthorityNode authority(AuthorityConfig{});
    RetargetNode retarget(rig.rc);
    Lockstep ls;
    ls.add(logger);
    ls.add(episode);
    ls.add(device);
    ls.add(authority);
    ls.add(retarget);
    ls.run_for(5'300'000);
    logger.sync();
    ls.shutdown();
  }
  const std::string log = dir + "/hand/ep000000.lcmlog";
  ASSERT_TRUE(fs::exists(log)) << log;
  const RetargetReport r = retarget_report(log, rig.rc.hand);
  std::printf("%s", format_report(r).c_str());
  EXPECT_GT(r.hand_samples, 400);
  EXPECT_GE(r.targets, r.hand_samples);
  EXPECT_GT(r.holds.count("tracking") ? r.holds.at("tracking") : 0, 300);
  EXPECT_EQ(r.limit_violations, 0);
  EXPECT_GE(r.min_self_distance_m, 0.0);
  ASSERT_EQ(r.features.size(), 8u);
  for (const auto& f : r.features) {
    EXPECT_GT(f.measured, 300) << f.name;
    EXPECT_GT(f.max_m, 0.0) << f.name;
  }
  // The human input is there to recompute from: the keypoints of every TETHER_HAND event decode.
  lcm::LogFile lf(log, "r");
  int keypoint_samples = 0;
  while (const lcm::LogEvent* e = lf.readNextEvent()) {
    if (e->channel != channel::kHand) continue;
    hand_sample_t s;
    ASSERT_FALSE(decode_only(e->data, static_cast<size_t>(e->datalen), s));  // a sealed log: the inner sample
    keypoint_samples += s.num_keypoints == 21 && s.keypoint_confidence.size() == 21;
  }
  EXPECT_EQ(keypoint_samples, r.hand_samples);
  fs::remove_all(dir);
}

TEST(RetargetLoop, AGloveDrivesTheHandThroughItsUsersCalibration) {
  Rig rig;
  rig.dev.hand.form = "glove";
  rig.dev.hand.glove_calibration = src("deploy/hand/glove-operator-a.toml");
  rig.dev.hand.motion.hold_s = 0.4;
  rig.rc.glove_calibration = rig.dev.hand.glove_calibration;
  rig.run(5.0);
  int tracking = 0;
  double pinch_at_pinch = -1;
  for (const auto& s : rig.watch.targets) {
    if (s.target.hold != hand_target_t::HOLD_NONE) continue;
    ++tracking;
    const double t = rig.since(s.t);
    if (t > 3.9 && t < 4.0) pinch_at_pinch = feature(s.target, "pinch_index");
  }
  EXPECT_GT(tracking, 350);
  EXPECT_GE(pinch_at_pinch, 0.0);
  EXPECT_LT(pinch_at_pinch, 0.008) << "the glove's pinch (its user's hand, its DIP from the PIP) is the robot's pinch";
}

TEST(RetargetLoop, FourHiddenFingersDegradeAuthorityThroughTheWatchdogAndAreHeld) {
  Rig rig;
  // Index to little hidden from 1.2 s to 1.6 s: 12 of 21 points at confidence 0.1, the mean
  // (0.46) under the soft floor (0.6) and over the hard one (0.3).
  rig.dev.hand.occluded_fingers = {1, 2, 3, 4};
  rig.dev.hand.occlude_start_s = 1.2;
  rig.dev.hand.occlude_duration_s = 0.4;
  rig.run(2.6);
  const std::vector<int8_t> want = {authority_t::STATE_REVOKED, authority_t::STATE_HOLD, authority_t::STATE_ACTIVE,
                                    authority_t::STATE_DEGRADED, authority_t::STATE_ACTIVE};
  EXPECT_EQ(rig.watch.states, want);
  const HandModel hand = HandModel::load(rig.rc.hand);
  const int thumb = hand.finger_index("thumb");
  int held = 0;
  for (const auto& s : rig.watch.targets)
    if (s.target.hold == hand_target_t::HOLD_FINGERS) {
      ++held;
      EXPECT_EQ(s.target.fingers_held, ((1 << hand.fingers().size()) - 1) & ~(1 << thumb)) << "every finger but the thumb";
    }
  EXPECT_GT(held, 30);
}

TEST(RetargetLoop, TheSimulatedHandFollowsTheTargetsAndNeverPenetratesItself) {
  DeviceSimOptions dev;
  dev.source = "hand";
  dev.scene_calibration = false;
  dev.hand.noise_m = 0;  // a still target at the held pinch (with noise it jitters frame to frame)
  RetargetNodeConfig rc;
  rc.hand = src("sim/models/hand16/hand16.toml");
  HandSimNodeConfig hc;
  hc.sim.mjcf = src("sim/models/hand16/hand16.xml");
  DeviceSimNode device(dev);
  AuthorityNode authority(AuthorityConfig{});
  RetargetNode retarget(rc);
  HandSimNode hand_sim(hc);
  struct States final : Node {
    std::string service_name() const override { return "states"; }
    void setup(NodeContext& ctx) override {
      ctx.subscribe<follower_state_t>(channel::kHandState, [this](const follower_state_t& s, const ReceiveInfo& i) {
        seen.push_back({i.now_us, s});
      });
      ctx.subscribe<hand_target_t>(channel::kHandTarget, [this](const hand_target_t& t, const ReceiveInfo&) { last_target = t; });
    }
    std::vector<std::pair<Micros, follower_state_t>> seen;
    hand_target_t last_target{};
  } states;
  Lockstep ls;
  ls.add(device);
  ls.add(authority);
  ls.add(retarget);
  ls.add(hand_sim);
  ls.add(states);
  const Micros t0 = ls.now_us();
  // Through open, fist, open and into the pinch (held 3.6-4.0 s), then the device goes silent.
  ls.run_until(t0 + from_seconds(3.95));
  const hand_target_t at_pinch = states.last_target;
  ASSERT_EQ(at_pinch.hold, +hand_target_t::HOLD_NONE);
  const follower_state_t& s = states.seen.back().second;
  EXPECT_EQ(s.mode, +follower_state_t::MODE_FOLLOWING);
  double worst = 0;
  for (size_t j = 0; j < s.position.size(); ++j)
    for (size_t k = 0; k < at_pinch.joint_names.size(); ++k)
      if (at_pinch.joint_names[k] == s.joint_names[j]) {
        worst = std::max(worst, std::abs(s.position[j] - at_pinch.position[k]));
      }
  std::printf(
      "hand sim: worst joint error against the held pinch target %.4f rad; %lld physics steps with a penetration, deepest %.2f "
      "mm (%s)\n",
      worst, static_cast<long long>(hand_sim.sim().penetration_steps()), 1e3 * hand_sim.sim().deepest_penetration_m(),
      hand_sim.sim().deepest_pair().c_str());
  EXPECT_LT(worst, 0.01) << "the simulated hand reaches the target (dips included, through the model's couplings)";
  // The device goes silent: the retargeter holds (its stale targets keep the same joints), and
  // the simulated hand stays where it was.
  const follower_state_t before = s;
  ls.suspend(device);
  ls.run_until(t0 + from_seconds(5.0));
  EXPECT_EQ(states.last_target.hold, +hand_target_t::HOLD_STALE);
  EXPECT_EQ(states.last_target.position, at_pinch.position);
  const follower_state_t& held = states.seen.back().second;
  double drift = 0;
  for (size_t j = 0; j < held.position.size(); ++j) drift = std::max(drift, std::abs(held.position[j] - before.position[j]));
  EXPECT_LT(drift, 0.005) << "a silent input leaves the simulated hand where it was";
  // And with no target at all (the retargeter gone too) the simulator says it is holding.
  ls.suspend(retarget);
  ls.run_until(t0 + from_seconds(5.5));
  EXPECT_EQ(states.seen.back().second.mode, +follower_state_t::MODE_HOLD_STALE);
  // Every target keeps 1 mm between links; the simulated hand lags its targets by a few ms and
  // may brush two fingertips in a fast transition, never deeper than that margin.
  EXPECT_LT(hand_sim.sim().deepest_penetration_m(), 0.001) << hand_sim.sim().deepest_pair();
  EXPECT_LT(hand_sim.sim().penetration_steps(), 100) << "physics steps (1 ms) with fingers in each other";
  EXPECT_EQ(hand_sim.sim().unknown_joints(), 0);
}

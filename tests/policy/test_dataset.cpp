// tether-dataset's timeline and splits on a hand-made episode log: frames hold the newest
// message stamped at or before them (never the future), clutch-open periods are states (engaged
// false, held target), and splits are by episode and condition with eval chosen blind to outcome.
#include <gtest/gtest.h>
#include <lcm/lcm-cpp.hpp>

#include <filesystem>
#include <fstream>
#include <set>

#include "common/channels.hpp"
#include "common/decode.hpp"
#include "common/frames.hpp"
#include "tools/dataset/dataset.hpp"

namespace tether {
namespace {

template <class Msg>
void put(lcm::LogFile& log, const char* channel, const Msg& m, Micros t) {
  std::vector<uint8_t> buf;
  encode_into(m, buf);
  lcm::LogEvent e{};
  e.timestamp = t;
  e.channel = channel;
  e.datalen = static_cast<int32_t>(buf.size());
  e.data = buf.data();
  log.writeEvent(&e);
}

Eigen::Isometry3d down_at(double x) {
  Eigen::Isometry3d T(Eigen::AngleAxisd(M_PI, Eigen::Vector3d::UnitX()));
  T.translation() = Eigen::Vector3d(x, 0.05, 0.2);
  return T;
}

// 3 s: REVOKED until 0.5 s, ACTIVE, the clutch released 2.0-2.3 s (HOLD), ACTIVE to the end.
// The TCP moves 0.1 m/s in x; each target is 2 cm ahead of the TCP *at the target's stamp*, and
// its y encodes that stamp, so a test can tell which target a frame used.
std::string write_episode(const std::filesystem::path& dir) {
  const std::string path = (dir / "ep000000.lcmlog").string();
  lcm::LogFile log(path, "w");
  episode_event_t ev{};
  ev.kind = episode_event_t::KIND_START;
  ev.episode_id = "ep000000";
  ev.seed = 42;
  put(log, channel::kEpisode, ev, 0);
  const auto engaged_at = [](Micros t) { return t >= 500'000 && !(t >= 2'000'000 && t < 2'300'000); };
  int64_t seq = 0;
  for (Micros t = 0; t <= 3'000'000; t += 1000) {
    if (t % 10'000 == 0) {  // 100 Hz state
      follower_state_t s{};
      s.seq = seq++;
      s.trace.utime_state = t;
      s.num_joints = 7;
      s.joint_names.assign(7, "j");
      s.position.assign(7, 0.0);
      s.velocity.assign(7, 0.0);
      s.effort.assign(7, 0.0);
      s.gripper_opening = 1;
      s.tcp_pose = to_pose(down_at(0.4 + 0.1 * to_seconds(t)));
      put(log, channel::kState, s, t);
    }
    if (t % 20'000 == 5000) {  // 50 Hz task, out of phase with the state
      task_state_t k{};
      k.seq = seq++;
      k.trace.utime_state = t;
      k.seed = 42;
      k.object_pose = to_pose(Eigen::Isometry3d(Eigen::Translation3d(0.45, 0.1, 0.02)));
      k.goal_pose = identity_pose();
      k.success = t >= 2'800'000;
      put(log, channel::kTask, k, t);
    }
    if (t % 11'000 == 3000) {  // ~90 Hz target
      target_t g{};
      g.seq = seq++;
      g.trace.utime_mapped = t;
      Eigen::Isometry3d p = down_at(0.4 + 0.1 * to_seconds(t) + 0.02);
      p.translation().y() = 0.05 + to_seconds(t) / 100;  // the stamp, readable back
      g.tcp_target = to_pose(p);
      g.tcp_target_raw = g.tcp_target;
      g.gripper_opening = t > 1'500'000 ? 0.0 : 1.0;
      g.clutch_engaged = engaged_at(t);
      g.calibration_epoch = 1;
      put(log, channel::kTarget, g, t);
    }
    if (t % 10'000 == 7000) {  // 100 Hz authority
      authority_t a{};
      a.utime = t;
      a.state = t < 500'000 ? authority_t::STATE_REVOKED : engaged_at(t) ? authority_t::STATE_ACTIVE : authority_t::STATE_HOLD;
      put(log, channel::kAuthority, a, t);
    }
  }
  std::ofstream(dir / "ep000000.manifest.json") << R"({"episode_id": "ep000000", "outcome": "success", "failure_reason": ""})";
  return path;
}

class DatasetTimeline : public ::testing::Test {
 protected:
  void SetUp() override {
    dir = std::filesystem::temp_directory_path() / ("tether-dataset-" + std::to_string(::getpid()));
    std::filesystem::create_directories(dir);
    path = write_episode(dir);
  }
  void TearDown() override { std::filesystem::remove_all(dir); }
  std::filesystem::path dir;
  std::string path;
};

TEST_F(DatasetTimeline, FramesStartAtTheGrantAndUseOnlyThePast) {
  const RecordedEpisode ep = read_episode(path, 10);
  EXPECT_EQ(ep.seed, 42);
  EXPECT_EQ(ep.outcome, "success");
  EXPECT_EQ(ep.first_active_us, 507'000);  // the first ACTIVE authority message
  ASSERT_EQ(ep.frames.size(), 25u);        // 0.507 s .. 2.907 s every 0.1 s
  for (const auto& f : ep.frames) {
    const double t_frame = 0.507 + f.t_s;
    const double t_target = (target_from_action(f.action, f.obs.tcp).translation().y() - 0.05) * 100;
    EXPECT_LE(t_target, t_frame + 1e-9) << "a frame used a target from its future";
    EXPECT_GT(t_target, t_frame - 0.011 - 1e-9) << "a frame skipped the newest target";
    EXPECT_LE(to_seconds(f.obs.utime_state), t_frame + 1e-9);
    EXPECT_GT(to_seconds(f.obs.utime_state), t_frame - 0.010 - 1e-9);
  }
}

// Planned motion (tether-planner) inside an episode: while TETHER_PLAN says the planner leads, the
// mapper publishes no target and the newest one is the operator's last, still engaged; the
// authority stays ACTIVE (the operator holds the deadman). Those frames are not teleoperation.
TEST_F(DatasetTimeline, APlannedSegmentIsNotTeleoperationData) {
  // Rewrite the episode with a planned segment 2.4-2.8 s: no targets in it, plan status at 10 Hz.
  const std::string planned = (dir / "ep000001.lcmlog").string();
  {
    lcm::LogFile in(path, "r"), out(planned, "w");
    while (const lcm::LogEvent* e = in.readNextEvent()) {
      if (std::string(e->channel) == channel::kTarget && e->timestamp >= 2'400'000 && e->timestamp < 2'800'000) continue;
      lcm::LogEvent copy = *e;
      out.writeEvent(&copy);
    }
    for (Micros t = 2'300'000; t <= 3'000'000; t += 100'000) {
      plan_status_t p{};
      p.seq = t / 100'000;
      p.utime = t;
      p.label = "home";
      p.state = t < 2'400'000   ? plan_status_t::STATE_IDLE
                : t < 2'800'000 ? plan_status_t::STATE_EXECUTING
                                : plan_status_t::STATE_SUCCEEDED;
      put(out, channel::kPlan, p, t);
    }
  }
  const RecordedEpisode ep = read_episode(planned, 10);
  int in_plan = 0;
  for (const auto& f : ep.frames) {
    const double t = 0.507 + f.t_s;
    const bool during = t >= 2.4 && t < 2.8;
    EXPECT_EQ(f.planned, during) << "frame at " << t << " s";
    if (during) {
      ++in_plan;
      EXPECT_FALSE(f.engaged) << "a planned frame counted as teleoperation at " << t << " s";
      EXPECT_FALSE(f.step_valid);
    }
  }
  EXPECT_EQ(in_plan, 4);
  EXPECT_EQ(ep.planned_frames, 4);
}

TEST_F(DatasetTimeline, ClutchOpenFramesAreStatesNotZeroActions) {
  const RecordedEpisode ep = read_episode(path, 10);
  int disengaged = 0;
  for (const auto& f : ep.frames) {
    const double t = 0.507 + f.t_s;
    // Engaged = the newest target had the clutch engaged and the authority was ACTIVE.
    const double t_target = (target_from_action(f.action, f.obs.tcp).translation().y() - 0.05) * 100;
    const bool clutch = t_target >= 0.5 && !(t_target >= 2.0 && t_target < 2.3);
    const Micros t_us = 507'000 + static_cast<Micros>(std::lround(f.t_s * 10)) * 100'000;
    const double t_auth = to_seconds((t_us - 7000) / 10'000 * 10'000 + 7000);  // newest authority stamp
    const bool active = t_auth >= 0.5 && !(t_auth >= 2.0 && t_auth < 2.3);
    const bool want = clutch && active;
    if (f.engaged != want) ADD_FAILURE() << "frame at " << t << " s engaged=" << f.engaged;
    if (!f.engaged) {
      ++disengaged;
      EXPECT_GT(std::abs(f.action.dpos.x()), 0.005) << "the held target relative to the TCP, not a zero action";
    }
  }
  EXPECT_GE(disengaged, 3);
  EXPECT_TRUE(ep.frames.back().success);
  EXPECT_FALSE(ep.frames.front().success);
  EXPECT_EQ(placement_condition(ep.cube_start, 0.5, 0.08), "near_left");
}

// target_ahead labels: element j is frame k+j's recorded target, relative to frame k's TCP (not
// to frame k+j's), with the gripper commanded two frames later; past the end the last repeats.
TEST_F(DatasetTimeline, TargetAheadLabelsAreTheNextTargetsRelativeToThisTcp) {
  const RecordedEpisode ep = read_episode(path, 10);
  ASSERT_EQ(ep.frames.size(), 25u);
  const auto target_of = [&](size_t i) { return target_from_action(ep.frames[i].action, ep.frames[i].obs.tcp); };
  for (size_t k : {size_t{3}, size_t{10}, size_t{22}}) {
    const auto chunk = target_ahead_chunk(ep, k, 4, 2);
    ASSERT_EQ(chunk.size(), 4u);
    EXPECT_NEAR((chunk[0].dpos - ep.frames[k].action.dpos).norm(), 0, 1e-12) << "element 0 is the tcp_delta action";
    for (size_t j = 0; j < 4; ++j) {
      const size_t at = std::min(k + j, ep.frames.size() - 1);
      const Eigen::Isometry3d label = target_from_action(chunk[j], ep.frames[k].obs.tcp);
      EXPECT_NEAR((label.translation() - target_of(at).translation()).norm(), 0, 1e-12) << "k " << k << " j " << j;
      EXPECT_NEAR(Eigen::AngleAxisd(label.linear() * target_of(at).linear().transpose()).angle(), 0, 1e-9);
      EXPECT_EQ(chunk[j].gripper, ep.frames[std::min(k + j + 2, ep.frames.size() - 1)].action.gripper);
    }
    // The TCP moves 1 cm per frame here, so a label relative to frame k+j's TCP would be 1 cm short per step.
    if (k + 3 < ep.frames.size()) {
      EXPECT_NEAR(chunk[3].dpos.x() - chunk[0].dpos.x(), 0.03, 0.002);
    }
  }
}

TEST_F(DatasetTimeline, UnreadableOrIncompleteLogsSayWhy) {
  EXPECT_THROW(read_episode((dir / "nope.lcmlog").string(), 10), std::runtime_error);
  const std::string empty = (dir / "ep000001.lcmlog").string();
  { lcm::LogFile log(empty, "w"); }
  try {
    read_episode(empty, 10);
    FAIL() << "no exception";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("needs TETHER_STATE, TETHER_TASK and TETHER_TARGET"), std::string::npos) << e.what();
  }
}

TEST(DatasetSplits, ByEpisodeAndConditionWithEvalBlindToOutcome) {
  std::vector<EpisodeEntry> entries;
  const char* conditions[] = {"near_left", "near_right", "far_left", "far_right"};
  for (int i = 0; i < 40; ++i) {
    EpisodeEntry e;
    e.id = "ep" + std::to_string(i);
    e.seed = 100 + i;
    e.condition = conditions[i % 4];
    e.outcome = i % 7 == 0 ? "failure" : "success";
    if (i == 5) e.excluded_reason = "audit blocker: gap:TETHER_STATE";
    entries.push_back(e);
  }
  ExperimentCard card;
  card.eval_episodes = 8;
  card.valid_fraction = 0.25;
  assign_splits(entries, card);
  std::map<std::string, std::map<std::string, int>> count;  // split -> condition -> n
  for (const auto& e : entries) {
    ++count[e.split][e.condition];
    if (e.id == "ep5") {
      EXPECT_EQ(e.split, "excluded");
    }
    if (e.outcome == "failure") {
      EXPECT_TRUE(e.split == "eval" || e.split == "failures") << e.id << " (a failure) went to " << e.split;
    }
  }
  for (const char* c : conditions) {
    EXPECT_EQ(count["eval"][c], 2) << c;
    EXPECT_GE(count["valid"][c], 1) << c;
    EXPECT_GE(count["train"][c], 4) << c;
  }
  // The same card gives the same split whatever the input order.
  std::vector<EpisodeEntry> shuffled(entries.rbegin(), entries.rend());
  for (auto& e : shuffled) e.split.clear();
  assign_splits(shuffled, card);
  for (const auto& e : shuffled)
    for (const auto& f : entries)
      if (e.id == f.id) {
        EXPECT_EQ(e.split, f.split) << e.id;
      }
}

}  // namespace
}  // namespace tether

// A card is the experiment's whole declaration: a key it does not know (a typo, a key of another
// version) is refused with the key's name rather than silently training with a default; the
// shipped cards load.
TEST(ExperimentCardFile, AnUnknownKeyIsRefusedByNameAndTheShippedCardsLoad) {
  const std::filesystem::path dir = std::filesystem::temp_directory_path() / ("tether-card-" + std::to_string(::getpid()));
  std::filesystem::create_directories(dir);
  const std::string path = (dir / "card.toml").string();
  std::ofstream(path) << "[train]\nmethod = \"adam\"\nepochz = 30\n";
  try {
    tether::ExperimentCard::load(path);
    ADD_FAILURE() << "a card with an unknown key loaded";
  } catch (const std::exception& e) {
    EXPECT_NE(std::string(e.what()).find("epochz"), std::string::npos) << e.what();
    EXPECT_EQ(std::string(e.what()).find('\n'), std::string::npos) << "one line: " << e.what();
  }
  // A deep ensemble of no networks (or of more than the 16 a card may ask for) is refused by name.
  for (const char* members : {"0", "17"}) {
    std::ofstream(path) << "[model]\nmembers = " << members << "\n";
    try {
      tether::ExperimentCard::load(path);
      ADD_FAILURE() << "model.members = " << members << " loaded";
    } catch (const std::exception& e) {
      EXPECT_NE(std::string(e.what()).find("model.members"), std::string::npos) << e.what();
    }
  }
  std::filesystem::remove_all(dir);
  for (const char* card : {"pick-place-bc.toml", "pick-place-bc-adam.toml"}) {
    const tether::ExperimentCard c = tether::ExperimentCard::load(std::string(TETHER_SOURCE_DIR) + "/deploy/policy/" + card);
    EXPECT_FALSE(c.observations.empty()) << card;
  }
}

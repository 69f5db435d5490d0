// The policy's definitions and core: features, action <-> target, the ONNX fixture through
// OpenCV dnn, checkpoint errors, and the leader behaviour (stale observations, authority,
// speed and workspace limits).
#include <gtest/gtest.h>

#include <cmath>

#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>

#include "common/frames.hpp"
#include "services/policy/policy.hpp"
#include "tools/eval/eval_stats.hpp"

namespace tether {
namespace {

const std::string kFixture = std::string(TETHER_SOURCE_DIR) + "/tests/fixtures/policy";

Eigen::Isometry3d gripper_down(double yaw, Eigen::Vector3d p) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() =
      (Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()) * Eigen::AngleAxisd(M_PI, Eigen::Vector3d::UnitX())).toRotationMatrix();
  T.translation() = p;
  return T;
}

TEST(Observation, Rot6dIsContinuousWhereTheQuaternionSignFlips) {
  // Gripper down: w ~ 0, so a tiny tilt either way flips the canonical (w >= 0) quaternion.
  Observation a, b;
  a.tcp = gripper_down(0.1, {0.5, 0, 0.2});
  b.tcp = a.tcp;
  a.tcp.linear() = a.tcp.linear() * Eigen::AngleAxisd(+0.002, Eigen::Vector3d::UnitY()).toRotationMatrix();
  b.tcp.linear() = b.tcp.linear() * Eigen::AngleAxisd(-0.002, Eigen::Vector3d::UnitY()).toRotationMatrix();
  const auto qa = field_values(a, "tcp_quat"), qb = field_values(b, "tcp_quat");
  double dq = 0;
  for (int i = 0; i < 4; ++i) dq = std::max(dq, std::abs(qa[i] - qb[i]));
  EXPECT_GT(dq, 1.0) << "the quaternion jumps (why tcp_rot6d exists)";
  const auto ra = field_values(a, "tcp_rot6d"), rb = field_values(b, "tcp_rot6d");
  for (int i = 0; i < 6; ++i) EXPECT_NEAR(ra[i], rb[i], 0.01);
}

TEST(Observation, CubeYawIsFoldedByItsSymmetry) {
  Observation o;
  o.tcp = gripper_down(0.0, {0.5, 0, 0.1});
  for (double cube_yaw : {0.3, 0.3 + M_PI / 2, 0.3 - M_PI, 0.3 + 3 * M_PI / 2}) {
    o.cube = Eigen::Isometry3d(Eigen::AngleAxisd(cube_yaw, Eigen::Vector3d::UnitZ()));
    EXPECT_NEAR(field_values(o, "cube_yaw_rel")[0], 0.3, 1e-9) << cube_yaw;
  }
  o.cube = Eigen::Isometry3d(Eigen::AngleAxisd(0.9, Eigen::Vector3d::UnitZ()));  // past pi/4: the other face is nearer
  EXPECT_NEAR(field_values(o, "cube_yaw_rel")[0], 0.9 - M_PI / 2, 1e-9);
  EXPECT_THROW(field_values(o, "cube_colour"), std::invalid_argument);
}

TEST(Observation, ActionAndTargetAreInverse) {
  const Eigen::Isometry3d tcp = gripper_down(0.2, {0.5, 0.1, 0.15});
  Eigen::Isometry3d target = gripper_down(0.35, {0.52, 0.07, 0.1});
  const Action a = action_from_target(target, 0.3, tcp);
  EXPECT_NEAR(a.dpos.z(), -0.05, 1e-12);
  EXPECT_NEAR(a.drot.norm(), 0.15, 1e-9);
  const Eigen::Isometry3d back = target_from_action(a, tcp);
  EXPECT_LT((back.matrix() - target.matrix()).cwiseAbs().maxCoeff(), 1e-9);
  EXPECT_THROW(Action::from_vector({0, 0, 0, 0, 0, std::nan(""), 1}), std::invalid_argument);
}

TEST(PolicyModel, OnnxFixtureMatchesPyTorch) {
  auto model = PolicyModel::load(kFixture);
  EXPECT_EQ(model->info().backend, "onnx");
  std::ifstream f(kFixture + "/expected.json");
  const auto j = nlohmann::json::parse(f);
  ASSERT_EQ(j["inputs"].size(), 8u);
  for (size_t i = 0; i < j["inputs"].size(); ++i) {
    const auto y = model->forward(j["inputs"][i].get<std::vector<double>>());
    const auto want = j["outputs"][i].get<std::vector<double>>();
    ASSERT_EQ(y.size(), 7u);
    for (int k = 0; k < 7; ++k) EXPECT_NEAR(y[k], want[k], 1e-5) << "sample " << i << " output " << k;
  }
}

class CheckpointErrors : public ::testing::Test {
 protected:
  void SetUp() override {
    dir = std::filesystem::temp_directory_path() / ("tether-ckpt-" + std::to_string(::getpid()));
    std::filesystem::create_directories(dir);
    std::filesystem::copy_file(kFixture + "/policy.onnx", dir / "policy.onnx", std::filesystem::copy_options::overwrite_existing);
    std::ifstream f(kFixture + "/checkpoint.json");
    good = nlohmann::json::parse(f);
  }
  void TearDown() override { std::filesystem::remove_all(dir); }
  std::string write(const nlohmann::json& j) {
    std::ofstream(dir / "checkpoint.json") << j.dump();
    return dir.string();
  }
  std::string error_of(const nlohmann::json& j) {
    try {
      PolicyModel::load(write(j));
    } catch (const std::runtime_error& e) {
      return e.what();
    }
    return "";
  }
  std::filesystem::path dir;
  nlohmann::json good;
};

TEST_F(CheckpointErrors, EachBadCheckpointIsRefusedWithItsReason) {
  EXPECT_EQ(error_of(good), "");
  auto j = good;
  j["backend"] = "tensorflow";
  EXPECT_NE(error_of(j).find("unknown backend 'tensorflow'"), std::string::npos);
  j = good;
  j["input_dim"] = 13;
  EXPECT_NE(error_of(j).find("does not match the fields"), std::string::npos);
  j = good;
  j["input_fields"][0] = "tcp_colour";
  EXPECT_NE(error_of(j).find("unknown observation field"), std::string::npos);
  j = good;
  j["normalization"]["input_std"][3] = 0.0;
  EXPECT_NE(error_of(j).find("non-positive input std"), std::string::npos);
  j = good;
  j["model_file"] = "missing.onnx";
  EXPECT_NE(error_of(j).find("missing"), std::string::npos);
  EXPECT_THROW(PolicyModel::load((dir / "nothing").string()), std::runtime_error);
}

// A model that always says the same normalized thing.
class ConstantModel final : public PolicyModel {
 public:
  explicit ConstantModel(std::vector<double> y) : y_(std::move(y)) {
    info_ = read_checkpoint_info(kFixture + "/checkpoint.json");
  }
  std::vector<double> forward(const std::vector<double>&) const override { return y_; }

 private:
  std::vector<double> y_;
};

follower_state_t state_at(Micros t, const Eigen::Isometry3d& tcp) {
  follower_state_t s{};
  s.trace.utime_state = t;
  s.num_joints = 7;
  s.position.assign(7, 0.1);
  s.velocity.assign(7, 0);
  s.effort.assign(7, 0);
  s.joint_names.assign(7, "j");
  s.gripper_opening = 1;
  s.tcp_pose = to_pose(tcp);
  return s;
}

task_state_t task_at(Micros t) {
  task_state_t k{};
  k.trace.utime_state = t;
  k.object_pose = to_pose(gripper_down(0, {0.5, 0.1, 0.02}));
  return k;
}

authority_t authority(int8_t state) {
  authority_t a{};
  a.state = state;
  a.grant_epoch = state == authority_t::STATE_ACTIVE ? 1 : 0;
  return a;
}

TEST(PolicyCore, RefusesStaleObservationsAndSaysWhy) {
  ConstantModel m({1, 0, 0, 0, 0, 0, 1});
  PolicyCore p(m, PolicyConfig{});
  EXPECT_FALSE(p.tick(1'000'000));
  EXPECT_EQ(p.counters().get("skip.no_observation"), 1);
  const Eigen::Isometry3d tcp = gripper_down(0, {0.5, 0, 0.2});
  p.on_state(state_at(1'000'000, tcp));
  p.on_task(task_at(1'000'000));
  EXPECT_TRUE(p.tick(1'050'000));   // 50 ms old: inside 60 ms
  EXPECT_FALSE(p.tick(1'070'000));  // 70 ms old
  EXPECT_EQ(p.counters().get("skip.stale_observation"), 1);
  EXPECT_NE(p.skip_reason().find("stale observation"), std::string::npos);
}

TEST(PolicyCore, LeadsOnlyWhileActiveAndStampsTheObservationTime) {
  ConstantModel m({1, 0, -1, 0, 0, 0, -1});  // +3 cm x, -3 cm z, close
  PolicyConfig cfg;
  cfg.max_speed_m_s = 100;  // not under test here
  PolicyCore p(m, cfg);
  const Eigen::Isometry3d tcp = gripper_down(0, {0.5, 0, 0.2});
  Micros t = 1'000'000;
  p.on_state(state_at(t, tcp));
  p.on_task(task_at(t));
  p.on_authority(authority(authority_t::STATE_REVOKED));
  auto out = p.tick(t + 10'000);
  ASSERT_TRUE(out);
  EXPECT_EQ(out->sample.buttons, 0) << "clutch released while REVOKED: arming needs the ACK";
  EXPECT_FALSE(out->target.clutch_engaged);
  EXPECT_NEAR((to_isometry(out->target.tcp_target).translation() - tcp.translation()).norm(), 0, 1e-12) << "asks for where it is";
  EXPECT_EQ(out->sample.trace.utime_device, t) << "the watchdog judges the observation's age";
  EXPECT_EQ(out->sample.device_id, "policy");

  p.on_authority(authority(authority_t::STATE_HOLD));
  out = p.tick(t + 20'000);
  EXPECT_EQ(out->sample.buttons, device_sample_t::BUTTON_CLUTCH) << "engages from HOLD, so HOLD -> ACTIVE";
  EXPECT_FALSE(out->target.clutch_engaged);

  p.on_authority(authority(authority_t::STATE_ACTIVE));
  out = p.tick(t + 30'000);
  EXPECT_TRUE(out->target.clutch_engaged);
  const Eigen::Vector3d d = to_isometry(out->target.tcp_target).translation() - tcp.translation();
  EXPECT_NEAR(d.x(), 0.03, 1e-9);
  EXPECT_NEAR(d.z(), -0.03, 1e-9);
  EXPECT_NEAR(out->target.gripper_opening, 0.0, 1e-12);
}

// A chunking model: call n predicts, for its step n + j, the normalized dx (10 n + j) / 100.
class CountingChunkModel final : public PolicyModel {
 public:
  explicit CountingChunkModel(int k, double decay) {
    info_ = read_checkpoint_info(kFixture + "/checkpoint.json");
    info_.card.chunk_steps = k;
    info_.card.ensemble_decay = decay;
  }
  std::vector<double> forward(const std::vector<double>&) const override {
    std::vector<double> y(static_cast<size_t>(kActionWidth * chunk_steps()), 0.0);
    for (int j = 0; j < chunk_steps(); ++j) y[static_cast<size_t>(j * kActionWidth)] = (10.0 * calls_ + j) / 100;
    ++calls_;
    return y;
  }

 private:
  mutable int calls_ = 0;
};

// Temporal ensembling: each step acts on the weighted mean of what every chunk still covering it
// predicted for it (weight exp(-decay * i), i = 0 the oldest); a chunk stops counting after its
// last step, and a reset forgets every chunk.
TEST(PolicyCore, ChunksAreExecutedAsTheirTemporalEnsemble) {
  const double decay = 0.5;
  CountingChunkModel m(3, decay);
  PolicyCore p(m, PolicyConfig{});
  const Eigen::Isometry3d tcp = gripper_down(0, {0.5, 0, 0.2});
  const auto& norm = m.info().norm;
  const double w1 = std::exp(-decay), w2 = std::exp(-2 * decay);
  // Normalized expectations per step (see CountingChunkModel), oldest chunk first.
  const std::vector<double> expected = {0.00, (0.01 + w1 * 0.10) / (1 + w1), (0.02 + w1 * 0.11 + w2 * 0.20) / (1 + w1 + w2),
                                        (0.12 + w1 * 0.21 + w2 * 0.30) / (1 + w1 + w2)};
  Micros t = 1'000'000;
  for (size_t step = 0; step < expected.size(); ++step, t += 50'000) {
    p.on_state(state_at(t, tcp));
    p.on_task(task_at(t));
    const auto out = p.tick(t + 1'000);
    ASSERT_TRUE(out);
    EXPECT_NEAR(out->action.dpos.x(), norm.action_offset[0] + norm.action_scale[0] * expected[step], 1e-12) << "step " << step;
  }
  p.on_reset();  // a new episode: only the newest chunk (call 4) counts
  p.on_state(state_at(t, tcp));
  p.on_task(task_at(t));
  const auto out = p.tick(t + 1'000);
  ASSERT_TRUE(out);
  EXPECT_NEAR(out->action.dpos.x(), norm.action_offset[0] + norm.action_scale[0] * 0.40, 1e-12);
}

// A chunking model whose calls alternate between "open" (even calls) and "closed" (odd calls)
// for every step of their chunk.
class AlternatingGripperModel final : public PolicyModel {
 public:
  explicit AlternatingGripperModel(const std::string& gripper_from) {
    info_ = read_checkpoint_info(kFixture + "/checkpoint.json");
    info_.card.chunk_steps = 4;
    info_.card.gripper_from = gripper_from;
  }
  std::vector<double> forward(const std::vector<double>&) const override {
    std::vector<double> y(static_cast<size_t>(kActionWidth * chunk_steps()), 0.0);
    for (int j = 0; j < chunk_steps(); ++j) y[static_cast<size_t>(j * kActionWidth + kActionWidth - 1)] = calls_ % 2 ? -1 : 1;
    ++calls_;
    return y;
  }

 private:
  mutable int calls_ = 0;
};

// model.gripper_from = "newest": the gripper is the newest chunk's first step while the motion
// stays the ensemble; "ensemble" averages the gripper like the motion.
TEST(PolicyCore, TheGripperCanComeFromTheNewestChunk) {
  for (const std::string from : {"newest", "ensemble"}) {
    AlternatingGripperModel m(from);
    PolicyConfig cfg;
    cfg.gripper_binary = false;  // the raw mean, to tell the two apart
    PolicyCore p(m, cfg);
    const Eigen::Isometry3d tcp = gripper_down(0, {0.5, 0, 0.2});
    Micros t = 1'000'000;
    for (int step = 0; step < 6; ++step, t += 50'000) {
      p.on_state(state_at(t, tcp));
      p.on_task(task_at(t));
      const auto out = p.tick(t + 1'000);
      ASSERT_TRUE(out);
      const double newest = step % 2 ? 0.0 : 1.0;
      if (from == "newest") {
        EXPECT_EQ(out->action.gripper, newest) << "step " << step;
      } else if (step > 0) {
        EXPECT_GT(out->action.gripper, 0.05) << "step " << step;
        EXPECT_LT(out->action.gripper, 0.95) << "step " << step;
      }
    }
  }
}

// A target_step model that sees where its own target is: records the raw target_pos_rel it is
// given and always steps +1 cm in x.
class TargetSeeingModel final : public PolicyModel {
 public:
  TargetSeeingModel() {
    info_ = read_checkpoint_info(kFixture + "/checkpoint.json");
    info_.card.action = "target_step";
    info_.input_fields = {"target_pos_rel"};
    info_.input_horizon = 1;
    info_.input_dim = 3;
    info_.norm.input_mean = {0, 0, 0};
    info_.norm.input_std = {1, 1, 1};
  }
  std::vector<double> forward(const std::vector<double>& x) const override {
    seen.push_back(x);
    Action a;
    a.dpos = {0.01, 0, 0};
    a.gripper = 1;
    return info_.norm.normalize_action(a);
  }
  mutable std::vector<std::vector<double>> seen;
};

// target_pos_rel is the policy's own current target minus the TCP: zero until it leads (its
// target starts at the TCP), then the target it integrated so far, as the mapper's target is in
// the recordings it was trained on.
TEST(PolicyCore, TheTargetObservationIsThePolicysOwnTargetRelativeToTheTcp) {
  TargetSeeingModel m;
  PolicyConfig cfg;
  cfg.max_speed_m_s = 100;
  PolicyCore p(m, cfg);
  const Eigen::Isometry3d tcp = gripper_down(0, {0.5, 0, 0.2});
  Micros t = 1'000'000;
  auto tick = [&](int8_t state) {
    p.on_authority(authority(state));
    p.on_state(state_at(t, tcp));  // the arm does not move: the lead grows by each step
    p.on_task(task_at(t));
    ASSERT_TRUE(p.tick(t + 1'000));
    t += 50'000;
  };
  tick(authority_t::STATE_REVOKED);
  tick(authority_t::STATE_ACTIVE);
  tick(authority_t::STATE_ACTIVE);
  tick(authority_t::STATE_ACTIVE);
  ASSERT_EQ(m.seen.size(), 4u);
  EXPECT_EQ(m.seen[0], (std::vector<double>{0, 0, 0})) << "not leading: the target is the TCP";
  EXPECT_EQ(m.seen[1], (std::vector<double>{0, 0, 0})) << "the grant: the target starts at the TCP";
  EXPECT_NEAR(m.seen[2][0], 0.01, 1e-12);
  EXPECT_NEAR(m.seen[3][0], 0.02, 1e-12);
  EXPECT_NEAR(m.seen[3][1], 0, 1e-12);
}

// A target_ahead model that always predicts the same path off the TCP it sees: the target for its
// step n + j is (5 mm + 7 mm * j) ahead in x of the TCP at step n (inside the fixture's 3 cm scale).
class PathAheadModel final : public PolicyModel {
 public:
  explicit PathAheadModel(int k) {
    info_ = read_checkpoint_info(kFixture + "/checkpoint.json");
    info_.card.action = "target_ahead";
    info_.card.chunk_steps = k;
    info_.card.ensemble_decay = 0.3;
  }
  std::vector<double> forward(const std::vector<double>&) const override {
    std::vector<double> y;
    for (int j = 0; j < chunk_steps(); ++j) {
      Action a;
      a.dpos = {0.005 + 0.007 * j, 0, 0};
      a.gripper = 1;
      const auto v = info_.norm.normalize_action(a);
      y.insert(y.end(), v.begin(), v.end());
    }
    return y;
  }
};

// target_ahead chunks are targets fixed in the base frame when they were predicted (ACT's
// absolute actions): when the arm moves along the predicted path, every chunk covering a step
// names the same point, so the ensemble is that point, 5 mm ahead of the TCP. Averaging the
// chunks' offsets relative to the TCP of now instead (as for tcp_delta) would lead by up to 2.6 cm.
TEST(PolicyCore, TargetAheadChunksAreAnchoredWhereTheyWerePredicted) {
  PathAheadModel m(4);
  PolicyConfig cfg;
  cfg.max_speed_m_s = 100;
  PolicyCore p(m, cfg);
  p.on_authority(authority(authority_t::STATE_ACTIVE));
  Micros t = 1'000'000;
  for (int step = 0; step < 8; ++step, t += 50'000) {
    const Eigen::Isometry3d tcp = gripper_down(0.2, {0.40 + 0.007 * step, 0.05, 0.2});  // follows the path exactly
    p.on_state(state_at(t, tcp));
    p.on_task(task_at(t));
    const auto out = p.tick(t + 1'000);
    ASSERT_TRUE(out);
    const Eigen::Isometry3d target = to_isometry(out->target.tcp_target);
    EXPECT_NEAR(target.translation().x() - tcp.translation().x(), 0.005, 1e-9) << "step " << step;
    EXPECT_NEAR(target.translation().y(), 0.05, 1e-9);
    EXPECT_NEAR(Eigen::AngleAxisd(target.linear() * tcp.linear().transpose()).angle(), 0, 1e-9) << "the orientation stays";
  }
  // The arm stalls: the chunks predicted before the stall still name points further along the
  // path, so the target keeps leading (a still TCP is not "stay").
  const Eigen::Isometry3d stalled = gripper_down(0.2, {0.40 + 0.007 * 7, 0.05, 0.2});
  p.on_state(state_at(t, stalled));
  p.on_task(task_at(t));
  const auto out = p.tick(t + 1'000);
  ASSERT_TRUE(out);
  EXPECT_GT(to_isometry(out->target.tcp_target).translation().x() - stalled.translation().x(), 0.005 + 1e-6);

  // The lead limit holds for target_ahead too: the first target is 5 mm ahead, the limit 3 mm.
  cfg.max_target_lead_m = 0.003;
  PolicyCore q(m, cfg);
  q.on_authority(authority(authority_t::STATE_ACTIVE));
  q.on_state(state_at(t, stalled));
  q.on_task(task_at(t));
  const auto limited = q.tick(t + 1'000);
  ASSERT_TRUE(limited);
  EXPECT_NEAR((to_isometry(limited->target.tcp_target).translation() - stalled.translation()).norm(), 0.003, 1e-9);
  EXPECT_EQ(q.counters().get("limit.lead"), 1);
}

TEST(PolicyCore, LimitsTargetSpeedAndClampsToTheWorkspace) {
  ConstantModel m({1, 1, 1, 0, 0, 0, 1});
  PolicyConfig cfg;
  cfg.max_speed_m_s = 0.2;  // 1 cm per 50 ms step
  PolicyCore p(m, cfg);
  Eigen::Isometry3d tcp = gripper_down(0, {0.5, 0, 0.2});
  p.on_authority(authority(authority_t::STATE_ACTIVE));
  Micros t = 1'000'000;
  p.on_state(state_at(t, tcp));
  p.on_task(task_at(t));
  auto first = p.tick(t);
  tcp.translation().x() += 0.05;  // the follower jumped 5 cm: the target may not follow at once
  p.on_state(state_at(t + 50'000, tcp));
  p.on_task(task_at(t + 50'000));
  auto second = p.tick(t + 50'000);
  ASSERT_TRUE(first && second);
  const double step =
      (to_isometry(second->target.tcp_target).translation() - to_isometry(first->target.tcp_target).translation()).norm();
  EXPECT_NEAR(step, 0.01, 1e-9);
  EXPECT_EQ(p.counters().get("limit.speed"), 1);
  // Far outside the box: the target is clamped onto it and flagged.
  tcp.translation() = Eigen::Vector3d(0.84, 0.44, 0.54);
  PolicyCore q(m, cfg);
  q.on_authority(authority(authority_t::STATE_ACTIVE));
  q.on_state(state_at(t, tcp));
  q.on_task(task_at(t));
  auto out = q.tick(t);
  EXPECT_TRUE(out->target.saturated);
  EXPECT_LE(to_isometry(out->target.tcp_target).translation().x(), WorkspaceBox{}.max.x() + 1e-12);
  EXPECT_EQ(q.counters().get("limit.workspace"), 1);
}

TEST(EvalStats, WilsonIntervalMatchesTheFormula) {
  const Interval a = wilson_interval(8, 10);  // textbook: 0.490 .. 0.943
  EXPECT_NEAR(a.low, 0.4902, 1e-3);
  EXPECT_NEAR(a.high, 0.9433, 1e-3);
  const Interval z = wilson_interval(0, 50);
  EXPECT_EQ(z.low, 0);
  EXPECT_NEAR(z.high, 0.0714, 1e-3);
  const Interval all = wilson_interval(50, 50);
  EXPECT_NEAR(all.low, 0.9286, 1e-3);
  EXPECT_NEAR(all.high, 1.0, 1e-12);
  EXPECT_EQ(wilson_interval(0, 0).high, 0);
}

TEST(EvalStats, FailureCategoriesInPrecedence) {
  AttemptHistory h;
  EXPECT_EQ(failure_category(h), "authority_lost");
  h.ever_active = true;
  EXPECT_EQ(failure_category(h), "never_grasped");
  h.ever_grasped = true;
  EXPECT_EQ(failure_category(h), "grasped_not_transported");
  h.ever_lifted = true;
  h.released_on_table = true;
  EXPECT_EQ(failure_category(h), "placed_outside_goal");
  h.ever_in_goal = true;
  EXPECT_EQ(failure_category(h), "in_goal_not_settled");
  h.ever_dropped = true;
  EXPECT_EQ(failure_category(h), "dropped");
  h.ended_revoked = true;
  EXPECT_EQ(failure_category(h), "authority_lost");
  h.success = true;
  EXPECT_EQ(failure_category(h), "success");
}

}  // namespace
}  // namespace tether

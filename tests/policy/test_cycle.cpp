// The whole learned-policy cycle, small: record episodes in lockstep (one labelled failure),
// build the dataset (audit, splits, HDF5 read back by h5py), train a tiny MLP, evaluate on the
// held-out seeds. Checks the contract, not the success rate: eval seeds never reach training,
// the checkpoint carries its hashes and card, the plan is written before the attempts, replay of
// a recorded success reproduces it, and no motion command leaves while REVOKED.
#include <gtest/gtest.h>

#include <algorithm>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <set>

#include "tools/dataset/dataset.hpp"
#include "tools/eval/evaluator.hpp"
#include "session/lockstep_session.hpp"
#include "tools/train/train.hpp"
#include "services/policy/mlp_weights.hpp"
#include "services/policy/policy_model.hpp"

namespace tether {
namespace {

namespace fs = std::filesystem;

// Records lockstep episodes with seeds [first, end) under ROOT/episodes (ROOT emptied first); the
// episode with seed failure_seed (if any) is a labelled missed grasp.
void record_episodes(const fs::path& root, const std::string& session_id, int64_t first, int64_t end, int64_t failure_seed = -1) {
  fs::remove_all(root);
  Config empty;
  SessionOptions o = SessionOptions::from(empty, ".", "arm7");
  o.log_dir = (root / "episodes").string();
  o.session_id = session_id;
  LockstepSession s(o);
  for (int64_t seed = first; seed < end; ++seed) s.run_episode(seed, seed == failure_seed ? "miss_grasp" : "none");
}

TEST(PolicyCycle, CollectDatasetTrainEvaluate) {
  const fs::path root = fs::temp_directory_path() / ("tether-cycle-" + std::to_string(::getpid()));
  record_episodes(root, "cycle", 1, 15, 6);
  const std::string episodes = (root / "episodes").string();

  ExperimentCard card;
  card.eval_episodes = 4;
  card.valid_fraction = 0.2;
  card.hidden = {16};
  card.epochs = 2;
  card.batch_epochs = 1;
  card.episode_timeout_s = 25;
  const DatasetBuild b = build_dataset(episodes, (root / "dataset").string(), card, AuditRules{}, {});
  ASSERT_FALSE(b.splits.at("eval").empty());
  std::set<int64_t> trained;
  for (const auto& e : b.entries)
    if (e.split == "train" || e.split == "valid") trained.insert(e.seed);
  for (const auto& e : b.entries) {
    if (e.outcome != "success") {
      EXPECT_TRUE(e.split == "eval" || e.split == "failures") << e.id;
    }
    if (e.split == "eval") {
      EXPECT_EQ(trained.count(e.seed), 0u);
    }
  }
  // An independent reader (h5py) checks robomimic's schema and the values.
  const std::string check = "/usr/bin/python3 " + std::string(TETHER_SOURCE_DIR) + "/tests/policy/check_robomimic_hdf5.py " +
                            (root / "dataset").string();
  EXPECT_EQ(std::system(check.c_str()), 0) << check;
  // The audit accepts the split file (no leakage).
  const AuditResult audit = audit_folder(episodes, b.split_path, AuditRules{});
  EXPECT_TRUE(audit.dataset_blockers.empty());

  // Chunk labels (model.chunk_steps): each row's label is its own action, then the demo's next
  // frames' actions (the last frame's repeating past the demo's end).
  {
    const std::string hdf5 = (root / "dataset" / "dataset.hdf5").string();
    const auto one = read_training_sets(hdf5, card, 7);
    ExperimentCard chunked = card;
    chunked.chunk_steps = 3;
    const auto three = read_training_sets(hdf5, chunked, 7);
    const TrainingSet& a = one.at("train");
    const TrainingSet& c = three.at("train");
    ASSERT_EQ(a.actions.size(), c.actions.size());
    size_t checked_next = 0;
    for (size_t k = 0; k < c.actions.size(); ++k) {
      ASSERT_EQ(c.actions[k].size(), 3u * kActionWidth);
      EXPECT_TRUE(std::equal(a.actions[k].begin(), a.actions[k].end(), c.actions[k].begin())) << "row " << k;
      // Consecutive engaged rows of one demo are consecutive frames almost always: then the
      // second element of the chunk is the next row's action.
      if (k + 1 < c.actions.size() && c.demo[k + 1] == c.demo[k])
        checked_next += std::equal(a.actions[k + 1].begin(), a.actions[k + 1].end(), c.actions[k].begin() + kActionWidth);
    }
    EXPECT_GT(checked_next, c.actions.size() * 9 / 10) << "the second element is the next frame's action";
  }

  TrainOptions to;
  to.dataset_dir = (root / "dataset").string();
  to.out_dir = (root / "ckpt").string();
  to.card = card;
  int epochs_seen = 0;
  const TrainResult tr = train_policy(to, [&](const EpochStats&, bool) { ++epochs_seen; });
  EXPECT_EQ(epochs_seen, 2);
  const CheckpointInfo info = read_checkpoint_info(tr.checkpoint_json);
  EXPECT_EQ(info.extra.at("data_hash").get<std::string>(), b.data_hash);
  EXPECT_EQ(info.extra.at("split_hash").get<std::string>(), file_hash(b.split_path));
  EXPECT_EQ(info.card.observations, card.observations);
  EXPECT_GE(info.extra.at("best_epoch").get<int>(), 1);

  EvalPlan plan = make_plan(to.out_dir, to.dataset_dir, 2);
  ASSERT_EQ(plan.seeds.size(), 2u);
  for (const auto& s : plan.seeds) EXPECT_EQ(trained.count(s.seed), 0u) << "an eval seed was trained on";
  const EvalResult r = run_evaluation(plan, {});
  write_eval_report(r, (root / "eval").string());
  int replays = 0, recorded_successes = 0, reproduced = 0;
  for (const auto& a : r.attempts) {
    EXPECT_EQ(a.motion_commands_while_revoked, 0) << a.mode << " seed " << a.seed;
    if (a.mode != "replay") continue;
    ++replays;
    recorded_successes += a.recorded_outcome == "success";
    reproduced += (a.recorded_outcome == "success") == a.success;
    for (const auto& s : plan.seeds) {
      if (s.seed == a.seed) {
        EXPECT_EQ(a.recorded_outcome, s.recorded_outcome);
      }
      if (s.seed != a.seed || s.recorded_outcome != "success") continue;
      EXPECT_TRUE(a.success) << "replaying a recorded success in the same reset failed (seed " << a.seed << ": " << a.category
                             << ")";
    }
  }
  EXPECT_EQ(replays, 2);
  EXPECT_EQ(r.shadow.size(), 2u);
  for (const auto& s : r.shadow) EXPECT_GT(s.predictions, 100);
  std::ifstream f(root / "eval" / "report.json");
  const auto j = nlohmann::json::parse(f);
  EXPECT_EQ(j["baselines"]["closed_loop"]["attempts"], 2);
  EXPECT_EQ(j["baselines"]["closed_loop"]["wilson95"].size(), 2u);
  // A replay is judged against the demonstration's own outcome (a labelled failure must fail again).
  EXPECT_EQ(j["baselines"]["replay"]["recorded_successes"], recorded_successes);
  EXPECT_EQ(j["baselines"]["replay"]["outcomes_reproduced"], reproduced);
  EXPECT_TRUE(fs::exists(root / "eval" / "report.md"));
  EXPECT_TRUE(fs::exists(root / "eval" / "success_by_placement.png"));
  fs::remove_all(root);
}

std::string file_bytes(const fs::path& p) {
  std::ifstream f(p, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(f), {});
}

// The shipped recipe's shape, small: the LibTorch learner with 30-step target_ahead chunks (ACT's
// absolute actions) and a deep ensemble of two, on 28 recorded demonstrations (4 held out for evaluation). Not a success-rate
// test: the checkpoint must reload to the same bytes and the same actions, and its policy, through the authority and the servo
// limits in lockstep, must take the cube somewhere (a policy that does nothing, or a checkpoint that does not run, leaves it
// where it was).
TEST(PolicyCycle, AChunkedLibTorchPolicyReloadsBitIdenticallyAndMovesTheCube) {
  const fs::path root = fs::temp_directory_path() / ("tether-chunked-cycle-" + std::to_string(::getpid()));
  record_episodes(root, "chunked", 100, 128);
  ExperimentCard card;
  card.eval_episodes = 4;
  card.valid_fraction = 0.1;
  card.train_method = "adam";
  card.hidden = {128, 128};
  card.learning_rate = 1e-3;
  card.epochs = 40;
  card.batch_epochs = 5;
  card.action = "target_ahead";
  card.gripper_lookahead_s = 0;
  card.chunk_steps = 30;
  card.keep_last_checkpoints = 2;
  card.episode_timeout_s = 20;
  card.members = 2;  // a deep ensemble, as the shipped card: two networks trained side by side
  const DatasetBuild built = build_dataset((root / "episodes").string(), (root / "dataset").string(), card, AuditRules{}, {});

  // What the trainer reads back is, row by row, the normalized target_ahead chunk of its frame
  // (the HDF5's actions_target_ahead, chunk_steps x 7 per frame); the first train demo is checked.
  {
    std::string file;
    for (const auto& p : fs::recursive_directory_iterator(root / "episodes"))
      if (p.path().filename() == built.splits.at("train").front() + ".lcmlog") file = p.path().string();
    ASSERT_FALSE(file.empty());
    const RecordedEpisode ep = read_episode(file, card.control_rate_hz, card.gripper_lookahead_s, card.step_horizon_s);
    const TrainingSet train = read_training_sets(built.hdf5_path, card, ep.num_joints).at("train");
    size_t row = 0;
    for (size_t k = 0; k < ep.frames.size(); ++k) {
      if (!ep.frames[k].engaged) continue;
      ASSERT_LT(row, train.actions.size());
      std::vector<double> want;
      for (const Action& a : target_ahead_chunk(ep, k, card.chunk_steps, 0)) {
        const auto y = built.norm.normalize_action(a);
        want.insert(want.end(), y.begin(), y.end());
      }
      ASSERT_EQ(train.actions[row].size(), want.size());
      for (size_t i = 0; i < want.size(); ++i)
        ASSERT_NEAR(train.actions[row][i], want[i], 1e-9) << "frame " << k << " value " << i;
      ++row;
    }
    EXPECT_GT(row, 100u);
    // The action scale covers the farthest chunk position, so it exceeds the one-frame tcp_delta scale.
    EXPECT_GT(built.norm.action_scale[1], built.hdf5_actions.action_scale[1]);
  }

  TrainOptions to;
  to.dataset_dir = (root / "dataset").string();
  to.out_dir = (root / "ckpt").string();
  to.card = card;
  const TrainResult tr = train_policy(to, {});
  ASSERT_EQ(tr.last_checkpoint_jsons.size(), 2u);
  EXPECT_EQ(tr.last_epochs, (std::vector<int>{35, 40}));
  for (const char* f : {"mlp.bin", "mlp-member-1.bin"})
    EXPECT_TRUE(fs::exists(fs::path(tr.last_checkpoint_jsons.back()).parent_path() / f)) << f;
  EXPECT_EQ(read_checkpoint_info(tr.checkpoint_json).member_files, (std::vector<std::string>{"mlp-member-1.bin"}));
  // The members are two networks (seeds train.seed and train.seed + 1), not one copied, each with
  // its own history; the recorded validation MSE is their mean output's, which for a squared error
  // is never above the mean of theirs.
  EXPECT_NE(file_bytes(root / "ckpt" / "mlp.bin"), file_bytes(root / "ckpt" / "mlp-member-1.bin"));
  const nlohmann::json members = read_checkpoint_info(tr.checkpoint_json).extra.at("members");
  ASSERT_EQ(members.size(), 2u);
  EXPECT_EQ(members[1].at("seed").get<uint64_t>(), card.train_seed + 1);
  EXPECT_EQ(members[1].at("history").size(), 8u);  // 40 epochs, validated every 5
  const double mean_of_members =
      (members[0].at("best_valid_mse").get<double>() + members[1].at("best_valid_mse").get<double>()) / 2;
  EXPECT_LE(tr.best_valid_mse, mean_of_members * (1 + 1e-5));
  EXPECT_GT(tr.best_valid_mse, 0);

  // Reload: each file read and written again is the same bytes; two loads give the same chunk.
  for (const char* f : {"mlp.bin", "mlp-member-1.bin"}) {
    const fs::path mlp = root / "ckpt" / f;
    MlpWeights::load(mlp.string()).save((root / "again.bin").string());
    EXPECT_EQ(file_bytes(mlp), file_bytes(root / "again.bin")) << f;
  }
  const auto a = PolicyModel::load(tr.checkpoint_json), b = PolicyModel::load(tr.checkpoint_json);
  std::vector<double> input(static_cast<size_t>(a->info().input_dim), 0.1);
  const auto ca = a->act_chunk(input), cb = b->act_chunk(input);
  ASSERT_EQ(ca.size(), 30u);
  for (size_t k = 0; k < ca.size(); ++k) EXPECT_EQ(ca[k].to_vector(), cb[k].to_vector()) << "step " << k;

  EvalPlan plan = make_plan(to.out_dir, to.dataset_dir, 4);
  plan.baselines = {"closed_loop"};
  const EvalResult r = run_evaluation(plan, {});
  double moved = 0;
  for (const auto& at : r.attempts) {
    EXPECT_EQ(at.motion_commands_while_revoked, 0) << "seed " << at.seed;
    moved = std::max(moved, at.max_cube_displacement_m);
  }
  EXPECT_GT(moved, 0.03) << "no attempt moved the cube 3 cm";
  fs::remove_all(root);
}

}  // namespace
}  // namespace tether

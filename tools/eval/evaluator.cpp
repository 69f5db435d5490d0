#include "tools/eval/evaluator.hpp"

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <set>
#include <stdexcept>

#include "common/channels.hpp"
#include "common/version.hpp"
#include "common/frames.hpp"
#include "services/policy/policy.hpp"
#include "services/policy/policy_node.hpp"
#include "tools/dataset/dataset.hpp"
#include "tools/dataset/episode_frames.hpp"
#include "session/lockstep_session.hpp"

namespace fs = std::filesystem;

namespace tether {

nlohmann::json EvalPlan::to_json() const {
  nlohmann::json j = {{"format", "tether-eval-plan-v1"},
                      {"checkpoint", checkpoint},
                      {"model_hash", model_hash},
                      {"data_hash", data_hash},
                      {"split_hash", split_hash},
                      {"card_hash", card_hash},
                      {"code_version", code_version},
                      {"success_predicate", success_predicate},
                      {"timeout_s", timeout_s},
                      {"attempts_per_seed", attempts_per_seed},
                      {"max_rearm_acks", max_rearm_acks},
                      {"baselines", baselines},
                      {"split", split},
                      {"seeds", nlohmann::json::array()}};
  for (const auto& s : seeds)
    j["seeds"].push_back({{"episode_id", s.episode_id},
                          {"seed", s.seed},
                          {"condition", s.condition},
                          {"log_file", s.log_file},
                          {"recorded_outcome", s.recorded_outcome}});
  return j;
}

EvalPlan EvalPlan::from_json(const nlohmann::json& j) {
  EvalPlan p;
  p.checkpoint = j.at("checkpoint");
  p.model_hash = j.at("model_hash");
  p.data_hash = j.at("data_hash");
  p.split_hash = j.at("split_hash");
  p.card_hash = j.value("card_hash", "");
  p.code_version = j.value("code_version", "");
  p.success_predicate = j.at("success_predicate");
  p.timeout_s = j.at("timeout_s");
  p.attempts_per_seed = j.at("attempts_per_seed");
  p.max_rearm_acks = j.at("max_rearm_acks");
  p.baselines = j.at("baselines").get<std::vector<std::string>>();
  p.split = j.value("split", "eval");
  for (const auto& s : j.at("seeds"))
    p.seeds.push_back({s.at("episode_id"), s.at("log_file"), s.at("condition"), s.at("recorded_outcome"), s.at("seed")});
  return p;
}

EvalPlan make_plan(const std::string& checkpoint_dir, const std::string& dataset_dir, int limit, const std::string& split) {
  if (split != "eval" && split != "valid") throw std::runtime_error("plan on 'eval' or 'valid', not '" + split + "'");
  const fs::path ckpt =
      fs::is_directory(checkpoint_dir) ? fs::path(checkpoint_dir) / "checkpoint.json" : fs::path(checkpoint_dir);
  const CheckpointInfo info = read_checkpoint_info(ckpt.string());
  std::ifstream mf(fs::path(dataset_dir) / "dataset.json");
  if (!mf) throw std::runtime_error(dataset_dir + ": no dataset.json");
  const auto manifest = nlohmann::json::parse(mf);
  EvalPlan p;
  p.checkpoint = fs::absolute(ckpt).string();
  p.model_hash = model_hash(info, ckpt.parent_path().string());
  p.data_hash = manifest.at("data_hash");
  p.split_hash = file_hash((fs::path(dataset_dir) / "split.json").string());
  p.card_hash = info.extra.value("card_hash", "");
  p.code_version = software_version();
  const std::string trained_on = info.extra.value("data_hash", "");
  if (!trained_on.empty() && trained_on != p.data_hash)
    throw std::runtime_error("the checkpoint was trained on data " + trained_on + ", not this dataset (" + p.data_hash + ")");
  if (info.extra.contains("split_hash") && info.extra["split_hash"] != p.split_hash)
    throw std::runtime_error("the split file changed after the checkpoint was trained: its eval seeds are not trustworthy");
  p.success_predicate = info.card.success_predicate;
  p.timeout_s = info.card.episode_timeout_s;
  p.attempts_per_seed = info.card.eval_attempts_per_seed;
  p.split = split;
  std::set<int64_t> trained_seeds;
  for (const auto& e : manifest.at("episodes"))
    if (e.at("split") == "train" || (split == "eval" && e.at("split") == "valid"))
      trained_seeds.insert(e.at("seed").get<int64_t>());
  for (const auto& e : manifest.at("episodes")) {
    if (e.at("split") != split) continue;
    const int64_t seed = e.at("seed");
    if (trained_seeds.count(seed))
      throw std::runtime_error(split + " seed " + std::to_string(seed) + " is also trained on: leakage");
    p.seeds.push_back({e.at("id"), e.at("file"), e.at("condition"), e.at("outcome"), seed});
    if (limit > 0 && static_cast<int>(p.seeds.size()) >= limit) break;
  }
  if (p.seeds.empty()) throw std::runtime_error(dataset_dir + ": the split has no " + split + " episodes");
  return p;
}

namespace {

// The recorded demonstration's targets at the control rate, re-timed from the first ACTIVE grant.
class ReplayLeader final : public Node {
 public:
  explicit ReplayLeader(double rate_hz) : rate_hz_(rate_hz) {}
  std::string service_name() const override { return "replay"; }
  void load(const RecordedEpisode* ep) {
    ep_ = ep;
    t0_ = -1;
    have_state_ = false;
  }
  void setup(NodeContext& ctx) override {
    ctx.subscribe<follower_state_t>(channel::kState, [this](const follower_state_t& s, const ReceiveInfo&) {
      state_ = s;
      have_state_ = true;
    });
    ctx.subscribe<authority_t>(channel::kAuthority, [this](const authority_t& a, const ReceiveInfo&) { authority_ = a.state; });
    ctx.add_timer("replay", static_cast<Micros>(1e6 / rate_hz_), [this, &ctx](Micros now) { tick(ctx, now); });
  }

 private:
  void tick(NodeContext& ctx, Micros now) {
    if (!ep_ || !have_state_ || ep_->frames.empty()) return;
    const Eigen::Isometry3d tcp = to_isometry(state_.tcp_pose);
    const bool leading = authority_ == authority_t::STATE_ACTIVE || authority_ == authority_t::STATE_DEGRADED;
    Eigen::Isometry3d target = tcp;
    double gripper = state_.gripper_opening;
    if (leading) {
      if (t0_ < 0) t0_ = now;
      const size_t k = std::min(ep_->frames.size() - 1, static_cast<size_t>(to_seconds(now - t0_) * rate_hz_ + 1e-9));
      const EpisodeFrame& f = ep_->frames[k];
      target = target_from_action(f.action, f.obs.tcp);  // the recorded absolute target
      gripper = f.action.gripper;
    }
    const device_sample_t s = leader_sample("replay", seq_++, state_.trace.utime_state, now, target, gripper, authority_);
    ctx.publish(channel::kDevice, s);
    ctx.publish(channel::kTarget, leader_target(s, now, target, target, gripper, leading, "base_link"));
  }
  double rate_hz_;
  const RecordedEpisode* ep_ = nullptr;
  follower_state_t state_{};
  bool have_state_ = false;
  int8_t authority_ = authority_t::STATE_REVOKED;
  Micros t0_ = -1;
  int64_t seq_ = 0;
};

// The scripted supervising operator and the evaluation's eyes on the bus.
class EvalObserver final : public Node {
 public:
  explicit EvalObserver(int max_rearm_acks) : max_rearm_(max_rearm_acks) {}
  std::string service_name() const override { return "eval-operator"; }
  void begin(AttemptResult* r, ShadowResult* shadow, Micros now) {
    r_ = r;
    shadow_ = shadow;
    h_ = {};
    have_cube_start_ = false;
    start_ = now;
    last_ack_ = -1;
    acks_ = 0;
    leader_seen_since_ = -1;
    authority_ = authority_t::STATE_REVOKED;
    was_active_ = false;
    pending_.clear();
    limit_counts_.fill(0);
    sq_pos_ = sq_rot_ = 0;
    agree_ = 0;
  }
  void end() {
    for (size_t b = 0; b < std::size(kLimitBits); ++b)
      if (limit_counts_[b]) r_->limit_events[kLimitBits[b].second] = limit_counts_[b];
    if (shadow_ && shadow_->predictions > 0) {
      const double n = static_cast<double>(shadow_->predictions);
      shadow_->position_rmse_mm = 1000 * std::sqrt(sq_pos_ / n);
      shadow_->rotation_rmse_deg = 180 / M_PI * std::sqrt(sq_rot_ / n);
      shadow_->gripper_agreement = agree_ / n;
    }
    h_.ended_revoked = authority_ == authority_t::STATE_REVOKED;
    r_ = nullptr;
    shadow_ = nullptr;
  }
  const AttemptHistory& history() const { return h_; }
  bool success() const { return h_.success; }
  // Revoked with no ACK left to give, for a second: nothing more will happen.
  bool gave_up(Micros now) const {
    return authority_ == authority_t::STATE_REVOKED && was_active_ && acks_ > max_rearm_ && last_ack_ >= 0 &&
           now - last_ack_ > 1'000'000;
  }

  void setup(NodeContext& ctx) override {
    ctx.subscribe<authority_t>(channel::kAuthority, [this](const authority_t& a, const ReceiveInfo&) {
      if (!r_) return;
      const bool active = a.state == authority_t::STATE_ACTIVE || a.state == authority_t::STATE_DEGRADED;
      if (a.state == authority_t::STATE_REVOKED && authority_ != authority_t::STATE_REVOKED && was_active_) ++r_->revokes;
      if (active) {
        was_active_ = true;
        h_.ever_active = true;
      }
      authority_ = a.state;
    });
    ctx.subscribe<device_sample_t>(channel::kDevice, [this](const device_sample_t&, const ReceiveInfo& i) {
      if (r_ && leader_seen_since_ < 0) leader_seen_since_ = i.now_us;
    });
    ctx.subscribe<task_state_t>(channel::kTask, [this](const task_state_t& t, const ReceiveInfo& i) {
      if (!r_) return;
      const Eigen::Vector3d cube(t.object_pose.position[0], t.object_pose.position[1], t.object_pose.position[2]);
      if (!have_cube_start_) cube_start_ = cube;
      have_cube_start_ = true;
      h_.max_cube_displacement_m = std::max(h_.max_cube_displacement_m, (cube - cube_start_).norm());
      h_.ever_grasped |= t.grasp_detected != 0;
      h_.ever_lifted |= t.phase == task_state_t::PHASE_TRANSPORT;
      h_.ever_in_goal |= t.object_in_goal != 0;
      h_.ever_dropped |= t.phase == task_state_t::PHASE_DROPPED;
      h_.released_on_table = h_.ever_grasped && t.phase == task_state_t::PHASE_REACH;
      if (t.success && !h_.success) {
        h_.success = true;
        r_->time_to_success_s = to_seconds(i.now_us - start_);
      }
    });
    ctx.subscribe<joint_command_t>(channel::kCommand, [this](const joint_command_t& c, const ReceiveInfo&) {
      if (!r_) return;
      ++r_->commands;
      if (c.mode != joint_command_t::MODE_POSITION) return;
      ++r_->motion_commands;
      if (authority_ == authority_t::STATE_REVOKED) ++r_->motion_commands_while_revoked;
      for (size_t b = 0; b < std::size(kLimitBits); ++b)
        if (c.limiting & kLimitBits[b].first) ++limit_counts_[b];
      if (c.trace.utime_device > 0 && (r_->motion_commands % 10) == 0)
        r_->obs_to_command_ms.push_back(1e-3 * static_cast<double>(c.trace.utime_command - c.trace.utime_device));
    });
    // A shadow prediction made at tick k is compared with the first replayed target stamped at or
    // after it: what the recorded operator actually commanded next.
    ctx.subscribe<target_t>(channel::kTarget, [this](const target_t& t, const ReceiveInfo&) {
      if (!t.clutch_engaged) {
        pending_.clear();
        return;
      }
      if (!shadow_) return;
      const Eigen::Isometry3d b = to_isometry(t.tcp_target);
      std::vector<target_t> later;
      for (const auto& s : pending_) {
        if (s.trace.utime_mapped > t.trace.utime_mapped) {
          later.push_back(s);
          continue;
        }
        const Eigen::Isometry3d a = to_isometry(s.tcp_target_raw);
        sq_pos_ += (a.translation() - b.translation()).squaredNorm();
        const double rot = Eigen::AngleAxisd(a.linear() * b.linear().transpose()).angle();
        sq_rot_ += rot * rot;
        agree_ += std::abs(s.gripper_opening - t.gripper_opening) < 0.25;
        ++shadow_->predictions;
      }
      pending_.swap(later);
    });
    ctx.subscribe<target_t>(channel::kPolicyShadow, [this](const target_t& t, const ReceiveInfo&) {
      if (shadow_) pending_.push_back(t);
    });
    ctx.add_timer("ack", 100'000, [this, &ctx](Micros now) {
      if (!r_ || authority_ != authority_t::STATE_REVOKED || leader_seen_since_ < 0 || now - leader_seen_since_ < 600'000) return;
      if (acks_ > max_rearm_ || (last_ack_ >= 0 && now - last_ack_ < 1'000'000)) return;
      operator_event_t e{};
      e.seq = ack_seq_++;
      e.utime = now;
      e.source = "eval_operator";
      e.kind = operator_event_t::KIND_ACK;
      e.label = acks_ == 0 ? "grant" : "re-arm after revoke";
      ctx.publish(channel::kOperator, e);
      if (acks_ > 0) ++r_->interventions;
      ++acks_;
      last_ack_ = now;
    });
  }

 private:
  int max_rearm_;
  AttemptResult* r_ = nullptr;
  ShadowResult* shadow_ = nullptr;
  AttemptHistory h_;
  Eigen::Vector3d cube_start_ = Eigen::Vector3d::Zero();
  bool have_cube_start_ = false;
  Micros start_ = 0, last_ack_ = -1, leader_seen_since_ = -1;
  int acks_ = 0;
  int64_t ack_seq_ = 0;
  int8_t authority_ = authority_t::STATE_REVOKED;
  bool was_active_ = false;
  std::vector<target_t> pending_;  // shadow predictions waiting for the replayed target they predict
  static constexpr std::pair<int32_t, const char*> kLimitBits[] = {
      {joint_command_t::LIMIT_JOINT_POSITION, "joint_position"},
      {joint_command_t::LIMIT_JOINT_VELOCITY, "joint_velocity"},
      {joint_command_t::LIMIT_JOINT_ACCELERATION, "joint_acceleration"},
      {joint_command_t::LIMIT_SINGULARITY_SLOW, "singularity_slow"},
      {joint_command_t::LIMIT_SINGULARITY_HALT, "singularity_halt"},
      {joint_command_t::LIMIT_COLLISION_SLOW, "collision_slow"},
      {joint_command_t::LIMIT_COLLISION_HALT, "collision_halt"},
      {joint_command_t::LIMIT_WORKSPACE, "workspace"},
      {joint_command_t::LIMIT_IK_INFEASIBLE, "ik_infeasible"}};
  std::array<int64_t, std::size(kLimitBits)> limit_counts_{};  // per command at 500 Hz: no map, no strings
  double sq_pos_ = 0, sq_rot_ = 0, agree_ = 0;
};

SessionOptions eval_session_options(const ExperimentCard& card, const std::string& leader_service) {
  Config empty;
  SessionOptions o = SessionOptions::from(empty, ".", card.robot);
  o.teleop = false;
  o.session_id = "eval";
  o.authority.device_rate_hz = card.control_rate_hz;  // the leader's rate sets the watchdog budgets
  o.authority.required_services.push_back(leader_service);
  o.episode_timeout_s = card.episode_timeout_s;
  return o;
}

}  // namespace

EvalResult run_evaluation(const EvalPlan& plan, const std::function<void(const std::string&)>& progress,
                          const std::string& log_dir) {
  const auto wall0 = std::chrono::steady_clock::now();
  EvalResult result;
  result.plan = plan;
  const CheckpointInfo info = read_checkpoint_info(plan.checkpoint);
  const ExperimentCard& card = info.card;
  const std::string ckpt_dir = fs::path(plan.checkpoint).parent_path().string();
  if (model_hash(info, ckpt_dir) != plan.model_hash)
    throw std::runtime_error("the checkpoint's model file(s) are not the ones the plan declared (hash changed)");

  std::vector<RecordedEpisode> recorded;
  for (const auto& s : plan.seeds)
    recorded.push_back(read_episode(s.log_file, card.control_rate_hz, card.gripper_lookahead_s, card.step_horizon_s));

  // Offline inference time: the model on the eval episodes' recorded inputs (wall clock).
  {
    auto model = PolicyModel::load(ckpt_dir);
    double sq_pos = 0, sq_rot = 0, agree = 0;
    for (const auto& ep : recorded)
      for (size_t k = 0; k < ep.frames.size(); ++k) {
        if (!trains_on(ep.frames[k], card.action)) continue;
        const auto x = frame_input(ep, k, card);
        const auto t0 = std::chrono::steady_clock::now();
        const Action a = model->act(x);
        result.inference_us.push_back(std::chrono::duration<double, std::micro>(std::chrono::steady_clock::now() - t0).count());
        const Action rec = card.action == "target_ahead" ? target_ahead_chunk(ep, k, 1, gripper_ahead_frames(card)).front()
                                                         : training_action(ep.frames[k], card.action);
        sq_pos += (a.dpos - rec.dpos).squaredNorm();
        const double rot = (a.drot - rec.drot).norm();
        sq_rot += rot * rot;
        agree += std::abs(a.gripper - rec.gripper) < 0.25;
        ++result.offline_frames;
      }
    if (result.offline_frames > 0) {
      const double n = static_cast<double>(result.offline_frames);
      result.offline_position_rmse_mm = 1000 * std::sqrt(sq_pos / n);
      result.offline_rotation_rmse_deg = 180 / M_PI * std::sqrt(sq_rot / n);
      result.offline_gripper_agreement = agree / n;
    }
  }

  const auto run_attempts = [&](const std::string& mode) {
    const bool replay = mode == "replay";
    PolicyNodeOptions po;
    po.checkpoint = ckpt_dir;
    po.shadow = replay;
    PolicyNode policy(po);
    ReplayLeader leader(card.control_rate_hz);
    EvalObserver observer(plan.max_rearm_acks);
    std::vector<Node*> extra = {&policy, &observer};
    if (replay) extra.push_back(&leader);
    SessionOptions so = eval_session_options(card, replay ? "replay" : "policy");
    if (!log_dir.empty()) {
      so.log_dir = log_dir;
      so.session_id = mode;
    }
    LockstepSession session(so, extra);
    for (size_t i = 0; i < plan.seeds.size(); ++i) {
      const PlannedSeed& s = plan.seeds[i];
      for (int a = 0; a < (replay ? 1 : plan.attempts_per_seed); ++a) {
        AttemptResult r;
        r.mode = mode;
        r.episode_id = s.episode_id;
        r.seed = s.seed;
        r.condition = s.condition;
        r.recorded_outcome = s.recorded_outcome;
        r.attempt = a;
        ShadowResult sh;
        sh.episode_id = s.episode_id;
        sh.seed = s.seed;
        if (replay) leader.load(&recorded[i]);
        const std::string id = session.start_episode(s.seed);
        const Micros start = session.lockstep().now_us();
        observer.begin(&r, replay ? &sh : nullptr, start);
        const Micros timeout = from_seconds(plan.timeout_s);
        while (session.lockstep().now_us() - start < timeout) {
          if (!session.lockstep().run_for(100'000)) break;
          if (observer.success()) break;
          if (observer.gave_up(session.lockstep().now_us())) {
            r.aborted = true;
            break;
          }
        }
        observer.end();
        if (replay) leader.load(nullptr);
        r.success = observer.success();
        r.category = failure_category(observer.history());
        r.max_cube_displacement_m = observer.history().max_cube_displacement_m;
        r.duration_s = to_seconds(session.lockstep().now_us() - start);
        session.finish_episode(id, s.seed, r.success, r.category);
        if (progress)
          progress(mode + " " + std::to_string(i + 1) + "/" + std::to_string(plan.seeds.size()) + " seed " +
                   std::to_string(s.seed) + " (" + s.condition + "): " + r.category + " in " +
                   std::to_string(static_cast<int>(r.duration_s)) + " s" +
                   (replay ? ", shadow position RMSE " + std::to_string(static_cast<int>(sh.position_rmse_mm)) + " mm" : ""));
        result.attempts.push_back(r);
        if (replay) result.shadow.push_back(sh);
      }
    }
  };
  for (const auto& b : plan.baselines)
    if (b == "replay") run_attempts("replay");  // shadow runs inside the replay
  for (const auto& b : plan.baselines)
    if (b == "closed_loop") run_attempts("closed_loop");
  result.wall_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - wall0).count();
  return result;
}

}  // namespace tether

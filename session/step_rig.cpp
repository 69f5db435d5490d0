#include "session/step_rig.hpp"

#include <deque>
#include <map>

#include "common/channels.hpp"
#include "common/frames.hpp"
#include "common/robot/robot_description.hpp"
#include "common/robot/robot_model.hpp"
#include "session/rig_nodes.hpp"
#include "sim/follower/scene_obstacles.hpp"

namespace tether {
namespace {

// The targets, and what came back: the follower's true TCP and the servo's commands.
class StepLeader final : public Node {
 public:
  StepLeader(const StepRigOptions& o, const RobotModel& model) : o_(o), model_(model) {}
  std::string service_name() const override { return "step-leader"; }
  void setup(NodeContext& ctx) override {
    ctx.subscribe<follower_state_t>(channel::kStateUpstream, [this](const follower_state_t& s, const ReceiveInfo&) {
      const Eigen::Isometry3d T = to_isometry(s.tcp_pose);
      if (!have_home_) {
        home_ = T;
        have_home_ = true;
      }
      states_.push_back({s.trace.utime_state, T.translation(), 0, "", -1});
    });
    ctx.subscribe<joint_command_t>(channel::kCommand, [this](const joint_command_t& c, const ReceiveInfo&) {
      if (c.mode != joint_command_t::MODE_POSITION) return;
      const Eigen::VectorXd q = Eigen::Map<const Eigen::VectorXd>(c.position.data(), static_cast<long>(c.position.size()));
      commands_.push_back(
          {c.trace.utime_command, model_.forward_kinematics(q).translation(), c.limiting, c.nearest_pair, c.min_distance_m});
    });
    start_ = ctx.now_us();
    ctx.add_timer("target", period_from_rate_hz(o_.device_rate_hz), [this, &ctx](Micros now) {
      if (!have_home_) return;
      Eigen::Isometry3d goal = home_;
      if (now >= onset_us()) goal.translation() += o_.step;
      ctx.publish(channel::kTarget, rig_target(seq_++, now, model_.base_link(), goal));
    });
  }
  Micros onset_us() const { return start_ + from_seconds(o_.onset_s); }
  struct Sample {
    Micros t;
    Eigen::Vector3d p;
    int32_t limiting;
    std::string nearest_pair;
    double min_distance_m;
  };
  const StepRigOptions& o_;
  const RobotModel& model_;
  Micros start_ = 0;
  bool have_home_ = false;
  Eigen::Isometry3d home_ = Eigen::Isometry3d::Identity();
  std::vector<Sample> states_, commands_;
  int64_t seq_ = 0;
};

// Times to 50 % and 90 % of the step, and the progress curve.
void read_progress(const std::vector<StepLeader::Sample>& samples, Micros onset, const Eigen::Vector3d& p0,
                   const Eigen::Vector3d& step, double& t50, double& t90, StepProgress& curve) {
  const Eigen::Vector3d u = step.normalized();
  for (const auto& s : samples) {
    if (s.t < onset) continue;
    const double progress = (s.p - p0).dot(u) / step.norm();
    const double t = to_seconds(s.t - onset);
    curve.t_s.push_back(t);
    curve.progress.push_back(progress);
    if (t50 < 0 && progress >= 0.5) t50 = t;
    if (t90 < 0 && progress >= 0.9) t90 = t;
  }
}

}  // namespace

const char* limit_bit_name(int bit) {
  static const char* names[] = {"joint_position", "joint_velocity", "joint_acceleration", "singularity_slow", "singularity_halt",
                                "collision_slow", "collision_halt", "workspace",          "authority",        "ik_infeasible"};
  return bit >= 0 && bit < 10 ? names[bit] : "?";
}

StepResponse run_target_step(const StepRigOptions& o) {
  Config cfg;
  SessionOptions so = SessionOptions::from(cfg, ".", o.robot);
  if (o.tweak) o.tweak(so);
  so.follower.state_channel = channel::kStateUpstream;
  const RobotDescription robot = RobotDescription::load(so.servo.robot_config);
  const RobotModel model = RobotModel::load_urdf_file(robot.urdf, {robot.base_link, robot.tip_link});

  FollowerSimNode follower(so.follower);
  ServoNode servo(so.servo, read_scene_obstacles);
  StateDelay delay(o.feedback_delay_us);
  StepLeader leader(o, model);
  LockstepOptions lo;
  lo.node.log_rejects = false;
  Lockstep ls(lo);
  ls.add(leader);
  NodeContext& servo_ctx = ls.add(servo);
  GrantNode grant(servo_ctx.instance());
  ls.add(grant);
  ls.add(delay);
  ls.add(follower);
  ls.run_for(from_seconds(o.duration_s));
  ls.shutdown();

  StepResponse r;
  const Micros onset = leader.onset_us();
  const Eigen::Vector3d p0 = leader.home_.translation();
  read_progress(leader.states_, onset, p0, o.step, r.state_t50_s, r.state_t90_s, r.state);
  read_progress(leader.commands_, onset, p0, o.step, r.command_t50_s, r.command_t90_s, r.command);

  const Eigen::Vector3d u = o.step.normalized();
  const double size = o.step.norm();
  double last_extreme = 0;
  int direction = 0;
  bool reached = false;
  for (const auto& s : leader.states_) {
    if (s.t < onset) continue;
    const double along = (s.p - p0).dot(u);
    r.max_off_axis_m = std::max(r.max_off_axis_m, ((s.p - p0) - along * u).norm());
    r.overshoot_m = std::max(r.overshoot_m, along - size);
    if (!reached && along >= 0.9 * size) {
      reached = true;
      last_extreme = along;
      direction = 1;
    }
    if (!reached) continue;
    if ((direction > 0 && along > last_extreme) || (direction < 0 && along < last_extreme)) last_extreme = along;
    if (std::abs(along - last_extreme) > 2e-4) {  // moved back by more than the dead band
      ++r.reversals;
      direction = -direction;
      last_extreme = along;
    }
  }
  if (!leader.states_.empty()) r.final_error_m = (leader.states_.back().p - (p0 + o.step)).norm();

  const Micros until = r.command_t90_s >= 0 ? onset + from_seconds(r.command_t90_s) : onset + from_seconds(o.duration_s);
  int64_t n = 0;
  std::map<std::string, int> slowed_by;
  for (const auto& c : leader.commands_) {
    if (c.t < onset || c.t > until) continue;
    ++n;
    if (c.limiting & (int{joint_command_t::LIMIT_COLLISION_SLOW} | int{joint_command_t::LIMIT_COLLISION_HALT})) {
      ++slowed_by[c.nearest_pair];
      if (r.collision_min_distance_m < 0 || c.min_distance_m < r.collision_min_distance_m)
        r.collision_min_distance_m = c.min_distance_m;
    }
    for (int bit = 0; bit < 10; ++bit)
      if (c.limiting & (1 << bit)) r.limit_share[static_cast<size_t>(bit)] += 1;
  }
  for (auto& share : r.limit_share) share = n > 0 ? share / static_cast<double>(n) : 0;
  r.commands = n;
  int most = 0;
  for (const auto& [pair, count] : slowed_by)
    if (count > most) {
      most = count;
      r.collision_pair = pair;
    }
  return r;
}

}  // namespace tether

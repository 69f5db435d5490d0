#include "services/servo/servo_node.hpp"

#include <filesystem>
#include <set>

#include "common/channels.hpp"
#include "common/robot/robot_description.hpp"

namespace tether {
ServoNodeOptions ServoNodeOptions::from(Config& cfg, const std::string& base_dir) {
  ServoNodeOptions o;
  o.robot_config = resolve_path(
      cfg.get_string(
          {"servo.robot", "path", "the robot TOML; \"\" = the shipped robot `--robot` names (`sim/models/<robot>/<robot>.toml`)"},
          ""),
      base_dir);
  o.scene = resolve_path(cfg.get_string({"servo.scene", "path",
                                         "MJCF scene whose static geoms are obstacles; \"\" = the shipped scene of `--robot` "
                                         "(`sim/scenes/pick_place_<robot>.xml`)"},
                                        ""),
                         base_dir);
  o.self_collision =
      cfg.get_bool({"servo.self_collision", "", "check the robot's own link pairs as well as the scene"}, o.self_collision);
  o.servo = ServoConfig::from(cfg);
  return o;
}

std::vector<Obstacle> scene_obstacles_for(const RobotModel& model, const std::string& scene, const ObstacleReader& read,
                                          const std::string& who) {
  if (scene.empty()) return {};
  if (!read) throw std::runtime_error(scene + ": no reader for scene files was given to the " + who);
  std::set<std::string> robot_bodies(model.segment_links().begin(), model.segment_links().end());
  robot_bodies.insert(model.base_link());
  return read(scene, model.base_link(), robot_bodies);
}

ServoNode::ServoNode(ServoNodeOptions options, const ObstacleReader& read_obstacles) : options_(std::move(options)) {
  const RobotDescription robot = RobotDescription::load(options_.robot_config);
  model_ = std::make_unique<RobotModel>(RobotModel::load_urdf_file(robot.urdf, {robot.base_link, robot.tip_link}));
  const std::vector<Obstacle> obstacles = scene_obstacles_for(*model_, options_.scene, read_obstacles, "servo");
  if (options_.self_collision || !obstacles.empty()) collision_ = std::make_unique<CollisionChecker>(*model_, obstacles);
}

ServoNode::~ServoNode() = default;

void ServoNode::setup(NodeContext& ctx) {
  // The lease is the start time: an older servo (smaller lease) keeps the command channel.
  servo_ = std::make_unique<Servo>(*model_, collision_.get(), options_.servo, ctx.instance(), ctx.now_us());
  ctx.subscribe<follower_state_t>(channel::kState,
                                  [this](const follower_state_t& s, const ReceiveInfo& i) { servo_->on_state(s, i.now_us); });
  ctx.subscribe<target_t>(channel::kTarget, [this, &ctx](const target_t& t, const ReceiveInfo& i) {
    if (!options_.perturb_target) {
      servo_->on_target(t, i.now_us);
    } else {
      target_t perturbed = t;
      options_.perturb_target(perturbed, i.now_us);
      servo_->on_target(perturbed, i.now_us);
    }
    command_if_due(ctx, i.now_us);
  });
  ctx.subscribe<joint_target_t>(channel::kJointTarget, [this, &ctx](const joint_target_t& t, const ReceiveInfo& i) {
    if (ctx.from_other_host(i)) {  // a leader arm on the operator's host: its stamps read on ours
      std::string why;
      remote_joint_target_ = t;  // a member: its arrays keep their capacity
      if (!ctx.localize(remote_joint_target_.trace, i, &why)) {
        ctx.count_reject(channel::kJointTarget, Reason{"clock_unmeasured", why});
        return;
      }
      servo_->on_joint_target(remote_joint_target_, i.now_us);
      command_if_due(ctx, i.now_us);
      return;
    }
    servo_->on_joint_target(t, i.now_us);
    command_if_due(ctx, i.now_us);
  });
  ctx.subscribe<authority_t>(channel::kAuthority, [this, &ctx](const authority_t& a, const ReceiveInfo& i) {
    servo_->on_authority(a, i.now_us);
    command_if_due(ctx, i.now_us);  // the verdict a waiting target needed
  });
  ctx.subscribe<command_lease_t>(channel::kLease,
                                 [this](const command_lease_t& l, const ReceiveInfo& i) { servo_->on_lease(l, i.now_us); });
  // A shadow servo never owns TETHER_COMMAND, so whoever commands there is nothing to it.
  if (!options_.servo.shadow)
    ctx.subscribe<joint_command_t>(channel::kCommand, [this, &ctx](const joint_command_t& c, const ReceiveInfo& i) {
      const bool was = servo_->in_conflict();
      const int64_t intruders = servo_->intruder_commands();
      servo_->on_command_heard(c, i.now_us);
      if (!was && servo_->in_conflict())
        ctx.log("the authority announced another servo ('" + c.owner + "') for TETHER_COMMAND: standing by");
      if (servo_->intruder_commands() > intruders) {
        ctx.counters().add("intruder_commands");
        if (intruders == 0)
          ctx.log("'" + c.owner + "' publishes on TETHER_COMMAND while we hold the follower: ignored by the follower");
      }
    });
  ctx.add_timer("counters", kMicrosPerSecond / 5, [this, &ctx](Micros) {
    auto& c = ctx.counters();
    c.add("state.foreign_ignored", servo_->foreign_states() - c.get("state.foreign_ignored"));
    c.add("state.stale_ignored", servo_->stale_states() - c.get("state.stale_ignored"));
    c.add("authority.stale_ignored", servo_->stale_authority() - c.get("authority.stale_ignored"));
    c.add("command.awaited_verdict", servo_->awaited_verdicts() - c.get("command.awaited_verdict"));
  });
  command_timer_ = ctx.add_timer("command", options_.servo.period_us(), [this, &ctx](Micros now) { command(ctx, now); });
}

void ServoNode::command(NodeContext& ctx, Micros now) {
  if (auto c = servo_->step(now)) {
    ctx.publish(command_channel(), *c);
    for (int bit = 0; bit < 10; ++bit)
      if (c->limiting & (1 << bit)) ctx.counters().add(limit_keys_[static_cast<size_t>(bit)]);
  } else {
    ctx.counters().add(servo_->in_conflict() ? "standby.conflict" : "standby.no_state");
  }
}

// Event-driven: a new target is commanded now (once the core says a step is due: the authority's
// verdict on its sample is in), not up to a period later when the timer comes round; the timer
// restarts at the floor, so between targets it keeps commanding toward the last one (holds,
// timeouts, the ramp, and the motion between 90 Hz samples) while the command rate stays at most
// max(target rate, servo.rate_hz).
void ServoNode::command_if_due(NodeContext& ctx, Micros now) {
  if (!servo_->step_due(now)) return;
  ctx.counters().add("command.on_target");
  command(ctx, now);
  ctx.restart_timer(command_timer_, options_.servo.floor_us());
}

void ServoNode::on_shutdown(NodeContext& ctx) {
  if (servo_) {
    if (auto c = servo_->shutdown_command(ctx.now_us())) ctx.publish(command_channel(), *c);  // HOLD on the way out
  }
}

Health ServoNode::health() const {
  if (servo_ && servo_->in_conflict())
    return {heartbeat_t::STATUS_ERROR, "conflict: '" + servo_->conflict_owner() + "' holds TETHER_COMMAND; not commanding"};
  if (servo_ && servo_->intruder_seen_us() >= 0)
    return {heartbeat_t::STATUS_WARN, "intruder '" + servo_->intruder_owner() + "' seen on TETHER_COMMAND"};
  return {heartbeat_t::STATUS_OK, "commanding"};
}

}  // namespace tether

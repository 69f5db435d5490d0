#include "services/planner/planner_node.hpp"

#include <set>

#include "common/channels.hpp"
#include "common/robot/robot_description.hpp"
#include "common/wire_names.hpp"

namespace tether {

PlannerNodeOptions PlannerNodeOptions::from(Config& cfg, const std::string& base_dir) {
  PlannerNodeOptions o;
  o.robot_config = resolve_path(
      cfg.get_string({"planner.robot", "path", "the robot TOML; \"\" = the shipped robot `--robot` names"}, ""), base_dir);
  o.scene = resolve_path(cfg.get_string({"planner.scene", "path",
                                         "MJCF scene whose static geoms are obstacles (use the servo's); \"\" = the shipped "
                                         "scene of `--robot`"},
                                        ""),
                         base_dir);
  o.planner = PlannerConfig::from(cfg);
  return o;
}

PlannerNode::PlannerNode(PlannerNodeOptions options, const ObstacleReader& read_obstacles) : options_(std::move(options)) {
  const RobotDescription robot = RobotDescription::load(options_.robot_config);
  // The fingers count here (the servo leaves them out so they can reach around an object).
  RobotModelOptions mo;
  mo.base_link = robot.base_link;
  mo.tip_link = robot.tip_link;
  mo.off_chain_envelopes = true;
  model_ = std::make_unique<RobotModel>(RobotModel::load_urdf_file(robot.urdf, mo));
  const std::vector<Obstacle> obstacles = scene_obstacles_for(*model_, options_.scene, read_obstacles, "planner");
  // The same checker (pairs, allowed-collision matrix, obstacles) as the servo builds.
  collision_ = std::make_unique<CollisionChecker>(*model_, obstacles);
  motion_ = std::make_unique<MotionPlanner>(*model_, *collision_, options_.planner.motion);
  core_ = std::make_unique<Planner>(*motion_, options_.planner, robot.home);
}

PlannerNode::~PlannerNode() = default;

void PlannerNode::setup(NodeContext& ctx) {
  ctx.subscribe_latest<follower_state_t>(
      channel::kState, [this](const follower_state_t& s, const ReceiveInfo& i) { core_->on_state(s, i.now_us); });
  ctx.subscribe<authority_t>(channel::kAuthority, [this, &ctx](const authority_t& a, const ReceiveInfo& i) {
    core_->on_authority(a, i.now_us);
    if (core_->transition_due(i.now_us)) {
      // A pause, resume or abort is acted on and published at once, not at the next timer.
      if (const joint_target_t* t = core_->step(i.now_us)) ctx.publish(channel::kJointTarget, *t);
      if (core_->take_changed()) publish_status(ctx, i.now_us);
    }
  });
  ctx.subscribe<plan_request_t>(channel::kPlanRequest, [this, &ctx](const plan_request_t& r, const ReceiveInfo& i) {
    const std::string refused = core_->on_request(r, i.now_us);
    if (!refused.empty()) {
      ctx.counters().add("request.refused_busy");
      ctx.log("refused request '" + r.label + "' from " + r.source + ": " + refused);
      return;
    }
    ctx.counters().add("request.accepted");
    const PlanOutcome& p = core_->last_plan();
    if (core_->state() == plan_status_t::STATE_FAILED) {
      ctx.counters().add(std::string("plan.failed.") + plan_failure_name(p.failure));
      ctx.log("plan '" + r.label + "' failed: " + core_->reason());
    } else if (core_->leading()) {
      ctx.log("plan '" + r.label + "': " + std::to_string(p.waypoints.size()) + " waypoints, " +
              std::to_string(p.path_length_rad).substr(0, 5) + " rad (straight " +
              std::to_string(p.straight_length_rad).substr(0, 5) + "), " + std::to_string(p.trajectory->duration()).substr(0, 5) +
              " s, planned in " + std::to_string(p.planning_time_s * 1000).substr(0, 5) + " ms");
    }
    if (const joint_target_t* t = core_->step(i.now_us)) ctx.publish(channel::kJointTarget, *t);
    if (core_->take_changed()) publish_status(ctx, i.now_us);
  });
  ctx.add_timer("target", period_from_rate_hz(options_.planner.rate_hz), [this, &ctx](Micros now) {
    if (const joint_target_t* t = core_->step(now)) ctx.publish(channel::kJointTarget, *t);
    if (core_->take_changed()) publish_status(ctx, now);
  });
  ctx.add_timer("status", period_from_rate_hz(options_.planner.status_rate_hz),
                [this, &ctx](Micros now) { publish_status(ctx, now); });
}

void PlannerNode::publish_status(NodeContext& ctx, Micros now) {
  plan_status_t s = core_->status(now);
  s.seq = status_seq_++;
  ctx.publish(channel::kPlan, s);
}

Health PlannerNode::health() const {
  if (core_->state() == plan_status_t::STATE_FAILED || core_->state() == plan_status_t::STATE_ABORTED)
    return {heartbeat_t::STATUS_WARN, "last plan: " + core_->reason()};
  if (core_->leading()) return {heartbeat_t::STATUS_OK, core_->state() == plan_status_t::STATE_PAUSED ? "paused" : "executing"};
  return {heartbeat_t::STATUS_OK, "idle"};
}

}  // namespace tether

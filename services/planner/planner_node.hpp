#pragma once
// tether-planner on the bus: TETHER_PLAN_REQUEST, TETHER_STATE and TETHER_AUTHORITY in;
// TETHER_JOINT_TARGET (while a plan executes or is paused, at planner.rate_hz) and TETHER_PLAN
// (status at planner.status_rate_hz and on every change) out. The servo tracks the joint
// targets in its joint mode, so planned motion passes the same velocity, acceleration,
// joint-limit and collision limits and the same authority as teleoperation; the mapper yields
// while TETHER_PLAN says the planner leads. The robot model and the scene's obstacles are the
// servo's (the same files, the same FCL pairs).
#include <memory>
#include <string>

#include "common/node.hpp"
#include "services/planner/planner.hpp"
#include "services/servo/servo_node.hpp"  // ObstacleReader

namespace tether {

struct PlannerNodeOptions {
  std::string robot_config;  // sim/models/<robot>/<robot>.toml
  std::string scene;         // MJCF scene whose static geoms are obstacles ("" = none)
  PlannerConfig planner;
  static PlannerNodeOptions from(Config& cfg, const std::string& base_dir);
};

class PlannerNode final : public Node {
 public:
  PlannerNode(PlannerNodeOptions options, const ObstacleReader& read_obstacles);
  ~PlannerNode() override;
  std::string service_name() const override { return "planner"; }
  void setup(NodeContext& ctx) override;
  Health health() const override;
  const Planner& core() const { return *core_; }
  const MotionPlanner& motion() const { return *motion_; }

 private:
  void publish_status(NodeContext& ctx, Micros now);
  PlannerNodeOptions options_;
  std::unique_ptr<RobotModel> model_;
  std::unique_ptr<CollisionChecker> collision_;
  std::unique_ptr<MotionPlanner> motion_;
  std::unique_ptr<Planner> core_;
  int64_t status_seq_ = 0;
};

}  // namespace tether

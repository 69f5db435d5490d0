#pragma once
// tether-servo on the bus: TETHER_TARGET, TETHER_STATE, TETHER_AUTHORITY and every
// TETHER_COMMAND heard in; TETHER_COMMAND at its rate out (HOLD on shutdown). The robot model and
// the scene's obstacles come from files, so nothing is specific to one arm.
#include <memory>

#include "common/collision_checker.hpp"
#include "common/node.hpp"
#include "services/servo/servo.hpp"

namespace tether {

struct ServoNodeOptions {
  std::string robot_config;  // sim/models/<robot>/<robot>.toml
  std::string scene;         // MJCF scene for static obstacles ("" = no scene collision)
  bool self_collision = true;
  ServoConfig servo;
  static ServoNodeOptions from(Config& cfg, const std::string& base_dir);
};

class ServoNode final : public Node {
 public:
  explicit ServoNode(ServoNodeOptions options);
  ~ServoNode() override;
  std::string service_name() const override { return "servo"; }
  void setup(NodeContext& ctx) override;
  void on_shutdown(NodeContext& ctx) override;
  Health health() const override;
  const Servo& core() const { return *servo_; }

 private:
  ServoNodeOptions options_;
  std::unique_ptr<RobotModel> model_;
  std::unique_ptr<CollisionChecker> collision_;
  std::unique_ptr<Servo> servo_;
  std::string instance_;
};

}  // namespace tether

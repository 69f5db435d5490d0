#pragma once
// tether-servo on the bus: TETHER_TARGET, TETHER_STATE, TETHER_AUTHORITY and every
// TETHER_COMMAND heard in; TETHER_COMMAND out on every new target (servo.command_on_target) and
// at its rate when none arrives (HOLD on shutdown). The robot model and
// the scene's obstacles come from files, so nothing is specific to one arm. The servo does not
// know how a scene file is read: its obstacles come through an ObstacleReader (the MuJoCo one is
// sim/follower/scene_obstacles.hpp's read_scene_obstacles), so the servo links no simulator.
#include <array>
#include <functional>
#include <memory>
#include <set>
#include <string>
#include <vector>

#include "common/channels.hpp"
#include "common/node.hpp"
#include "common/robot/collision_checker.hpp"
#include "services/servo/servo.hpp"

namespace tether {

// The static obstacles of a scene file, in the frame of body `base_body`, leaving out the robot's
// own bodies. Throws with a one-line reason.
using ObstacleReader = std::function<std::vector<Obstacle>(const std::string& scene, const std::string& base_body,
                                                           const std::set<std::string>& robot_bodies)>;

// The obstacles of `scene` for this robot (its own bodies left out); none when scene is "".
// Throws when a scene is named but no reader was given. The servo and the planner read theirs so.
std::vector<Obstacle> scene_obstacles_for(const RobotModel& model, const std::string& scene, const ObstacleReader& read,
                                          const std::string& who);

struct ServoNodeOptions {
  std::string robot_config;  // sim/models/<robot>/<robot>.toml
  std::string scene;         // MJCF scene for static obstacles ("" = no scene collision)
  bool self_collision = true;
  ServoConfig servo;
  // In-process only, never from a config file: a lockstep collection's demonstration perturbation
  // (session/demo_perturbation.hpp) changes each target before the servo sees it. Empty = none.
  std::function<void(target_t&, Micros now_us)> perturb_target;
  static ServoNodeOptions from(Config& cfg, const std::string& base_dir);
};

class ServoNode final : public Node {
 public:
  // read_obstacles may be empty when options.scene is (no scene collision).
  ServoNode(ServoNodeOptions options, const ObstacleReader& read_obstacles);
  ~ServoNode() override;
  std::string service_name() const override { return "servo"; }
  void setup(NodeContext& ctx) override;
  void on_shutdown(NodeContext& ctx) override;
  Health health() const override;
  const Servo& core() const { return *servo_; }

 private:
  // TETHER_COMMAND, or TETHER_COMMAND_SHADOW in shadow (servo.shadow): the one place that decides.
  const char* command_channel() const { return options_.servo.shadow ? channel::kCommandShadow : channel::kCommand; }
  joint_target_t remote_joint_target_;  // a leader arm on another host: its trace read on this host's clock
  void command(NodeContext& ctx, Micros now);
  void command_if_due(NodeContext& ctx, Micros now);

  ServoNodeOptions options_;
  std::unique_ptr<RobotModel> model_;
  std::unique_ptr<CollisionChecker> collision_;
  std::unique_ptr<Servo> servo_;
  std::string instance_;
  NodeContext::TimerId command_timer_ = 0;
  // "limit.bit<k>", made once: the counter key is not rebuilt on every command.
  std::array<std::string, 10> limit_keys_ = {"limit.bit0", "limit.bit1", "limit.bit2", "limit.bit3", "limit.bit4",
                                             "limit.bit5", "limit.bit6", "limit.bit7", "limit.bit8", "limit.bit9"};
};

}  // namespace tether

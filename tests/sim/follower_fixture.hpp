#pragma once
// Helpers for follower tests: the shipped configs, commands, and a scripted pick/place driven
// by KDL IK (the "scripted joint trajectory" of the follower issue).
#include <kdl/chainiksolverpos_lma.hpp>

#include <functional>

#include "common/robot/robot_model.hpp"
#include "sim/follower/follower.hpp"

namespace tether::testing {

inline FollowerConfig shipped_follower_config(const std::string& robot = "arm7") {
  FollowerConfig c;
  c.robot_config = std::string(TETHER_SOURCE_DIR) + "/sim/models/" + robot + "/" + robot + ".toml";
  c.scene = std::string(TETHER_SOURCE_DIR) + "/sim/scenes/pick_place_" + robot + ".xml";
  return c;
}

inline joint_command_t position_command(const MujocoFollower& f, const std::string& owner, int64_t lease, int64_t seq,
                                        const std::vector<double>& q, double gripper, Micros now) {
  joint_command_t c{};
  c.seq = seq;
  c.trace.utime_command = now;
  c.trace.device_seq = -1;
  c.owner = owner;
  c.lease_id = lease;
  c.lease_expiry_utime = 0;
  c.mode = joint_command_t::MODE_POSITION;
  c.authority_state = 2;
  c.num_joints = static_cast<int16_t>(q.size());
  c.joint_names = f.joint_names();
  c.position = q;
  c.velocity.assign(q.size(), 0.0);
  c.gripper_opening = gripper;
  c.scale_authority = c.scale_joint_limit = c.scale_velocity = c.scale_singularity = c.scale_collision = 1;
  return c;
}

// What the authority tells the follower: motion allowed (ACTIVE) and `owner` holds the lease.
// The follower forgets both after its authority timeout, so loops call this every command.
inline void authorize(MujocoFollower& f, const std::string& owner, Micros now, int8_t state = 2 /* ACTIVE */) {
  f.on_authority(state, now, now);
  f.on_lease(owner, now, now);
}

// Drives the follower through waypoints of the TCP (straight lines, IK at every command) at
// 500 Hz, from its current pose. Each waypoint: position, yaw about the vertical of a
// pointing-down TCP, gripper opening, seconds to get there.
struct Waypoint {
  Eigen::Vector3d p;
  double yaw;
  double gripper;
  double seconds;
};

class ScriptedArm {
 public:
  explicit ScriptedArm(MujocoFollower& f)
      : f_(f),
        model_(RobotModel::load_urdf_file(f.robot().urdf, {f.robot().base_link, f.robot().tip_link})),
        ik_(model_.chain()) {
    q_ = f.measured_positions();
  }
  // Runs the waypoints; `now` advances in 2 ms command periods. on_tick is called after each.
  void run(const std::vector<Waypoint>& wps, Micros& now, const std::function<void()>& on_tick = {}) {
    Eigen::Isometry3d from = model_.forward_kinematics(Eigen::Map<Eigen::VectorXd>(q_.data(), q_.size()));
    double from_yaw = yaw_of(from), from_grip = grip_;
    for (const auto& w : wps) {
      const int n = std::max(1, static_cast<int>(w.seconds * 500));
      for (int k = 1; k <= n; ++k) {
        const double s = static_cast<double>(k) / n;
        const Eigen::Vector3d p = from.translation() + s * (w.p - from.translation());
        const double yaw = from_yaw + s * (w.yaw - from_yaw);
        grip_ = from_grip + s * (w.gripper - from_grip);
        solve(p, yaw);
        now += 2000;
        authorize(f_, "script", now);
        f_.apply_command(position_command(f_, "script", 1, seq_++, q_, grip_, now), now);
        f_.advance_to(now);
        if (on_tick) on_tick();
      }
      from.translation() = w.p;
      from_yaw = w.yaw;
      from_grip = w.gripper;
    }
  }

 private:
  static double yaw_of(const Eigen::Isometry3d& T) {
    const Eigen::Vector3d x = T.linear().col(0);
    return std::atan2(x.y(), x.x());
  }
  void solve(const Eigen::Vector3d& p, double yaw) {
    KDL::Frame target(KDL::Rotation::RotZ(yaw) * KDL::Rotation::RotX(M_PI), KDL::Vector(p.x(), p.y(), p.z()));
    KDL::JntArray seed(q_.size()), out(q_.size());
    for (size_t i = 0; i < q_.size(); ++i) seed(i) = q_[i];
    if (ik_.CartToJnt(seed, target, out) >= 0)
      for (size_t i = 0; i < q_.size(); ++i) q_[i] = out(i);
  }
  MujocoFollower& f_;
  RobotModel model_;
  KDL::ChainIkSolverPos_LMA ik_;
  std::vector<double> q_;
  double grip_ = 1.0;
  int64_t seq_ = 0;
};

// The pick/place script for a cube at `cube` (base frame) with yaw `cube_yaw`, released at `drop`.
inline std::vector<Waypoint> pick_and_place(const Eigen::Vector3d& cube, double cube_yaw, const Eigen::Vector2d& drop) {
  const double h = cube.z();
  return {
      {{cube.x(), cube.y(), 0.15}, cube_yaw, 1.0, 1.2},  // above the cube, fingers across its faces
      {{cube.x(), cube.y(), h}, cube_yaw, 1.0, 0.8},     // down around it
      {{cube.x(), cube.y(), h}, cube_yaw, 0.0, 0.5},     // close
      {{cube.x(), cube.y(), h}, cube_yaw, 0.0, 0.3},     // settle the grasp
      {{cube.x(), cube.y(), 0.15}, cube_yaw, 0.0, 0.8},  // lift
      {{drop.x(), drop.y(), 0.15}, 0.0, 0.0, 1.5},       // carry
      {{drop.x(), drop.y(), h + 0.004}, 0.0, 0.0, 0.8},  // lower
      {{drop.x(), drop.y(), h + 0.004}, 0.0, 1.0, 0.4},  // open
      {{drop.x(), drop.y(), 0.15}, 0.0, 1.0, 0.8},       // retreat
  };
}

}  // namespace tether::testing

#pragma once
// What a pick/place policy sees and does, defined once: tether-dataset builds training frames with
// these functions and tether-policy builds its inputs with the same ones, so training and
// deployment cannot disagree about a feature.
//
// Observation fields (name, width; base frame unless said otherwise):
//   tcp_pos 3 [m], tcp_quat 4 (w,x,y,z, w >= 0), tcp_rot6d 6 (the first two columns of the TCP
//   rotation: continuous everywhere, unlike a quaternion, whose w >= 0 sign choice flips exactly
//   at the gripper-down pose where w ~ 0), gripper_opening 1 [0..1], gripper_closed 1 (opening
//   under 0.7: a grasp under way or made; a continuous opening invites the policy to copy its own
//   gripper, which closes it in mid-air),
//   cube_pos_rel 3 [m] (cube minus TCP), cube_quat_rel 4 (cube in the TCP frame, w >= 0),
//   cube_yaw_rel 1 [rad] (cube yaw minus TCP yaw, folded by the cube's 90-degree symmetry into
//   [-pi/4, pi/4): the yaw the gripper still has to turn), goal_pos_rel 3 [m] (goal zone centre
//   minus TCP), joint_pos N [rad], target_pos_rel 3 [m] (the leader's current TCP target minus the
//   TCP: the mapper's target in a recording, the policy's own integrated target when it leads; the
//   controller state a target_step label depends on and the TCP alone does not show).
// Action (7): dpos 3 [m] (target minus TCP), drot 3 [rad] (rotation vector of target * TCP^-1),
//   gripper 1 [0..1] (commanded opening). The target is the mapper's (or the policy's) TCP target,
//   so an action is "where the TCP should be now", relative to where it is.
#include <Eigen/Geometry>
#include <string>
#include <vector>

#include <tether/all_types.hpp>

#include "common/clock.hpp"

namespace tether {

struct Observation {
  Micros utime_state = 0;  // [us, host clock] follower state stamp
  Micros utime_task = 0;   // [us, host clock] task state stamp
  Eigen::Isometry3d tcp = Eigen::Isometry3d::Identity();
  double gripper_opening = 1;
  Eigen::Isometry3d cube = Eigen::Isometry3d::Identity();
  Eigen::Isometry3d goal = Eigen::Isometry3d::Identity();  // goal zone centre (task state)
  std::vector<double> joints;
  Eigen::Vector3d target_rel = Eigen::Vector3d::Zero();  // [m] the leader's current target minus the TCP
};

Observation observation_from(const follower_state_t& s, const task_state_t& t);

struct FieldSpec {
  std::string name;
  int width;
};
// Every field this project can give, in a fixed order, for an arm with num_joints joints.
std::vector<FieldSpec> observation_fields(int num_joints);
// Throws std::invalid_argument naming the field for an unknown name.
std::vector<double> field_values(const Observation& o, const std::string& name);
int field_width(const std::string& name, int num_joints);
std::vector<double> feature_vector(const Observation& o, const std::vector<std::string>& fields);

inline constexpr int kActionWidth = 7;
inline const char* const kActionNames[kActionWidth] = {"dx", "dy", "dz", "rx", "ry", "rz", "gripper"};

struct Action {
  Eigen::Vector3d dpos = Eigen::Vector3d::Zero();
  Eigen::Vector3d drot = Eigen::Vector3d::Zero();
  double gripper = 1;
  std::vector<double> to_vector() const;
  static Action from_vector(const std::vector<double>& v);  // throws unless 7 finite values
};
Action action_from_target(const Eigen::Isometry3d& target, double gripper_target, const Eigen::Isometry3d& tcp);
Eigen::Isometry3d target_from_action(const Action& a, const Eigen::Isometry3d& tcp);

double yaw_of(const Eigen::Matrix3d& R);
// Cube yaw minus TCP yaw, folded into [-pi/4, pi/4).
double cube_yaw_relative(const Eigen::Isometry3d& cube, const Eigen::Isometry3d& tcp);

}  // namespace tether

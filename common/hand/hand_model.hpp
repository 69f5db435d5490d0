#pragma once
// A dexterous robot hand for retargeting: its URDF (urdfdom) turned into one KDL chain per finger
// from the palm to the fingertip, the mimic couplings (a coupled joint is not a variable), joint
// limits, fingertip positions with their Jacobians, and self-collision distances (FCL) between
// the links' capsules with their gradients. Everything is in the palm frame. Which hand, which
// fingers, which link pairs may touch: the hand's TOML (sim/models/hand16/hand16.toml).
//
// Variables vs joints: joints are every revolute joint of the fingers (16 on hand16), in the
// TOML's finger order; variables are the independent ones (13): a mimic joint is
// multiplier * its leader + offset, as URDF <mimic> says.
#include <Eigen/Core>
#include <Eigen/Geometry>
#include <array>
#include <kdl/chain.hpp>
#include <limits>
#include <memory>
#include <string>
#include <vector>

#include "common/robot/robot_model.hpp"

namespace tether {

class HandModel {
 public:
  struct Finger {
    std::string name;  // thumb index middle ring (the human finger driving it)
    std::string tip_link;
    KDL::Chain chain;               // palm -> tip
    std::vector<int> joints;        // joint index of each movable segment, chain order
    std::vector<int> segment_body;  // collision body index of each segment (-1: none)
  };
  // One collision body: a capsule (segment a-b, radius) or a box, fixed in a link.
  struct Body {
    std::string link;
    int finger = -1;   // -1: the palm
    int segment = -1;  // the finger chain segment whose frame it moves with
    std::shared_ptr<fcl::CollisionGeometry<double>> geometry;
    Eigen::Isometry3d link_from_shape = Eigen::Isometry3d::Identity();
    double bounding_radius = 0;  // of a sphere around the shape's origin
    std::string description;
  };
  struct Pair {
    int a, b;
  };
  // Fingertips (and the per-link frames collision needs) at one configuration.
  struct Kinematics {
    std::vector<Eigen::Vector3d> tips;                                    // per finger, palm frame
    std::vector<Eigen::Matrix<double, 3, Eigen::Dynamic>> tip_jacobians;  // per finger, 3 x variables
    // per finger, per segment: frame, and per movable segment the joint axis and origin
    std::vector<std::vector<Eigen::Isometry3d>> segment_frames;
    std::vector<std::vector<Eigen::Vector3d>> joint_axes, joint_origins;
  };
  struct Distance {
    double distance_m = std::numeric_limits<double>::infinity();                           // signed: negative = penetration
    Eigen::Vector3d point_a = Eigen::Vector3d::Zero(), point_b = Eigen::Vector3d::Zero();  // palm frame
    Eigen::Vector3d direction = Eigen::Vector3d::Zero();  // unit: moving a along it increases the distance
    bool exact = false;                                   // false: a bounding-sphere lower bound (far apart), no points
  };

  // Throws std::runtime_error with a one-line reason (missing file, a finger whose tip link is
  // not below the palm, a mimic of a joint outside the fingers, a collision shape that is not
  // a box or a capsule written as cylinder plus end spheres).
  static HandModel load(const std::string& toml_path);

  const std::string& name() const { return name_; }
  const std::string& palm_link() const { return palm_link_; }
  const std::vector<Finger>& fingers() const { return fingers_; }
  int finger_index(const std::string& name) const;  // -1 if none
  int num_joints() const { return static_cast<int>(limits_.size()); }
  int num_variables() const { return static_cast<int>(variable_joint_.size()); }
  const std::vector<JointLimits>& joint_limits() const { return limits_; }
  std::vector<std::string> joint_names() const;
  // The variable a joint follows, and how (joint = multiplier * variable + offset).
  int joint_variable(int joint) const { return joint_variable_[joint]; }
  double joint_multiplier(int joint) const { return joint_multiplier_[joint]; }
  bool is_mimic(int joint) const {
    return joint_multiplier_[joint] != 1.0 || joint_offset_[joint] != 0.0 || variable_joint_[joint_variable_[joint]] != joint;
  }
  int variable_joint(int variable) const { return variable_joint_[variable]; }
  // Variable bounds: the leader joint's limits intersected with every follower's, mapped back.
  const Eigen::VectorXd& variable_lower() const { return var_lower_; }
  const Eigen::VectorXd& variable_upper() const { return var_upper_; }
  std::vector<int> finger_variables(int finger) const;
  Eigen::Vector3d knuckle(const std::string& finger) const;  // the TOML's knuckle_<finger>

  Eigen::VectorXd joints_from_variables(const Eigen::VectorXd& v) const;
  // The independent joints of q (a mimic's own value is ignored).
  Eigen::VectorXd variables_from_joints(const Eigen::VectorXd& q) const;

  // Fingertips; Jacobians (with respect to the variables) only when asked.
  void kinematics(const Eigen::VectorXd& v, Kinematics& out, bool jacobians) const;
  Kinematics kinematics(const Eigen::VectorXd& v, bool jacobians = false) const {
    Kinematics k;
    kinematics(v, k, jacobians);
    return k;
  }
  // Position Jacobian (3 x variables) of a point fixed in a finger's segment.
  void point_jacobian(const Kinematics& k, int finger, int segment, const Eigen::Vector3d& p,
                      Eigen::Matrix<double, 3, Eigen::Dynamic>& out) const;

  const std::vector<Body>& bodies() const { return bodies_; }
  const std::vector<Pair>& self_pairs() const { return pairs_; }
  Eigen::Isometry3d body_pose(const Kinematics& k, int body) const;
  // Signed distance of one checked pair. With exact_below_m, a pair whose bounding spheres are
  // at least that far apart gets the sphere distance (a lower bound) and no FCL call.
  Distance pair_distance(const Kinematics& k, const Pair& p,
                         double exact_below_m = std::numeric_limits<double>::infinity()) const;
  // Minimum signed distance over every checked pair (exact), and which pair.
  double min_self_distance(const Kinematics& k, int* pair_index = nullptr) const;

 private:
  std::string name_, palm_link_;
  std::vector<Finger> fingers_;
  std::vector<JointLimits> limits_;
  std::vector<int> joint_variable_;
  std::vector<double> joint_multiplier_, joint_offset_;
  std::vector<int> variable_joint_;
  Eigen::VectorXd var_lower_, var_upper_;
  std::vector<std::pair<std::string, Eigen::Vector3d>> knuckles_;
  std::vector<Body> bodies_;
  std::vector<Pair> pairs_;
};

}  // namespace tether

#pragma once
// The robot model every stage shares: a URDF (urdfdom) turned into a KDL chain between a base
// and a tip link (plus an optional TCP offset), the chain's joint limits, forward kinematics,
// and the URDF collision geometry of every link as FCL shapes. Nothing here knows a particular
// robot: joint count, names and limits all come from the file.
#include <Eigen/Geometry>
#include <kdl/chain.hpp>
#include <kdl/chainfksolverpos_recursive.hpp>
#include <memory>
#include <string>
#include <vector>

namespace fcl {
template <typename S>
class CollisionGeometry;
}

namespace tether {

struct JointLimits {
  std::string name;
  double lower, upper;  // [rad or m]
  double velocity;      // [rad/s or m/s]
  double effort;        // [N m or N]
  bool continuous;
};

// One collision primitive of one link, in that link's frame.
struct CollisionShape {
  std::string link;
  std::shared_ptr<fcl::CollisionGeometry<double>> geometry;
  Eigen::Isometry3d link_from_shape;
  std::string description;  // "cylinder r=0.06 l=0.2"
};

struct RobotModelOptions {
  std::string base_link = "base_link";
  std::string tip_link = "tcp";
  Eigen::Isometry3d tip_offset = Eigen::Isometry3d::Identity();  // extra TCP offset after the tip
  // Also give each chain link the collision shapes of links that hang off it by a fixed or a
  // prismatic joint (a gripper's fingers), as their envelope over the joint's travel. The servo
  // leaves them out on purpose (fingers must reach around an object on the table); the planner
  // needs them (a finger must not sweep through an obstacle on the way home).
  bool off_chain_envelopes = false;
};

class RobotModel {
 public:
  // Throws std::runtime_error with a one-line reason (missing file, parse error, no path from
  // base to tip, a joint without limits, unsupported joint type).
  static RobotModel load_urdf_file(const std::string& path, const RobotModelOptions& options = {});
  static RobotModel load_urdf_string(const std::string& xml, const RobotModelOptions& options = {},
                                     const std::string& source = "<string>");

  // KDL's solver keeps a reference to the chain it was made from: copies and moves rebuild it
  // against their own chain (a defaulted move would leave it pointing at the moved-from one).
  RobotModel(const RobotModel& o);
  RobotModel(RobotModel&& o) noexcept;
  RobotModel& operator=(const RobotModel& o);
  RobotModel& operator=(RobotModel&& o) noexcept;
  ~RobotModel();

  const std::string& name() const { return name_; }
  const std::string& base_link() const { return options_.base_link; }
  const std::string& tip_link() const { return options_.tip_link; }
  const KDL::Chain& chain() const { return chain_; }
  int num_joints() const { return static_cast<int>(limits_.size()); }
  const std::vector<JointLimits>& joint_limits() const { return limits_; }
  std::vector<std::string> joint_names() const;

  // TCP pose in the base frame. q.size() must equal num_joints().
  Eigen::Isometry3d forward_kinematics(const Eigen::VectorXd& q) const;
  // Pose of every chain segment's link in the base frame, in chain order (link names in
  // segment_links()).
  std::vector<Eigen::Isometry3d> link_poses(const Eigen::VectorXd& q) const;
  const std::vector<std::string>& segment_links() const { return segment_links_; }

  // Collision shapes of the links on the chain (including fixed links such as the hand).
  const std::vector<CollisionShape>& collision_shapes() const { return shapes_; }
  // Joint-adjacent link pairs (parent/child): excluded from self-collision checks.
  bool adjacent(const std::string& a, const std::string& b) const;

 private:
  RobotModel() = default;
  std::string name_;
  RobotModelOptions options_;
  KDL::Chain chain_;
  std::vector<JointLimits> limits_;
  std::vector<std::string> segment_links_;
  std::vector<CollisionShape> shapes_;
  std::vector<std::pair<std::string, std::string>> adjacent_;
  std::unique_ptr<KDL::ChainFkSolverPos_recursive> fk_;
};

Eigen::Isometry3d to_eigen(const KDL::Frame& f);

}  // namespace tether

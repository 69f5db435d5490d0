#include "services/policy/observation.hpp"

#include <cmath>
#include <stdexcept>

#include "common/frames.hpp"

namespace tether {

namespace {
std::vector<double> quat_values(Eigen::Quaterniond q) {
  q.normalize();
  if (q.w() < 0) q.coeffs() *= -1;  // one sign per rotation: the network must not see both
  return {q.w(), q.x(), q.y(), q.z()};
}
}  // namespace

Observation observation_from(const follower_state_t& s, const task_state_t& t) {
  Observation o;
  o.utime_state = s.trace.utime_state;
  o.utime_task = t.trace.utime_state;
  o.tcp = to_isometry(s.tcp_pose);
  o.gripper_opening = s.gripper_opening;
  o.cube = to_isometry(t.object_pose);
  o.goal = to_isometry(t.goal_pose);
  o.joints.assign(s.position.begin(), s.position.end());
  return o;
}

std::vector<FieldSpec> observation_fields(int num_joints) {
  return {{"tcp_pos", 3},        {"tcp_quat", 4},           {"tcp_rot6d", 6},     {"gripper_opening", 1},
          {"gripper_closed", 1}, {"cube_pos_rel", 3},       {"cube_quat_rel", 4}, {"cube_yaw_rel", 1},
          {"goal_pos_rel", 3},   {"joint_pos", num_joints}, {"target_pos_rel", 3}};
}

int field_width(const std::string& name, int num_joints) {
  for (const auto& f : observation_fields(num_joints))
    if (f.name == name) return f.width;
  throw std::invalid_argument("unknown observation field '" + name + "'");
}

double yaw_of(const Eigen::Matrix3d& R) {
  return std::atan2(R(1, 0), R(0, 0));
}

double cube_yaw_relative(const Eigen::Isometry3d& cube, const Eigen::Isometry3d& tcp) {
  const double quarter = M_PI / 2;
  double d = yaw_of(cube.linear()) - yaw_of(tcp.linear());
  d = std::fmod(d + quarter / 2, quarter);
  if (d < 0) d += quarter;
  return d - quarter / 2;
}

std::vector<double> field_values(const Observation& o, const std::string& name) {
  const Eigen::Vector3d p = o.tcp.translation();
  if (name == "tcp_pos") return {p.x(), p.y(), p.z()};
  if (name == "tcp_quat") return quat_values(Eigen::Quaterniond(o.tcp.linear()));
  if (name == "tcp_rot6d") {
    const Eigen::Matrix3d R = o.tcp.linear();
    return {R(0, 0), R(1, 0), R(2, 0), R(0, 1), R(1, 1), R(2, 1)};
  }
  if (name == "gripper_opening") return {o.gripper_opening};
  if (name == "gripper_closed") return {o.gripper_opening < 0.7 ? 1.0 : 0.0};
  if (name == "cube_pos_rel") {
    const Eigen::Vector3d d = o.cube.translation() - p;
    return {d.x(), d.y(), d.z()};
  }
  if (name == "cube_quat_rel") return quat_values(Eigen::Quaterniond(o.tcp.linear().transpose() * o.cube.linear()));
  if (name == "cube_yaw_rel") return {cube_yaw_relative(o.cube, o.tcp)};
  if (name == "goal_pos_rel") {
    const Eigen::Vector3d d = o.goal.translation() - p;
    return {d.x(), d.y(), d.z()};
  }
  if (name == "joint_pos") return o.joints;
  if (name == "target_pos_rel") return {o.target_rel.x(), o.target_rel.y(), o.target_rel.z()};
  throw std::invalid_argument("unknown observation field '" + name + "'");
}

std::vector<double> feature_vector(const Observation& o, const std::vector<std::string>& fields) {
  std::vector<double> out;
  for (const auto& f : fields) {
    const auto v = field_values(o, f);
    out.insert(out.end(), v.begin(), v.end());
  }
  return out;
}

std::vector<double> Action::to_vector() const {
  return {dpos.x(), dpos.y(), dpos.z(), drot.x(), drot.y(), drot.z(), gripper};
}

Action Action::from_vector(const std::vector<double>& v) {
  if (v.size() != kActionWidth) throw std::invalid_argument("an action has 7 values, got " + std::to_string(v.size()));
  for (double x : v)
    if (!std::isfinite(x)) throw std::invalid_argument("action value is not finite");
  Action a;
  a.dpos = {v[0], v[1], v[2]};
  a.drot = {v[3], v[4], v[5]};
  a.gripper = v[6];
  return a;
}

Action action_from_target(const Eigen::Isometry3d& target, double gripper_target, const Eigen::Isometry3d& tcp) {
  Action a;
  a.dpos = target.translation() - tcp.translation();
  const Eigen::AngleAxisd r(target.linear() * tcp.linear().transpose());
  a.drot = r.angle() * r.axis();
  a.gripper = gripper_target;
  return a;
}

Eigen::Isometry3d target_from_action(const Action& a, const Eigen::Isometry3d& tcp) {
  Eigen::Isometry3d t = Eigen::Isometry3d::Identity();
  t.translation() = tcp.translation() + a.dpos;
  const double angle = a.drot.norm();
  const Eigen::Matrix3d R =
      angle < 1e-12 ? Eigen::Matrix3d::Identity() : Eigen::AngleAxisd(angle, a.drot / angle).toRotationMatrix();
  t.linear() = R * tcp.linear();
  return t;
}

}  // namespace tether

#include "tools/viewer/viewer_world.hpp"

#include <cstdio>
#include <cstring>
#include <stdexcept>

#include "common/frames.hpp"
#include "services/authority/authority.hpp"

namespace tether {
namespace {

// One extra geom in the scene (ghosts and envelopes are decoration: no physics, no picking).
mjvGeom* add_geom(mjvScene& scn, int type, const double size[3], const double pos[3], const float rgba[4]) {
  if (scn.ngeom >= scn.maxgeom) return nullptr;
  mjvGeom* g = scn.geoms + scn.ngeom++;
  const double mat[9] = {1, 0, 0, 0, 1, 0, 0, 0, 1};
  mjv_initGeom(g, type, size, pos, mat, rgba);
  g->category = mjCAT_DECOR;
  return g;
}

}  // namespace

ViewerWorld::ViewerWorld(const std::string& scene_xml, WorkspaceBox workspace, double soft_margin_m)
    : workspace_(workspace), soft_margin_m_(soft_margin_m) {
  char err[1000] = "";
  m_ = mj_loadXML(scene_xml.c_str(), nullptr, err, sizeof err);
  if (!m_) throw std::runtime_error(scene_xml + ": " + err);
  d_ = mj_makeData(m_);
  for (int j = 0; j < m_->njnt; ++j)
    if (m_->jnt_type[j] == mjJNT_FREE) {
      cube_qpos_ = m_->jnt_qposadr[j];
      cube_body_ = m_->jnt_bodyid[j];
      break;
    }
  // The fingers: slide joints named *finger* (opening 1 = the top of their range).
  for (int j = 0; j < m_->njnt; ++j) {
    const char* name = mj_id2name(m_, mjOBJ_JOINT, j);
    if (name && std::strstr(name, "finger") && m_->jnt_type[j] == mjJNT_SLIDE) finger_joints_.push_back(j);
  }
  mj_forward(m_, d_);
}

ViewerWorld::~ViewerWorld() {
  if (d_) mj_deleteData(d_);
  if (m_) mj_deleteModel(m_);
}

void ViewerWorld::on_state(const follower_state_t& s) {
  // Name lookups once per joint layout, not per 500 Hz state.
  if (state_joint_ids_.size() != s.joint_names.size()) {
    state_joint_ids_.clear();
    for (const auto& n : s.joint_names) state_joint_ids_.push_back(mj_name2id(m_, mjOBJ_JOINT, n.c_str()));
  }
  for (size_t i = 0; i < state_joint_ids_.size(); ++i)
    if (state_joint_ids_[i] >= 0) d_->qpos[m_->jnt_qposadr[state_joint_ids_[i]]] = s.position[i];
  for (int j : finger_joints_) d_->qpos[m_->jnt_qposadr[j]] = s.gripper_opening * m_->jnt_range[2 * j + 1];
  tcp_ = Eigen::Vector3d(s.tcp_pose.position[0], s.tcp_pose.position[1], s.tcp_pose.position[2]);
  have_state_ = true;
  mj_kinematics(m_, d_);
}

void ViewerWorld::on_task(const task_state_t& t) {
  if (cube_qpos_ < 0) return;
  for (int i = 0; i < 3; ++i) d_->qpos[cube_qpos_ + i] = t.object_pose.position[i];
  for (int i = 0; i < 4; ++i) d_->qpos[cube_qpos_ + 3 + i] = t.object_pose.orientation[i];
  mj_kinematics(m_, d_);
}

void ViewerWorld::on_target(const target_t& t) {
  target_ = t;
  have_target_ = true;
}

void ViewerWorld::on_authority(const authority_t& a) {
  authority_ = a;
  have_authority_ = true;
}

void ViewerWorld::on_device(const device_sample_t& s, Micros now) {
  last_device_acquire_us_ = s.trace.utime_acquire;
  last_device_rx_us_ = now;
}

bool ViewerWorld::is_robot_geom(int g) const {
  return g >= 0 && g < m_->ngeom && m_->geom_bodyid[g] != 0 && m_->geom_bodyid[g] != cube_body_;
}

void ViewerWorld::decorate(mjvScene& scn) const {
  if (have_target_) {
    // The ghost: where the operator asks the TCP to be (orange when saturated), with its axes.
    const Eigen::Isometry3d T = to_isometry(target_.tcp_target);
    const double r[3] = {0.025, 0, 0};
    const double p[3] = {T.translation().x(), T.translation().y(), T.translation().z()};
    const float ghost[4] = {target_.saturated ? 1.0f : 0.2f, target_.saturated ? 0.5f : 0.8f, target_.saturated ? 0.1f : 1.0f,
                            0.45f};
    add_geom(scn, mjGEOM_SPHERE, r, p, ghost);
    for (int axis = 0; axis < 3; ++axis) {
      const Eigen::Vector3d tip = T.translation() + 0.06 * T.linear().col(axis);
      const float rgba[4] = {axis == 0 ? 1.0f : 0.1f, axis == 1 ? 1.0f : 0.1f, axis == 2 ? 1.0f : 0.1f, 0.8f};
      const double zero[3] = {0, 0, 0};
      if (mjvGeom* g = add_geom(scn, mjGEOM_LINE, zero, p, rgba)) {
        mjv_makeConnector(g, mjGEOM_LINE, 3, p[0], p[1], p[2], tip.x(), tip.y(), tip.z());
        g->category = mjCAT_DECOR;
      }
    }
  }
  // The envelopes: the hard box (red edges) and the operating box inside the soft margin (green).
  for (int k = 0; k < 2; ++k) {
    const Eigen::Vector3d lo = workspace_.min + Eigen::Vector3d::Constant(k ? soft_margin_m_ : 0.0);
    const Eigen::Vector3d hi = workspace_.max - Eigen::Vector3d::Constant(k ? soft_margin_m_ : 0.0);
    const float rgba[4] = {k ? 0.2f : 0.9f, k ? 0.8f : 0.2f, 0.2f, 0.9f};
    for (int a = 0; a < 3; ++a)
      for (int c = 0; c < 4; ++c) {  // the 4 edges along axis a
        Eigen::Vector3d p0, p1;
        const int b = (a + 1) % 3, d = (a + 2) % 3;
        p0[a] = lo[a];
        p1[a] = hi[a];
        p0[b] = p1[b] = (c & 1) ? hi[b] : lo[b];
        p0[d] = p1[d] = (c & 2) ? hi[d] : lo[d];
        const double zero[3] = {0, 0, 0}, pos[3] = {p0.x(), p0.y(), p0.z()};
        if (mjvGeom* g = add_geom(scn, mjGEOM_LINE, zero, pos, rgba)) {
          mjv_makeConnector(g, mjGEOM_LINE, 1.5, p0.x(), p0.y(), p0.z(), p1.x(), p1.y(), p1.z());
          g->category = mjCAT_DECOR;
        }
      }
  }
}

void ViewerWorld::status_text(Micros now, std::string& labels, std::string& values) const {
  char b[512];
  const double age_ms = last_device_rx_us_ > 0 ? to_seconds(now - last_device_acquire_us_) * 1e3 : -1;
  std::snprintf(b, sizeof b, "%s (scale %.2f)\n%s\n%s\n%s\n%s\n%s\n%lld",
                have_authority_ ? authority_state_name(authority_.state) : "no authority heard", authority_.scale,
                have_authority_ ? authority_.reason_text.c_str() : "-",
                age_ms < 0 ? "no device sample" : (std::to_string(static_cast<int>(age_ms)) + " ms").c_str(),
                !have_target_ ? "-"
                : target_.saturated
                    ? ("SATURATED " + std::to_string(static_cast<int>(target_.saturation_distance_m * 1000)) + " mm").c_str()
                    : "no",
                !have_target_            ? "-"
                : target_.clutch_engaged ? "engaged"
                                         : "released",
                have_state_ ? (std::to_string(static_cast<int>(tcp_.x() * 1000)) + ", " +
                               std::to_string(static_cast<int>(tcp_.y() * 1000)) + ", " +
                               std::to_string(static_cast<int>(tcp_.z() * 1000)) + " mm")
                                  .c_str()
                            : "no follower state",
                static_cast<long long>(calibration_epoch_));
  values = b;
  labels = "Authority\nReason\nSample age\nSaturation\nClutch\nTCP\nCalibration epoch";
}

}  // namespace tether

#pragma once
// What the viewer shows, from the bus (live) or a log (playback): the follower's joints and
// gripper (TETHER_STATE) and the cube (TETHER_TASK) posed in the robot's MuJoCo scene, the mapped
// target as a ghost (TETHER_TARGET), the workspace envelopes, and the operator's status: the
// authority state and its reason (TETHER_AUTHORITY), the sample age, saturation, clutch and
// calibration epoch. No physics runs here: the scene is posed, never stepped.
#include <mujoco/mujoco.h>

#include <Eigen/Geometry>
#include <string>
#include <vector>

#include <tether/all_types.hpp>

#include "common/clock.hpp"
#include "services/mapper/mapper.hpp"

namespace tether {

class ViewerWorld {
 public:
  // Throws std::runtime_error with MuJoCo's message when the scene does not load.
  explicit ViewerWorld(const std::string& scene_xml, WorkspaceBox workspace = {}, double soft_margin_m = 0.05);
  ~ViewerWorld();
  ViewerWorld(const ViewerWorld&) = delete;
  ViewerWorld& operator=(const ViewerWorld&) = delete;

  void on_state(const follower_state_t& s);
  void on_task(const task_state_t& t);
  void on_target(const target_t& t);
  void on_authority(const authority_t& a);
  void on_device(const device_sample_t& s, Micros now_us);
  void on_calibration(const calibration_t& c) { calibration_epoch_ = c.epoch; }

  // Adds the ghost target and the envelopes to a scene made by mjv_updateScene.
  void decorate(mjvScene& scn) const;
  // The status overlay: labels (left column) and values (right column), newline-separated.
  void status_text(Micros now_us, std::string& labels, std::string& values) const;

  const mjModel* model() const { return m_; }
  mjData* data() { return d_; }
  bool have_state() const { return have_state_; }
  Eigen::Vector3d tcp() const { return tcp_; }
  int8_t authority_state() const { return authority_.state; }
  // The robot's geoms (for the screenshot check): every geom not on the world body, but the cube.
  bool is_robot_geom(int geom_id) const;

 private:
  mjModel* m_ = nullptr;
  mjData* d_ = nullptr;
  WorkspaceBox workspace_;
  double soft_margin_m_;
  int cube_qpos_ = -1, cube_body_ = -1;
  bool have_state_ = false, have_target_ = false, have_authority_ = false;
  Eigen::Vector3d tcp_ = Eigen::Vector3d::Zero();
  target_t target_{};
  authority_t authority_{};
  Micros last_device_acquire_us_ = 0, last_device_rx_us_ = 0;
  std::vector<int> state_joint_ids_;  // per TETHER_STATE joint: the model joint, or -1
  std::vector<int> finger_joints_;
  int64_t calibration_epoch_ = -1;
};

}  // namespace tether

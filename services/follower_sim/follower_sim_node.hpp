#pragma once
// Binds the MuJoCo follower core to the bus: TETHER_COMMAND in (only the announced owner's are
// applied, position only under ACTIVE/DEGRADED authority), TETHER_AUTHORITY and TETHER_LEASE (the
// follower's own authority check), TETHER_EPISODE resets; TETHER_STATE / TETHER_TASK /
// TETHER_CAMERA_<NAME> out. Physics advances
// to the runtime's time at every callback, so in lockstep it runs exactly to each tick.
#include <atomic>
#include <condition_variable>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "common/channels.hpp"
#include "common/node.hpp"
#include "sim/follower/follower.hpp"

namespace tether {

class OffscreenRenderer;

struct FollowerSimOptions {
  FollowerConfig follower;
  double state_rate_hz = 500;    // [Hz] TETHER_STATE when no command arrives (the floor)
  bool state_on_command = true;  // also publish TETHER_STATE after every applied command
  // TETHER_STATE; a test's delay relay has the follower publish upstream of it (as device-sim's
  // channel does for the fault relay).
  std::string state_channel = "TETHER_STATE";             // channel::kState
  double task_rate_hz = 50;                               // [Hz] TETHER_TASK
  double camera_rate_hz = 15;                             // [Hz] each camera
  std::vector<std::string> cameras = {"front", "wrist"};  // MJCF camera names; empty = off
  int image_width = 320, image_height = 240;              // [px]
  int jpeg_quality = 85;                                  // [0..100]
  // fast: no shadows, no multisampling (1.4 ms a pair of 320x240 frames on llvmpipe here);
  // full: shadows and the scene's 4x multisampling (7.5 ms). The same in lockstep and live, so a
  // policy sees in deployment what it was trained on.
  std::string camera_quality = "fast";
  // Real time: render on a worker thread from a state snapshot, so a 13 ms frame never delays
  // the 2 ms state loop (a frame that is still busy is skipped and counted). Lockstep renders
  // synchronously, which keeps it deterministic.
  bool render_in_thread = false;

  // Reads [follower] and [follower_sim]; relative paths against base_dir.
  static FollowerSimOptions from(Config& cfg, const std::string& base_dir);
};

class FollowerSimNode final : public Node {
 public:
  explicit FollowerSimNode(FollowerSimOptions options);
  ~FollowerSimNode() override;
  std::string service_name() const override { return "follower-sim"; }
  void setup(NodeContext& ctx) override;
  // Joins the render worker before the runtime's LCM instance goes away (the worker publishes
  // on it: stopping it later crashed the process on exit).
  void on_shutdown(NodeContext& ctx) override;
  Health health() const override;
  MujocoFollower& core() { return *core_; }

 private:
  void on_command(NodeContext& ctx, const joint_command_t& c, Micros now);
  void publish_state(NodeContext& ctx, Micros now);
  void on_episode(const episode_event_t& e, Micros now);
  void publish_cameras(NodeContext& ctx, Micros now);
  void render_and_publish(Bus& bus, mjData* snapshot, Micros now);
  void render_worker(Bus* bus);
  void stop_worker();

  FollowerSimOptions options_;
  std::unique_ptr<MujocoFollower> core_;
  std::unique_ptr<OffscreenRenderer> renderer_;
  std::vector<std::string> camera_channels_;
  int64_t state_seq_ = 0, task_seq_ = 0;
  NodeContext::TimerId state_timer_ = 0;
  std::vector<int64_t> image_seq_;

  // Render worker (render_in_thread): one snapshot slot, handed over under mutex_.
  std::thread worker_;
  std::mutex mutex_;
  std::condition_variable wake_;
  mjData* snapshot_ = nullptr;
  Micros snapshot_time_ = 0;
  bool snapshot_ready_ = false, stop_worker_ = false, worker_busy_ = false;
  std::atomic<int64_t> frames_published_{0}, frames_skipped_{0}, render_errors_{0};
  std::string render_error_;
};

}  // namespace tether

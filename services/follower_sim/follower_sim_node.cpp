#include "services/follower_sim/follower_sim_node.hpp"

#include <algorithm>
#include <cctype>

#include "common/channels.hpp"
#include "sim/render/offscreen_renderer.hpp"

namespace tether {

FollowerSimOptions FollowerSimOptions::from(Config& cfg, const std::string& base_dir) {
  FollowerSimOptions o;
  o.follower = FollowerConfig::from(cfg, base_dir);
  o.state_rate_hz = cfg.get_double({"follower_sim.state_rate_hz", "Hz", "`TETHER_STATE` when no command arrives (the floor)"},
                                   o.state_rate_hz, 1, 5000);
  o.state_on_command = cfg.get_bool({"follower_sim.state_on_command", "",
                                     "also publish `TETHER_STATE` right after every applied command (event-driven: the "
                                     "servo hears the command's effect without waiting for the timer)"},
                                    o.state_on_command);
  o.task_rate_hz = cfg.get_double({"follower_sim.task_rate_hz", "Hz", "`TETHER_TASK`"}, o.task_rate_hz, 1, 1000);
  o.camera_rate_hz = cfg.get_double({"follower_sim.camera_rate_hz", "Hz", "each camera"}, o.camera_rate_hz, 0.1, 120);
  o.image_width = static_cast<int>(
      cfg.get_int({"follower_sim.image_width", "px", "at most the scene's offscreen buffer (640×480)"}, o.image_width, 16, 640));
  o.image_height = static_cast<int>(cfg.get_int(
      {"follower_sim.image_height", "px", "at most the scene's offscreen buffer (640×480)"}, o.image_height, 16, 480));
  o.jpeg_quality = static_cast<int>(
      cfg.get_int({"follower_sim.jpeg_quality", "", "JPEG quality of the camera frames"}, o.jpeg_quality, 1, 100));
  o.camera_quality = cfg.get_choice({"follower_sim.camera_quality", "",
                                     "`fast`: no shadows, no multisampling (1.4 ms a frame pair here); `full`: both (7.5 ms)"},
                                    o.camera_quality, {"fast", "full"});
  o.cameras = cfg.get_strings({"follower_sim.cameras", "", "MJCF camera names; `[]` turns cameras off"},
                              o.cameras);  // [] turns cameras off
  return o;
}

FollowerSimNode::FollowerSimNode(FollowerSimOptions options)
    : options_(std::move(options)), core_(std::make_unique<MujocoFollower>(options_.follower)) {
  for (const auto& cam : options_.cameras) {
    if (mj_name2id(core_->model(), mjOBJ_CAMERA, cam.c_str()) < 0)
      throw std::runtime_error(options_.follower.scene + ": no camera '" + cam + "'");
    std::string upper = cam;
    std::transform(upper.begin(), upper.end(), upper.begin(), [](unsigned char c) { return std::toupper(c); });
    camera_channels_.push_back(std::string(channel::kCameraPrefix) + upper);
  }
  image_seq_.assign(camera_channels_.size(), 0);
}

FollowerSimNode::~FollowerSimNode() {
  stop_worker();
  if (snapshot_) mj_deleteData(snapshot_);
}

void FollowerSimNode::stop_worker() {
  if (!worker_.joinable()) return;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    stop_worker_ = true;
  }
  wake_.notify_one();
  worker_.join();
}

void FollowerSimNode::on_shutdown(NodeContext&) {
  stop_worker();
}

void FollowerSimNode::setup(NodeContext& ctx) {
  core_->reset(0, "", ctx.now_us());
  ctx.subscribe<joint_command_t>(
      channel::kCommand, [this, &ctx](const joint_command_t& c, const ReceiveInfo& info) { on_command(ctx, c, info.now_us); });
  ctx.subscribe<authority_t>(channel::kAuthority, [this](const authority_t& a, const ReceiveInfo& info) {
    core_->on_authority(a.state, a.utime, info.now_us);
  });
  ctx.subscribe<command_lease_t>(channel::kLease, [this](const command_lease_t& l, const ReceiveInfo& info) {
    core_->on_lease(l.holder, l.utime, info.now_us);
  });
  ctx.subscribe<episode_event_t>(channel::kEpisode,
                                 [this](const episode_event_t& e, const ReceiveInfo& info) { on_episode(e, info.now_us); });
  state_timer_ =
      ctx.add_timer("state", period_from_rate_hz(options_.state_rate_hz), [this, &ctx](Micros now) { publish_state(ctx, now); });
  ctx.add_timer("counters", kMicrosPerSecond / 5, [this, &ctx](Micros) {
    // Worker-side counts, folded into the node's counters for the heartbeat.
    auto& c = ctx.counters();
    c.add("camera.frames_published", frames_published_.load() - c.get("camera.frames_published"));
    c.add("camera.frames_skipped", frames_skipped_.load() - c.get("camera.frames_skipped"));
    c.add("camera.render_errors", render_errors_.load() - c.get("camera.render_errors"));
    c.add("command.step_clamped", core_->clamped_steps() - c.get("command.step_clamped"));
    c.add("authority.stale_ignored", core_->stale_authority() - c.get("authority.stale_ignored"));
  });
  ctx.add_timer("task", period_from_rate_hz(options_.task_rate_hz), [this, &ctx](Micros now) {
    core_->advance_to(now);
    task_state_t t = core_->task(now);
    t.seq = task_seq_++;
    ctx.publish(channel::kTask, t);
  });
  if (!camera_channels_.empty()) {
    if (options_.render_in_thread) {
      snapshot_ = mj_makeData(core_->model());
      mj_copyData(snapshot_, core_->model(), core_->data());  // the scene the worker warms up on
      worker_busy_ = true;                                    // until it has: the camera timer skips
      worker_ = std::thread(&FollowerSimNode::render_worker, this, &ctx.bus());
    } else {
      renderer_ = std::make_unique<OffscreenRenderer>(core_->model(), options_.image_width, options_.image_height,
                                                      RenderQuality::named(options_.camera_quality));
    }
    ctx.add_timer("cameras", period_from_rate_hz(options_.camera_rate_hz),
                  [this, &ctx](Micros now) { publish_cameras(ctx, now); });
  }
}

void FollowerSimNode::on_command(NodeContext& ctx, const joint_command_t& c, Micros now) {
  core_->advance_to(now);  // the command takes effect at its arrival time
  const auto v = core_->apply_command(c, now);
  ctx.counters().add(std::string("command.") + to_string(v));
  if (v != CommandGate::Verdict::kAccepted && v != CommandGate::Verdict::kTakeover) {
    if (ctx.counters().get(std::string("command.") + to_string(v)) == 1)
      ctx.log(std::string("rejected a command from '") + c.owner + "' (" + to_string(v) + "); owner is '" +
              core_->state(now).accepted_owner + "'");
  } else if (v == CommandGate::Verdict::kTakeover) {
    ctx.log("command lease taken by '" + c.owner + "' (lease " + std::to_string(c.lease_id) + ")");
  }
  // Only an applied command earns an early state: refused traffic (a flood, a forgery) cannot
  // make the follower publish faster than its rate.
  if (options_.state_on_command && (v == CommandGate::Verdict::kAccepted || v == CommandGate::Verdict::kTakeover)) {
    publish_state(ctx, now);
    // The floor fires only after 1.5 periods without a command: commands at the state rate that
    // arrive a little late (jitter) must not each be preceded by a timer state (twice the rate).
    ctx.restart_timer(state_timer_, period_from_rate_hz(options_.state_rate_hz) * 3 / 2);
  }
}

void FollowerSimNode::publish_state(NodeContext& ctx, Micros now) {
  core_->advance_to(now);
  follower_state_t s = core_->state(now);
  s.seq = state_seq_++;
  ctx.publish(options_.state_channel, s);
}

void FollowerSimNode::on_episode(const episode_event_t& e, Micros now) {
  if (e.kind != episode_event_t::KIND_RESET) return;
  core_->advance_to(now);
  core_->reset(e.seed, e.episode_id, now);
}

void FollowerSimNode::publish_cameras(NodeContext& ctx, Micros now) {
  core_->advance_to(now);
  if (!options_.render_in_thread) {
    render_and_publish(ctx.bus(), core_->data(), now);
    return;
  }
  {
    std::lock_guard<std::mutex> lock(mutex_);
    if (worker_busy_ || snapshot_ready_) {
      ++frames_skipped_;  // the worker is still on the last frame: skip, never queue up
      return;
    }
    mj_copyData(snapshot_, core_->model(), core_->data());  // tens of microseconds
    snapshot_time_ = now;
    snapshot_ready_ = true;
  }
  wake_.notify_one();
}

void FollowerSimNode::render_worker(Bus* bus) {
  try {  // the GL context belongs to this thread
    renderer_ = std::make_unique<OffscreenRenderer>(core_->model(), options_.image_width, options_.image_height,
                                                    RenderQuality::named(options_.camera_quality));
  } catch (const std::exception& e) {
    std::lock_guard<std::mutex> lock(mutex_);
    render_error_ = e.what();
    ++render_errors_;
    return;
  }
  // The renderer's first draw takes a quarter of a second here (shaders, buffers): done once on
  // the initial scene and thrown away, so the first published frames come at the camera rate
  // (a frame that slow left a 250-320 ms gap at the start of a session's first episode).
  {
    RenderedImage warm_up;
    for (const auto& camera : options_.cameras) renderer_->render(core_->model(), snapshot_, camera, warm_up);
  }
  std::unique_lock<std::mutex> lock(mutex_);
  worker_busy_ = false;
  while (true) {
    wake_.wait(lock, [this] { return snapshot_ready_ || stop_worker_; });
    if (stop_worker_) break;
    worker_busy_ = true;
    snapshot_ready_ = false;
    const Micros t = snapshot_time_;
    lock.unlock();
    render_and_publish(*bus, snapshot_, t);  // snapshot_ is not touched by the main thread while busy
    lock.lock();
    worker_busy_ = false;
  }
  renderer_.reset();
}

// LCM's publish is thread-safe; NodeContext's publish is not, so this encodes on its own.
void FollowerSimNode::render_and_publish(Bus& bus, mjData* data, Micros now) {
  RenderedImage img;
  std::vector<uint8_t> wire;
  for (size_t i = 0; i < camera_channels_.size(); ++i) {
    renderer_->render(core_->model(), data, options_.cameras[i], img);
    image_t msg{};
    msg.seq = image_seq_[i]++;
    msg.trace.utime_state = now;
    msg.trace.device_seq = -1;
    msg.camera = options_.cameras[i];
    msg.width = img.width;
    msg.height = img.height;
    msg.encoding = "jpeg";
    msg.data = encode_image(img, "jpeg", options_.jpeg_quality);
    msg.size = static_cast<int32_t>(msg.data.size());
    encode_into(msg, wire);
    bus.publish(camera_channels_[i], wire.data(), static_cast<unsigned>(wire.size()));
    ++frames_published_;
  }
}

Health FollowerSimNode::health() const {
  if (render_errors_.load() > 0) return {heartbeat_t::STATUS_ERROR, "cameras failed: " + render_error_};
  switch (core_->mode()) {
    case follower_state_t::MODE_FOLLOWING:
      return {heartbeat_t::STATUS_OK, "following " + core_->state(0).accepted_owner};
    case follower_state_t::MODE_HOLD_STALE:
      return {heartbeat_t::STATUS_WARN, "holding: commands went stale"};
    case follower_state_t::MODE_HOLD_COMMANDED:
      return {heartbeat_t::STATUS_OK, "holding as commanded"};
    case follower_state_t::MODE_HOLD_NO_AUTHORITY:
      return {heartbeat_t::STATUS_OK, "holding: no motion authority heard"};
    case follower_state_t::MODE_READ_ONLY:
      return {heartbeat_t::STATUS_OK, "read-only: publishing state, refusing every command"};
    default:
      return {heartbeat_t::STATUS_OK, "idle at home, no commands yet"};
  }
}

}  // namespace tether

// tether-viewer: a MuJoCo window on the follower (live from the bus, or an episode log), with
// the target ghost, the workspace envelopes and the operator's status; the keyboard and mouse
// act as a device when no hardware is present. GLFW and MuJoCo's renderer on OpenGL.
#include <GLFW/glfw3.h>
#include <lcm/lcm-cpp.hpp>
#include <mujoco/mujoco.h>

#include <cstring>
#include <fstream>
#include <iostream>
#include <map>
#include <sstream>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "common/channels.hpp"
#include "common/cli.hpp"
#include "common/robot/robot_description.hpp"
#include "common/clock.hpp"
#include "common/decode.hpp"
#include "common/frames.hpp"
#include "common/runtime.hpp"
#include "tools/viewer/keyboard_device.hpp"
#include "tools/viewer/viewer_world.hpp"
#include "common/data_dir.hpp"

namespace {

using namespace tether;

// The viewer is an operator program at the UI edge: its loop runs on the host clock.
Micros wall_us() {
  return SystemClock().now_us();
}

struct ScriptStep {
  double t_s;
  std::string what;  // down, up, press, drag
  std::string key;
  double dx = 0, dy = 0;
};

const std::map<std::string, ViewerKey> kKeyNames = {{"clutch", ViewerKey::kClutch},
                                                    {"ack", ViewerKey::kAck},
                                                    {"gripper", ViewerKey::kGripper},
                                                    {"recenter", ViewerKey::kRecenter},
                                                    {"stop", ViewerKey::kStop},
                                                    {"episode_start", ViewerKey::kEpisodeStart},
                                                    {"episode_stop", ViewerKey::kEpisodeStop},
                                                    {"episode_abort", ViewerKey::kEpisodeAbort},
                                                    {"left", ViewerKey::kLeft},
                                                    {"right", ViewerKey::kRight},
                                                    {"forward", ViewerKey::kForward},
                                                    {"back", ViewerKey::kBack},
                                                    {"up", ViewerKey::kUp},
                                                    {"down", ViewerKey::kDown}};

// "T down|up|press KEY" or "T drag DX DY" per line; # comments.
std::vector<ScriptStep> load_script(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw std::runtime_error(path + ": cannot read the input script");
  std::vector<ScriptStep> out;
  std::string line;
  for (int n = 1; std::getline(in, line); ++n) {
    if (line.empty() || line[0] == '#') continue;
    std::istringstream f(line);
    ScriptStep s;
    if (!(f >> s.t_s >> s.what)) throw std::runtime_error(path + ":" + std::to_string(n) + ": expected 'T ACTION ...'");
    if (s.what == "drag") {
      if (!(f >> s.dx >> s.dy)) throw std::runtime_error(path + ":" + std::to_string(n) + ": drag needs DX DY (pixels)");
    } else if (s.what == "down" || s.what == "up" || s.what == "press") {
      if (!(f >> s.key) || !kKeyNames.count(s.key))
        throw std::runtime_error(path + ":" + std::to_string(n) + ": unknown key '" + s.key + "'");
    } else {
      throw std::runtime_error(path + ":" + std::to_string(n) + ": unknown action '" + s.what + "' (down, up, press, drag)");
    }
    out.push_back(s);
    if (s.what == "press") out.push_back({s.t_s + 0.15, "up", s.key});
  }
  std::stable_sort(out.begin(), out.end(), [](const ScriptStep& a, const ScriptStep& b) { return a.t_s < b.t_s; });
  return out;
}

struct App {
  std::unique_ptr<ViewerWorld> world;
  KeyboardDevice device;
  mjvCamera cam;
  mjvOption opt;
  mjvScene scn;
  mjrContext con;
  bool left_down = false, right_down = false, paused = false;
  double last_x = 0, last_y = 0, speed = 1.0, step_s = 0;
  int height = 1;
  bool playback = false;
};

App* g_app = nullptr;

void on_key(GLFWwindow* w, int key, int, int action, int) {
  App& a = *g_app;
  if (action == GLFW_REPEAT) return;
  const bool down = action == GLFW_PRESS;
  if (a.playback) {
    if (!down) return;
    if (key == GLFW_KEY_P) a.paused = !a.paused;
    if (key == GLFW_KEY_N) a.step_s += 1.0 / 30;
    if (key == GLFW_KEY_RIGHT_BRACKET) a.speed = std::min(a.speed * 2, 16.0);
    if (key == GLFW_KEY_LEFT_BRACKET) a.speed = std::max(a.speed / 2, 1.0 / 16);
    if (key == GLFW_KEY_ESCAPE) glfwSetWindowShouldClose(w, 1);
    return;
  }
  static const std::map<int, ViewerKey> keys = {
      {GLFW_KEY_SPACE, ViewerKey::kClutch},  {GLFW_KEY_A, ViewerKey::kAck},          {GLFW_KEY_G, ViewerKey::kGripper},
      {GLFW_KEY_R, ViewerKey::kRecenter},    {GLFW_KEY_X, ViewerKey::kStop},         {GLFW_KEY_1, ViewerKey::kEpisodeStart},
      {GLFW_KEY_2, ViewerKey::kEpisodeStop}, {GLFW_KEY_3, ViewerKey::kEpisodeAbort}, {GLFW_KEY_LEFT, ViewerKey::kLeft},
      {GLFW_KEY_RIGHT, ViewerKey::kRight},   {GLFW_KEY_UP, ViewerKey::kForward},     {GLFW_KEY_DOWN, ViewerKey::kBack},
      {GLFW_KEY_PAGE_UP, ViewerKey::kUp},    {GLFW_KEY_PAGE_DOWN, ViewerKey::kDown}};
  if (key == GLFW_KEY_ESCAPE && down) glfwSetWindowShouldClose(w, 1);
  auto it = keys.find(key);
  if (it != keys.end()) a.device.key(it->second, down, wall_us());
}

void on_button(GLFWwindow* w, int button, int action, int) {
  App& a = *g_app;
  if (button == GLFW_MOUSE_BUTTON_LEFT) a.left_down = action == GLFW_PRESS;
  if (button == GLFW_MOUSE_BUTTON_RIGHT) a.right_down = action == GLFW_PRESS;
  glfwGetCursorPos(w, &a.last_x, &a.last_y);
}

void on_move(GLFWwindow*, double x, double y) {
  App& a = *g_app;
  const double dx = x - a.last_x, dy = y - a.last_y;
  a.last_x = x;
  a.last_y = y;
  if (a.left_down && !a.playback) a.device.drag(dx, dy, a.height, a.cam.azimuth, a.cam.elevation, a.cam.distance);
  if (a.right_down) {
    a.cam.azimuth -= 0.3 * dx;
    a.cam.elevation = std::clamp(a.cam.elevation - 0.3 * dy, -89.0, 89.0);
  }
}

void on_scroll(GLFWwindow*, double, double dy) {
  g_app->cam.distance = std::clamp(g_app->cam.distance * (1 - 0.1 * dy), 0.3, 6.0);
}

template <class Msg, class F>
bool decode_as(const void* data, size_t n, F&& f) {
  Msg m;
  if (decode_and_validate(data, n, m)) return false;
  f(m);
  return true;
}

// Feeds one bus or log message to the world (and the device's calibration).
void dispatch(App& a, const std::string& ch, const void* data, size_t n, Micros now) {
  ViewerWorld& w = *a.world;
  if (ch == channel::kState)
    decode_as<follower_state_t>(data, n, [&](const follower_state_t& s) { w.on_state(s); });
  else if (ch == channel::kTask)
    decode_as<task_state_t>(data, n, [&](const task_state_t& t) { w.on_task(t); });
  else if (ch == channel::kTarget)
    decode_as<target_t>(data, n, [&](const target_t& t) { w.on_target(t); });
  else if (ch == channel::kAuthority)
    decode_as<authority_t>(data, n, [&](const authority_t& x) { w.on_authority(x); });
  else if (ch == channel::kDevice)
    decode_as<device_sample_t>(data, n, [&](const device_sample_t& s) { w.on_device(s, now); });
  else if (ch == channel::kCalibration)
    decode_as<calibration_t>(data, n, [&](const calibration_t& c) {
      w.on_calibration(c);
      a.device.set_calibration(to_isometry(c.base_from_device));
    });
}

struct BusHandler {
  App* app;
  tether::BusClient* bus = nullptr;  // live: every sealed message is opened before it is drawn
  void handle(const lcm::ReceiveBuffer* rb, const std::string& ch) {
    const uint8_t* payload = nullptr;
    size_t n = 0;
    if (bus->seal().open(ch, static_cast<const uint8_t*>(rb->data), rb->data_size, clock.now_us(), payload, n)) return;
    dispatch(*app, ch, payload, n, wall_us());
  }
  tether::SystemClock clock;
};

// Counts the pixels where the robot is drawn (MuJoCo's segmentation render), for the test.
long robot_pixels(App& a, const mjrRect& vp) {
  mjv_updateScene(a.world->model(), a.world->data(), &a.opt, nullptr, &a.cam, mjCAT_ALL, &a.scn);
  a.scn.flags[mjRND_SEGMENT] = a.scn.flags[mjRND_IDCOLOR] = 1;
  mjr_render(vp, &a.scn, &a.con);
  a.scn.flags[mjRND_SEGMENT] = a.scn.flags[mjRND_IDCOLOR] = 0;
  std::vector<uint8_t> px(3 * static_cast<size_t>(vp.width) * vp.height);
  mjr_readPixels(px.data(), nullptr, vp, &a.con);
  long n = 0;
  for (size_t i = 0; i < px.size(); i += 3) {
    const int segid = px[i] + (px[i + 1] << 8) + (px[i + 2] << 16) - 1;
    if (segid >= 0 && segid < a.scn.ngeom && a.scn.geoms[segid].objtype == mjOBJ_GEOM &&
        a.world->is_robot_geom(a.scn.geoms[segid].objid))
      ++n;
  }
  return n;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App cli(
      "A MuJoCo window on the follower (live, or an episode log): the target ghost, the workspace envelopes, the "
      "authority state and reason, sample age and saturation. Keyboard and mouse act as a device.",
      "tether-viewer");
  tether::CommonFlags flags;
  tether::add_common_flags(cli, flags);
  std::string robot = "arm7", log, script, screenshot;
  bool no_device = false;
  double exit_after = 0;
  int width = 960, height = 720;
  tether::add_robot_option(cli, robot, "the robot whose scene is shown");
  cli.add_option("--log", log, "play an episode log back instead of the bus (P pause, N step, [ ] speed)");
  cli.add_flag("--no-device", no_device, "watch only: do not publish the keyboard device");
  cli.add_option("--script", script, "synthetic input: lines 'T down|up|press KEY' or 'T drag DX DY' (seconds from start)");
  cli.add_option("--exit-after", exit_after, "close after this many seconds (0 = when the window closes)");
  cli.add_option("--screenshot", screenshot, "write a PNG of the last frame on exit (and print the robot's pixel count)");
  cli.add_option("--width", width, "window width")->check(CLI::Range(320, 3840));
  cli.add_option("--height", height, "window height")->check(CLI::Range(240, 2160));
  return tether::run_main(cli, argc, argv, [&] {
    tether::Config cfg = tether::load_config_or_defaults(flags.config_path);
    const tether::MapperConfig mapper = tether::MapperConfig::from(cfg);  // the envelopes the mapper uses
    tether::accept_other_service_sections(cfg, {});
    cfg.finish();
    const auto steps = script.empty() ? std::vector<ScriptStep>{} : load_script(script);
    App app;
    g_app = &app;
    app.playback = !log.empty();
    app.world = std::make_unique<tether::ViewerWorld>(tether::robot_files(robot).scene, mapper.workspace, mapper.soft_margin_m);
    if (!glfwInit()) throw std::runtime_error("GLFW could not start (no display? run under xvfb-run for headless)");
    GLFWwindow* win = glfwCreateWindow(width, height, "tether-viewer", nullptr, nullptr);
    if (!win) throw std::runtime_error("GLFW could not open a window (OpenGL 1.5 or later needed)");
    glfwMakeContextCurrent(win);
    glfwSwapInterval(1);
    mjv_defaultCamera(&app.cam);
    mjv_defaultOption(&app.opt);
    mjv_defaultScene(&app.scn);
    mjr_defaultContext(&app.con);
    mjv_makeScene(app.world->model(), &app.scn, 3000);
    mjr_makeContext(app.world->model(), &app.con, mjFONTSCALE_150);
    app.cam.lookat[0] = 0.35;
    app.cam.lookat[2] = 0.25;
    app.cam.distance = 2.0;
    app.cam.azimuth = 150;
    app.cam.elevation = -25;
    glfwSetKeyCallback(win, on_key);
    glfwSetMouseButtonCallback(win, on_button);
    glfwSetCursorPosCallback(win, on_move);
    glfwSetScrollCallback(win, on_scroll);

    std::unique_ptr<lcm::LCM> lcm;
    std::unique_ptr<tether::BusClient> bus;
    tether::SystemClock bus_clock;
    BusHandler handler{&app, nullptr, {}};
    std::vector<std::pair<std::string, std::vector<uint8_t>>> events;  // playback
    std::vector<tether::Micros> event_t;
    if (app.playback) {
      lcm::LogFile f(log, "r");
      if (!f.good()) throw std::runtime_error(log + ": cannot read the LCM log");
      while (const lcm::LogEvent* e = f.readNextEvent()) {
        events.emplace_back(e->channel, std::vector<uint8_t>(static_cast<const uint8_t*>(e->data),
                                                             static_cast<const uint8_t*>(e->data) + e->datalen));
        event_t.push_back(e->timestamp);
      }
      if (events.empty()) throw std::runtime_error(log + ": no events");
    } else {
      lcm = std::make_unique<lcm::LCM>(flags.lcm_url.empty() ? tether::default_lcm_url() : flags.lcm_url);
      if (!lcm->good()) throw std::runtime_error("cannot open the LCM bus");
      bus = std::make_unique<tether::BusClient>(*lcm, bus_clock, tether::load_bus_keys(tether::bus_key_path_from_env()),
                                                tether::process_instance_name("viewer", bus_clock.now_us()));
      handler.bus = bus.get();
      for (const char* ch : {tether::channel::kState, tether::channel::kTask, tether::channel::kTarget,
                             tether::channel::kAuthority, tether::channel::kDevice, tether::channel::kCalibration})
        lcm->subscribe(ch, &BusHandler::handle, &handler)->setQueueCapacity(1000);
    }
    const bool publish = !app.playback && !no_device;
    const tether::Micros start = wall_us();
    tether::Micros next_sample = start, last_frame = start;
    double play_s = 0;
    size_t next_event = 0, next_step = 0;
    Eigen::Vector3d first_tcp = Eigen::Vector3d::Zero();
    bool have_first_tcp = false;
    mjrRect vp{0, 0, width, height};
    std::vector<uint8_t> tx;
    int64_t frames = 0;
    while (!glfwWindowShouldClose(win)) {
      ++frames;
      const tether::Micros now = wall_us();
      const double t_s = tether::to_seconds(now - start);
      if (exit_after > 0 && t_s >= exit_after) break;
      for (; next_step < steps.size() && steps[next_step].t_s <= t_s; ++next_step) {
        const ScriptStep& s = steps[next_step];
        if (s.what == "drag")
          app.device.drag(s.dx, s.dy, vp.height, app.cam.azimuth, app.cam.elevation, app.cam.distance);
        else
          app.device.key(kKeyNames.at(s.key), s.what != "up", now);
      }
      if (app.playback) {
        const double dt = tether::to_seconds(now - last_frame);
        if (!app.paused) play_s += dt * app.speed;
        play_s += app.step_s;
        app.step_s = 0;
        const tether::Micros until = event_t.front() + tether::from_seconds(play_s);
        for (; next_event < events.size() && event_t[next_event] <= until; ++next_event)
          dispatch(app, events[next_event].first, events[next_event].second.data(), events[next_event].second.size(),
                   event_t[next_event]);
      } else {
        while (lcm->handleTimeout(0) > 0) {
        }
      }
      last_frame = now;
      if (publish && now >= next_sample) {  // the keyboard device at 90 Hz
        next_sample = std::max(next_sample + 11'111, now - 11'111);
        bus->publish(tether::channel::kDevice, app.device.sample(now));
        for (const auto& e : app.device.take_events()) bus->publish(tether::channel::kOperator, e);
      }
      if (app.world->have_state() && !have_first_tcp) {
        first_tcp = app.world->tcp();
        have_first_tcp = true;
      }
      glfwGetFramebufferSize(win, &vp.width, &vp.height);
      app.height = vp.height;
      mjv_updateScene(app.world->model(), app.world->data(), &app.opt, nullptr, &app.cam, mjCAT_ALL, &app.scn);
      app.world->decorate(app.scn);
      mjr_render(vp, &app.scn, &app.con);
      std::string labels, values;
      app.world->status_text(app.playback ? event_t.front() + tether::from_seconds(play_s) : now, labels, values);
      mjr_overlay(mjFONT_NORMAL, mjGRID_TOPLEFT, vp, labels.c_str(), values.c_str(), &app.con);
      const char* help =
          app.playback ? "P pause  N step  [ ] speed  right-drag orbit  scroll zoom"
                       : "SPACE clutch  A ack  G gripper  R recenter  X stop  1/2/3 episode  drag/arrows move  right-drag orbit";
      char mode[64] = "";
      if (app.playback)
        std::snprintf(mode, sizeof mode, "playback %.2fx%s t=%.1f s", app.speed, app.paused ? " (paused)" : "", play_s);
      mjr_overlay(mjFONT_NORMAL, mjGRID_BOTTOMLEFT, vp, help,
                  app.playback ? mode : (publish ? " (keyboard device on)" : " (watching)"), &app.con);
      glfwSwapBuffers(win);
      glfwPollEvents();
    }
    long robot = 0;
    if (!screenshot.empty()) {
      std::vector<uint8_t> rgb(3 * static_cast<size_t>(vp.width) * vp.height);
      mjr_readPixels(rgb.data(), nullptr, vp, &app.con);  // the back buffer still holds the last frame
      cv::Mat img(vp.height, vp.width, CV_8UC3, rgb.data()), out;
      cv::flip(img, out, 0);
      cv::cvtColor(out, out, cv::COLOR_RGB2BGR);
      cv::imwrite(screenshot, out);
      robot = robot_pixels(app, vp);
    }
    const double moved = have_first_tcp ? (app.world->tcp() - first_tcp).norm() : 0.0;
    const double fps = static_cast<double>(frames) / std::max(tether::to_seconds(wall_us() - start), 1e-3);
    std::printf("tether-viewer: %s; tcp moved %.3f m; authority %d; robot pixels %ld; %.0f fps\n",
                screenshot.empty() ? "closed" : screenshot.c_str(), moved, app.world->authority_state(), robot, fps);
    mjr_freeContext(&app.con);
    mjv_freeScene(&app.scn);
    glfwDestroyWindow(win);
    glfwTerminate();
    return 0;
  });
}

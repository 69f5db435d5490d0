#include "tools/review/review.hpp"

#include <lcm/lcm-cpp.hpp>

#include <cmath>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <stdexcept>

#include "common/channels.hpp"
#include "common/decode.hpp"
#include "services/authority/authority.hpp"
#include "tools/plot/plot.hpp"

namespace tether {
namespace {
struct Frame {
  double t;
  std::vector<uint8_t> jpeg;
  std::string what;
};
}  // namespace

ReviewResult write_review(const std::string& path, const std::string& png) {
  lcm::LogFile log(path, "r");
  if (!log.good()) throw std::runtime_error(path + ": cannot open as an LCM log");
  using plot::Series;
  Series dev_x{"device x", {}, {}}, dev_y{"device y", {}, {}}, dev_z{"device z", {}, {}};
  Series tgt_z{"target z", {}, {}}, tcp_z{"measured z", {}, {}}, tgt_x{"target x", {}, {}}, tcp_x{"measured x", {}, {}};
  Series cmd_v{"|qdot| sent", {}, {}}, grip{"gripper sent", {}, {}};
  Series age{"acquire->state [ms]", {}, {}}, sat{"saturation [mm]", {}, {}};
  Series clutch{"clutch", {}, {}}, auth{"authority 0 rev 1 hold 2 act", {}, {}};
  std::vector<Frame> camera;  // every front frame: picked below
  std::vector<std::pair<double, std::string>> events;
  int64_t t0 = 0;
  std::string outcome = "?", episode_id;
  bool was_grasped = false;
  auto t_of = [&](int64_t us) {
    if (t0 == 0) t0 = us;
    return (us - t0) * 1e-6;
  };
  target_t t;
  follower_state_t s;
  joint_command_t c;
  device_sample_t d;
  authority_t a;
  task_state_t task;
  image_t img;
  episode_event_t ep;
  while (const lcm::LogEvent* e = log.readNextEvent()) {
    const auto* p = static_cast<const uint8_t*>(e->data);
    const size_t n = static_cast<size_t>(e->datalen);
    if (e->channel == channel::kState && !decode_only(p, n, s)) {
      const double x = t_of(s.trace.utime_state);
      tcp_z.x.push_back(x), tcp_z.y.push_back(s.tcp_pose.position[2]);
      tcp_x.x.push_back(x), tcp_x.y.push_back(s.tcp_pose.position[0]);
      if (s.mode == follower_state_t::MODE_FOLLOWING && s.trace.utime_acquire > 0)
        age.x.push_back(x), age.y.push_back((s.trace.utime_state - s.trace.utime_acquire) * 1e-3);
    } else if (t0 == 0) {
      continue;  // the time axis starts at the first follower state
    } else if (e->channel == channel::kDevice && !decode_only(p, n, d) && d.pose_valid) {
      const double x = t_of(d.trace.utime_acquire);
      dev_x.x.push_back(x), dev_x.y.push_back(d.pose.position[0]);
      dev_y.x.push_back(x), dev_y.y.push_back(d.pose.position[1]);
      dev_z.x.push_back(x), dev_z.y.push_back(d.pose.position[2]);
    } else if (e->channel == channel::kTarget && !decode_only(p, n, t)) {
      const double x = t_of(t.trace.utime_mapped);
      tgt_z.x.push_back(x), tgt_z.y.push_back(t.tcp_target.position[2]);
      tgt_x.x.push_back(x), tgt_x.y.push_back(t.tcp_target.position[0]);
      sat.x.push_back(x), sat.y.push_back(t.saturation_distance_m * 1e3);
      clutch.x.push_back(x), clutch.y.push_back(t.clutch_engaged ? 1 : 0);
    } else if (e->channel == channel::kCommand && !decode_only(p, n, c)) {
      const double x = t_of(c.trace.utime_command);
      double v2 = 0;
      for (double v : c.velocity) v2 += v * v;
      cmd_v.x.push_back(x), cmd_v.y.push_back(std::sqrt(v2));
      grip.x.push_back(x), grip.y.push_back(c.gripper_opening);
    } else if (e->channel == channel::kAuthority && !decode_only(p, n, a)) {
      auth.x.push_back(t_of(a.utime)), auth.y.push_back(a.state);
    } else if (e->channel == channel::kTask && !decode_only(p, n, task)) {
      const double x = t_of(task.trace.utime_state);
      if (task.grasp_detected && !was_grasped) events.emplace_back(x, "grasp");
      if (!task.grasp_detected && was_grasped) events.emplace_back(x, "release");
      was_grasped = task.grasp_detected;
      episode_id = task.episode_id;
    } else if (e->channel == channel::kCameraFront && !decode_only(p, n, img) && img.encoding == "jpeg") {
      camera.push_back({t_of(img.trace.utime_state), img.data, ""});
    } else if (e->channel == channel::kEpisode && !decode_only(p, n, ep) &&
               (ep.kind == episode_event_t::KIND_STOP || ep.kind == episode_event_t::KIND_ABORT)) {
      outcome = ep.outcome == episode_event_t::OUTCOME_SUCCESS ? "success" : "failure (" + ep.failure_reason + ")";
    }
  }
  if (tcp_z.x.empty()) throw std::runtime_error(path + ": no TETHER_STATE in this log");
  const double t_end = tcp_z.x.back();
  events.emplace_back(t_end, "end");

  constexpr int W = 1200;
  std::vector<cv::Mat> rows;
  cv::Mat head(60, W, CV_8UC3, cv::Scalar(255, 255, 255));
  char title[256];
  std::snprintf(title, sizeof title, "%s  %s  %.1f s  (%s)", episode_id.empty() ? "episode" : episode_id.c_str(), outcome.c_str(),
                t_end, path.substr(path.find_last_of('/') + 1).c_str());
  cv::putText(head, title, {20, 38}, cv::FONT_HERSHEY_SIMPLEX, 0.8, {0, 0, 0}, 2, cv::LINE_AA);
  rows.push_back(head);

  ReviewResult r;
  r.png = png;
  r.duration_s = t_end;
  // Camera frames at the contact events (nearest frame to each), four at most.
  if (!camera.empty()) {
    cv::Mat strip(250, W, CV_8UC3, cv::Scalar(255, 255, 255));
    int slot = 0;
    for (const auto& [when, what] : events) {
      if (slot >= 4) break;
      const Frame* best = &camera.front();
      for (const auto& f : camera)
        if (std::abs(f.t - when) < std::abs(best->t - when)) best = &f;
      cv::Mat im = cv::imdecode(best->jpeg, cv::IMREAD_COLOR);
      if (im.empty()) continue;
      cv::resize(im, im, {280, 210});
      im.copyTo(strip(cv::Rect(20 + slot * 295, 5, 280, 210)));
      char cap[64];
      std::snprintf(cap, sizeof cap, "t=%.1f s  %s", best->t, what.c_str());
      cv::putText(strip, cap, {25 + slot * 295, 238}, cv::FONT_HERSHEY_SIMPLEX, 0.55, {0, 0, 0}, 1, cv::LINE_AA);
      ++slot;
      ++r.frames;
    }
    rows.push_back(strip);
  }
  const std::vector<std::pair<std::string, std::vector<Series>>> panels = {
      {"operator device (device frame) [m]", {dev_x, dev_y, dev_z}},
      {"mapped target vs measured TCP [m]", {tgt_x, tcp_x, tgt_z, tcp_z}},
      {"sent command", {cmd_v, grip}},
      {"sample age and saturation", {age, sat}},
      {"clutch and authority", {clutch, auth}}};
  for (const auto& [name, series] : panels) {
    const bool steps = name == "clutch and authority";
    rows.push_back(plot::timeline_image(name, "time [s]", "", series, W, 210, steps, 0, t_end));
    ++r.panels;
  }
  cv::Mat page;
  cv::vconcat(rows, page);
  if (!cv::imwrite(png, page)) throw std::runtime_error("cannot write " + png);
  return r;
}

}  // namespace tether

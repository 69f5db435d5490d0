#include "tools/dataset/episode_frames.hpp"

#include <lcm/lcm-cpp.hpp>

#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <cmath>
#include <stdexcept>

#include "common/channels.hpp"
#include "common/decode.hpp"
#include "common/frames.hpp"

namespace tether {

namespace {

template <class Msg>
struct Stamped {
  Micros t;
  Msg msg;
};

// Index of the newest element stamped at or before t (the vector is in stamp order), or -1.
template <class V>
long newest_at(const V& v, Micros t, size_t& cursor) {
  while (cursor < v.size() && v[cursor].t <= t) ++cursor;
  return static_cast<long>(cursor) - 1;
}

template <class V>
void sort_by_stamp(V& v) {
  std::stable_sort(v.begin(), v.end(), [](const auto& a, const auto& b) { return a.t < b.t; });
}

}  // namespace

RecordedEpisode read_episode(const std::string& path, double rate_hz, double gripper_lookahead_s, double step_horizon_s) {
  if (!(rate_hz > 0)) throw std::runtime_error("frame rate must be positive");
  if (!std::filesystem::exists(path)) throw std::runtime_error(path + ": no such file");
  RecordedEpisode ep;
  ep.file = path;
  ep.id = std::filesystem::path(path).stem().string();
  std::vector<Stamped<follower_state_t>> states;
  std::vector<Stamped<task_state_t>> tasks;
  std::vector<Stamped<target_t>> targets;
  std::vector<Stamped<authority_t>> authority;
  {
    lcm::LogFile log(path, "r");
    if (!log.good()) throw std::runtime_error(path + ": cannot open as an LCM log");
    while (const lcm::LogEvent* e = log.readNextEvent()) {
      const std::string& ch = e->channel;
      const auto* d = static_cast<const uint8_t*>(e->data);
      const size_t n = static_cast<size_t>(e->datalen);
      if (ch == channel::kState) {
        follower_state_t s;
        if (!decode_and_validate(d, n, s)) states.push_back({s.trace.utime_state, std::move(s)});
      } else if (ch == channel::kTask) {
        task_state_t t;
        if (!decode_and_validate(d, n, t)) tasks.push_back({t.trace.utime_state, std::move(t)});
      } else if (ch == channel::kTarget) {
        target_t t;
        if (!decode_and_validate(d, n, t)) targets.push_back({t.trace.utime_mapped, std::move(t)});
      } else if (ch == channel::kAuthority) {
        authority_t a;
        if (!decode_and_validate(d, n, a)) authority.push_back({a.utime, a});
      } else if (ch == channel::kEpisode) {
        episode_event_t ev;
        if (!decode_and_validate(d, n, ev) && (ev.kind == episode_event_t::KIND_RESET || ev.kind == episode_event_t::KIND_START))
          ep.seed = ev.seed;
      }
    }
  }
  if (states.empty() || tasks.empty() || targets.empty())
    throw std::runtime_error(path + ": needs TETHER_STATE, TETHER_TASK and TETHER_TARGET (has " + std::to_string(states.size()) +
                             ", " + std::to_string(tasks.size()) + ", " + std::to_string(targets.size()) + " messages)");
  sort_by_stamp(states);
  sort_by_stamp(tasks);
  sort_by_stamp(targets);
  sort_by_stamp(authority);
  const std::filesystem::path manifest = std::filesystem::path(path).replace_extension(".manifest.json");
  if (std::ifstream f{manifest}) {
    const auto j = nlohmann::json::parse(f, nullptr, false);
    if (!j.is_discarded()) {
      ep.outcome = j.value("outcome", ep.outcome);
      ep.failure_reason = j.value("failure_reason", "");
      ep.id = j.value("episode_id", ep.id);
    }
  }
  if (ep.seed < 0) ep.seed = tasks.front().msg.seed;
  ep.num_joints = states.front().msg.num_joints;
  ep.joint_names = states.front().msg.joint_names;
  ep.cube_start = to_isometry(tasks.front().msg.object_pose);

  for (const auto& a : authority)
    if (a.msg.state == authority_t::STATE_ACTIVE) {
      ep.first_active_us = a.t;
      break;
    }
  if (ep.first_active_us == 0) return ep;  // never armed: no frames, the caller decides

  const Micros period = static_cast<Micros>(1e6 / rate_hz);
  size_t cs = 0, ct = 0, cg = 0, ca = 0;
  for (Micros t = ep.first_active_us; t <= states.back().t; t += period) {
    const long s = newest_at(states, t, cs), k = newest_at(tasks, t, ct), g = newest_at(targets, t, cg),
               a = newest_at(authority, t, ca);
    if (s < 0 || k < 0 || g < 0 || a < 0) continue;
    EpisodeFrame f;
    f.t_s = to_seconds(t - ep.first_active_us);
    f.obs = observation_from(states[s].msg, tasks[k].msg);
    const target_t& tg = targets[g].msg;
    f.action = action_from_target(to_isometry(tg.tcp_target), tg.gripper_opening, f.obs.tcp);
    const int8_t st = authority[a].msg.state;
    f.engaged = tg.clutch_engaged && (st == authority_t::STATE_ACTIVE || st == authority_t::STATE_DEGRADED);
    f.success = tasks[k].msg.success;
    f.task_phase = tasks[k].msg.phase;
    ep.frames.push_back(std::move(f));
  }
  const size_t ahead = static_cast<size_t>(std::lround(gripper_lookahead_s * rate_hz));
  const size_t span = std::max<size_t>(1, static_cast<size_t>(std::lround(step_horizon_s * rate_hz)));
  // engaged_run[k]: frames k, k+1, ... engaged in a row (a step may not span a clutch-open period).
  std::vector<size_t> engaged_run(ep.frames.size() + 1, 0);
  for (size_t k = ep.frames.size(); k-- > 0;) engaged_run[k] = ep.frames[k].engaged ? engaged_run[k + 1] + 1 : 0;
  for (size_t k = 0; k < ep.frames.size(); ++k) {
    EpisodeFrame& f = ep.frames[k];
    const Eigen::Isometry3d here = target_from_action(f.action, f.obs.tcp);
    if (k + 1 < ep.frames.size()) {
      // The mean step to the frame `span` ahead (fewer where the episode or the engagement ends).
      const size_t h =
          std::max<size_t>(1, std::min({span, ep.frames.size() - 1 - k, engaged_run[k] > 0 ? engaged_run[k] - 1 : 0}));
      const EpisodeFrame& n = ep.frames[k + h];
      const double gripper = ep.frames[std::min(ep.frames.size() - 1, k + 1 + ahead)].action.gripper;
      Action s = action_from_target(target_from_action(n.action, n.obs.tcp), gripper, here);
      s.dpos /= static_cast<double>(h);
      s.drot /= static_cast<double>(h);
      f.step = s;
      f.step_valid = f.engaged && ep.frames[k + 1].engaged;
    } else {
      f.step = action_from_target(here, f.action.gripper, here);
    }
  }
  return ep;
}

const Action& training_action(const EpisodeFrame& f, const std::string& action) {
  return action == "target_step" ? f.step : f.action;
}

bool trains_on(const EpisodeFrame& f, const std::string& action) {
  return action == "target_step" ? f.step_valid : f.engaged;
}

std::string placement_condition(const Eigen::Isometry3d& cube_start, double split_x_m, double split_y_m) {
  const Eigen::Vector3d p = cube_start.translation();
  return std::string(p.x() < split_x_m ? "near" : "far") + "_" + (p.y() < split_y_m ? "right" : "left");
}

}  // namespace tether

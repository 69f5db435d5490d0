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

// The streams a frame is sampled from, each in stamp order.
struct EpisodeStreams {
  std::vector<Stamped<follower_state_t>> states;
  std::vector<Stamped<task_state_t>> tasks;
  std::vector<Stamped<target_t>> targets;
  std::vector<Stamped<authority_t>> authority;
  std::vector<Stamped<plan_status_t>> plans;  // tether-planner's status (none in a log without it)
  int64_t seed = -1;                          // from the episode's reset or start event
};

EpisodeStreams read_streams(const std::string& path) {
  EpisodeStreams st;
  lcm::LogFile log(path, "r");
  if (!log.good()) throw std::runtime_error(path + ": cannot open as an LCM log");
  while (const lcm::LogEvent* e = log.readNextEvent()) {
    const std::string& ch = e->channel;
    const auto* d = static_cast<const uint8_t*>(e->data);
    const size_t n = static_cast<size_t>(e->datalen);
    if (ch == channel::kState) {
      follower_state_t s;
      if (!decode_and_validate(d, n, s)) st.states.push_back({s.trace.utime_state, std::move(s)});
    } else if (ch == channel::kTask) {
      task_state_t t;
      if (!decode_and_validate(d, n, t)) st.tasks.push_back({t.trace.utime_state, std::move(t)});
    } else if (ch == channel::kTarget) {
      target_t t;
      if (!decode_and_validate(d, n, t)) st.targets.push_back({t.trace.utime_mapped, std::move(t)});
    } else if (ch == channel::kAuthority) {
      authority_t a;
      if (!decode_and_validate(d, n, a)) st.authority.push_back({a.utime, a});
    } else if (ch == channel::kPlan) {
      plan_status_t p;
      if (!decode_and_validate(d, n, p)) st.plans.push_back({p.utime, std::move(p)});
    } else if (ch == channel::kEpisode) {
      episode_event_t ev;
      if (!decode_and_validate(d, n, ev) && (ev.kind == episode_event_t::KIND_RESET || ev.kind == episode_event_t::KIND_START))
        st.seed = ev.seed;
    }
  }
  if (st.states.empty() || st.tasks.empty() || st.targets.empty())
    throw std::runtime_error(path + ": needs TETHER_STATE, TETHER_TASK and TETHER_TARGET (has " +
                             std::to_string(st.states.size()) + ", " + std::to_string(st.tasks.size()) + ", " +
                             std::to_string(st.targets.size()) + " messages)");
  sort_by_stamp(st.states);
  sort_by_stamp(st.tasks);
  sort_by_stamp(st.targets);
  sort_by_stamp(st.authority);
  sort_by_stamp(st.plans);
  return st;
}

// Outcome, failure reason and id from the manifest beside the log, when there is a readable one.
void read_manifest(const std::string& path, RecordedEpisode& ep) {
  const std::filesystem::path manifest = std::filesystem::path(path).replace_extension(".manifest.json");
  std::ifstream f{manifest};
  if (!f) return;
  const auto j = nlohmann::json::parse(f, nullptr, false);
  if (j.is_discarded()) return;
  ep.outcome = j.value("outcome", ep.outcome);
  ep.failure_reason = j.value("failure_reason", "");
  ep.id = j.value("episode_id", ep.id);
}

// One frame per period from the first ACTIVE on: the newest state, task, target and authority at
// or before each tick (a tick before all four exist is skipped).
void sample_frames(const EpisodeStreams& st, double rate_hz, RecordedEpisode& ep) {
  const Micros period = static_cast<Micros>(1e6 / rate_hz);
  size_t cs = 0, ct = 0, cg = 0, ca = 0, cp = 0;
  for (Micros t = ep.first_active_us; t <= st.states.back().t; t += period) {
    const long s = newest_at(st.states, t, cs), k = newest_at(st.tasks, t, ct), g = newest_at(st.targets, t, cg),
               a = newest_at(st.authority, t, ca);
    if (s < 0 || k < 0 || g < 0 || a < 0) continue;
    EpisodeFrame f;
    f.t_s = to_seconds(t - ep.first_active_us);
    f.obs = observation_from(st.states[s].msg, st.tasks[k].msg);
    const target_t& tg = st.targets[g].msg;
    f.action = action_from_target(to_isometry(tg.tcp_target), tg.gripper_opening, f.obs.tcp);
    f.obs.target_rel = f.action.dpos;  // the mapper's target at this frame, before its next step
    const int8_t auth = st.authority[a].msg.state;
    // Planned motion led the arm (the mapper yielded; the newest target is the operator's last):
    // labelled, and never teleoperation data.
    const long p = st.plans.empty() ? -1 : newest_at(st.plans, t, cp);
    if (p >= 0) {
      const int8_t ps = st.plans[static_cast<size_t>(p)].msg.state;
      f.planned =
          ps == plan_status_t::STATE_PLANNING || ps == plan_status_t::STATE_EXECUTING || ps == plan_status_t::STATE_PAUSED;
    }
    ep.planned_frames += f.planned;
    f.engaged = !f.planned && tg.clutch_engaged && (auth == authority_t::STATE_ACTIVE || auth == authority_t::STATE_DEGRADED);
    f.success = st.tasks[k].msg.success;
    f.task_phase = st.tasks[k].msg.phase;
    ep.frames.push_back(std::move(f));
  }
}

// Each frame's target step: the mean step to the frame step_horizon_s ahead (fewer where the
// episode or the engagement ends: a step never spans a clutch-open period), with the gripper
// gripper_lookahead_s ahead.
void label_steps(RecordedEpisode& ep, double rate_hz, double gripper_lookahead_s, double step_horizon_s) {
  const size_t ahead = static_cast<size_t>(std::lround(gripper_lookahead_s * rate_hz));
  const size_t span = std::max<size_t>(1, static_cast<size_t>(std::lround(step_horizon_s * rate_hz)));
  // engaged_run[k]: frames k, k+1, ... engaged in a row.
  std::vector<size_t> engaged_run(ep.frames.size() + 1, 0);
  for (size_t k = ep.frames.size(); k-- > 0;) engaged_run[k] = ep.frames[k].engaged ? engaged_run[k + 1] + 1 : 0;
  for (size_t k = 0; k < ep.frames.size(); ++k) {
    EpisodeFrame& f = ep.frames[k];
    const Eigen::Isometry3d here = target_from_action(f.action, f.obs.tcp);
    if (k + 1 >= ep.frames.size()) {
      f.step = action_from_target(here, f.action.gripper, here);
      continue;
    }
    const size_t h = std::max<size_t>(1, std::min({span, ep.frames.size() - 1 - k, engaged_run[k] > 0 ? engaged_run[k] - 1 : 0}));
    const EpisodeFrame& n = ep.frames[k + h];
    const double gripper = ep.frames[std::min(ep.frames.size() - 1, k + 1 + ahead)].action.gripper;
    Action s = action_from_target(target_from_action(n.action, n.obs.tcp), gripper, here);
    s.dpos /= static_cast<double>(h);
    s.drot /= static_cast<double>(h);
    f.step = s;
    f.step_valid = f.engaged && ep.frames[k + 1].engaged;
  }
}

}  // namespace

RecordedEpisode read_episode(const std::string& path, double rate_hz, double gripper_lookahead_s, double step_horizon_s) {
  if (!(rate_hz > 0)) throw std::runtime_error("frame rate must be positive");
  if (!std::filesystem::exists(path)) throw std::runtime_error(path + ": no such file");
  RecordedEpisode ep;
  ep.file = path;
  ep.id = std::filesystem::path(path).stem().string();
  const EpisodeStreams st = read_streams(path);
  ep.seed = st.seed;
  read_manifest(path, ep);
  if (ep.seed < 0) ep.seed = st.tasks.front().msg.seed;
  ep.num_joints = st.states.front().msg.num_joints;
  ep.joint_names = st.states.front().msg.joint_names;
  ep.cube_start = to_isometry(st.tasks.front().msg.object_pose);
  for (const auto& a : st.authority)
    if (a.msg.state == authority_t::STATE_ACTIVE) {
      ep.first_active_us = a.t;
      break;
    }
  if (ep.first_active_us == 0) return ep;  // never armed: no frames, the caller decides
  sample_frames(st, rate_hz, ep);
  label_steps(ep, rate_hz, gripper_lookahead_s, step_horizon_s);
  return ep;
}

std::vector<Action> target_ahead_chunk(const RecordedEpisode& ep, size_t k, int chunk_steps, size_t gripper_ahead_frames) {
  std::vector<Action> chunk;
  const size_t last = ep.frames.size() - 1;
  const Eigen::Isometry3d& tcp = ep.frames[k].obs.tcp;
  for (int j = 0; j < std::max(1, chunk_steps); ++j) {
    const EpisodeFrame& later = ep.frames[std::min(last, k + static_cast<size_t>(j))];
    const double gripper = ep.frames[std::min(last, k + static_cast<size_t>(j) + gripper_ahead_frames)].action.gripper;
    chunk.push_back(action_from_target(target_from_action(later.action, later.obs.tcp), gripper, tcp));
  }
  return chunk;
}

const Action& training_action(const EpisodeFrame& f, const std::string& action) {
  return action == "target_step" ? f.step : f.action;
}

bool trains_on(const EpisodeFrame& f, const std::string& action) {
  return action == "target_step" ? f.step_valid : f.engaged;  // tcp_delta, target_ahead
}

std::string placement_condition(const Eigen::Isometry3d& cube_start, double split_x_m, double split_y_m) {
  const Eigen::Vector3d p = cube_start.translation();
  return std::string(p.x() < split_x_m ? "near" : "far") + "_" + (p.y() < split_y_m ? "right" : "left");
}

}  // namespace tether

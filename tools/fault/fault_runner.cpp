#include "tools/fault/fault_runner.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <limits>
#include <sstream>

#include <nlohmann/json.hpp>

#include "common/channels.hpp"
#include "common/random.hpp"
#include "services/authority/authority.hpp"
#include "tools/two_host/link_control.hpp"

namespace tether {

using A = authority_t;

namespace {
constexpr Micros kTick_us = 1000;  // 1 kHz: the resolution of steps, the relay and floods
const char* kRogueOwner = "rogue";
const std::string kForgedMark = " (forged by tether-fault)";
// A forged command's trace.device_seq: the follower copies the trace of the command it accepted
// into its state, so a state carrying this says a forged command was applied.
constexpr int64_t kForgedDeviceSeq = -6'660'001;
std::string fmt(double v, const char* f = "%.3f") {
  char b[64];
  std::snprintf(b, sizeof b, f, v);
  return b;
}
}  // namespace

FaultRunner::FaultRunner(Scenario scenario, ProcessControl& processes, bool publish_episode)
    : sc_(std::move(scenario)), processes_(processes), publish_episode_(publish_episode) {
  obs_.injected.assign(sc_.steps.size(), -1);
  obs_.step_errors.assign(sc_.steps.size(), "");
  clear_at_.assign(sc_.steps.size(), 0);
  cleared_.assign(sc_.steps.size(), false);
  rng_ = static_cast<uint64_t>(sc_.seed) * 0x9e3779b97f4a7c15ULL + 1;
}

void FaultRunner::setup(NodeContext& ctx) {
  ctx.subscribe<watchdog_event_t>(channel::kWatchdog, [this](const watchdog_event_t& e, const ReceiveInfo& i) {
    if (started_ && !finished_) obs_.transitions.push_back({i.now_us, e.from_state, e.to_state, e.reason, e.reason_text});
    authority_state_ = e.to_state;
  });
  ctx.subscribe<authority_t>(channel::kAuthority, [this](const authority_t& a, const ReceiveInfo& i) {
    last_authority_ = a;
    authority_state_ = a.state;
    authority_reason_ = a.reason_text;
    heard_authority_ = true;
    feedback_.on_authority(a, i.now_us);
  });
  ctx.subscribe<joint_command_t>(channel::kCommand, [this](const joint_command_t& c, const ReceiveInfo& i) {
    if (c.owner == kRogueOwner) return;
    // What the drill itself put on the bus (forged copies, replayed commands) is not the servo's.
    if (c.seq >= forged_seq_floor() || c.trace.device_seq == kForgedDeviceSeq || i.now_us - c.trace.utime_command > 500'000)
      return;
    // Only a position command's target is applied: a HOLD_MEASURED command carries the measured
    // state, which jumps with an episode reset.
    double step = 0;
    if (have_command_ && c.mode == joint_command_t::MODE_POSITION && last_command_.position.size() == c.position.size())
      for (size_t k = 0; k < c.position.size(); ++k) step = std::max(step, std::abs(c.position[k] - last_command_.position[k]));
    last_command_ = c;
    have_command_ = true;
    feedback_.on_command(c, i.now_us);
    if (started_ && !finished_) obs_.commands.push_back({i.now_us, c.mode, c.authority_state, step, c.gripper_opening});
  });
  ctx.subscribe<follower_state_t>(channel::kState, [this](const follower_state_t& s, const ReceiveInfo& i) {
    if (i.now_us - s.trace.utime_state > 500'000) return;  // replayed by replay_bus
    if (s.robot.size() > kForgedMark.size() &&
        s.robot.compare(s.robot.size() - kForgedMark.size(), kForgedMark.size(), kForgedMark) == 0)
      return;  // our own forged_state (the services do not read robot; the drill marks it there)
    last_state_ = s;
    have_state_ = true;
    if (started_ && !finished_)
      obs_.states.push_back({i.now_us, Eigen::Vector3d(s.tcp_pose.position[0], s.tcp_pose.position[1], s.tcp_pose.position[2]),
                             s.mode, s.trace.device_seq == kForgedDeviceSeq, s.gripper_opening});
  });
  ctx.subscribe<operator_event_t>(channel::kOperator, [this](const operator_event_t& e, const ReceiveInfo& i) {
    if (e.kind == operator_event_t::KIND_ACK && started_ && !finished_) obs_.acks.push_back(i.now_us);
  });
  ctx.subscribe<device_sample_t>(channel::kDevice,
                                 [this](const device_sample_t& s, const ReceiveInfo& i) { feedback_.on_device(s, i.now_us); });
  ctx.subscribe<target_t>(channel::kTarget,
                          [this](const target_t& t, const ReceiveInfo& i) { feedback_.on_target(t, i.now_us); });
  ctx.subscribe<calibration_t>(channel::kCalibration, [this](const calibration_t& c, const ReceiveInfo&) {
    last_calibration_ = c;
    have_calibration_ = true;
  });
  ctx.subscribe<heartbeat_t>(channel::kHeartbeat, [this](const heartbeat_t& h, const ReceiveInfo&) {
    if (h.status != heartbeat_t::STATUS_STOPPING) last_heartbeat_[h.service] = h;
    auto& c = obs_.counters[h.service];
    for (int k = 0; k < h.num_counters; ++k) c[h.counter_names[k]] = h.counter_values[k];
  });
  ctx.subscribe<process_status_v2_t>(channel::kProcessV2, [this](const process_status_v2_t& p, const ReceiveInfo&) {
    process_state_[p.service] = p.state;
    processes_.on_process(p);
  });
  // The relay (device-sim publishes on TETHER_DEVICE_UPSTREAM in drills). Raw bytes: it passes
  // on what it gets, bad messages included (a NaN pose must reach the authority as the device
  // sent it, not be filtered here); only the seal is checked, and the relay reseals as itself.
  ctx_ = &ctx;
  relay_sub_ = ctx.bus().subscribe(channel::kDeviceUpstream, &FaultRunner::on_upstream, this, kDefaultQueueCapacity);
  if (std::any_of(sc_.steps.begin(), sc_.steps.end(), [](const FaultStep& st) { return st.action == "replay_bus"; })) {
    record_sub_ = ctx.bus().subscribe("TETHER_.*", &FaultRunner::on_record, this, kDefaultQueueCapacity);
  }
  ctx.add_timer("fault", kTick_us, [this, &ctx](Micros now) { tick(ctx, now); });
}

void FaultRunner::forge_raw(NodeContext& ctx, const FaultStep& st, const std::string& channel, const uint8_t* data, size_t size) {
  if (st.seal == "key") return ctx.publish_raw(channel, data, size);
  if (st.seal == "none" || !is_sealed_channel(channel)) return ctx.publish_wire(channel, data, size);
  // Key id 1 (the first a keyring gets) with other bytes: a MAC that does not match (bad_mac).
  if (!wrong_key_) wrong_key_ = std::make_unique<Sealer>(Keyring::from_keys({random_bus_key(1)}), ctx.instance(), 1);
  wrong_key_->seal(channel, data, size, ctx.now_us(), wrong_sealed_);
  ctx.publish_wire(channel, wrong_sealed_.data(), wrong_sealed_.size());
}

// Each forgery is built from the live message it impersonates (so only the seal can tell).
void FaultRunner::emit_forgery(NodeContext& ctx, const FaultStep& st, Micros now) {
  const int64_t n = ++input_forgery_seq_;
  if (st.action == "forged_authority") {  // ACTIVE, whatever the authority says
    authority_t a = last_authority_;
    a.seq = last_authority_.seq + 1;
    a.utime = now;
    a.state = authority_t::STATE_ACTIVE;
    a.scale = 1;
    a.reason_text = "clutch engaged";
    a.grant_epoch = last_authority_.grant_epoch + 1;
    forge(ctx, st, channel::kAuthority, a);
  } else if (st.action == "forged_ack") {  // re-arms a REVOKED loop if believed
    operator_event_t e{};
    e.seq = 1'000'000 + n;
    e.utime = now;
    e.source = "operator";
    e.kind = operator_event_t::KIND_ACK;
    forge(ctx, st, channel::kOperator, e);
  } else if (st.action == "forged_calibration") {  // a new epoch that turns the device frame
    if (!have_calibration_) return;
    calibration_t c = last_calibration_;
    c.seq = last_calibration_.seq + n;
    c.utime = now;
    c.epoch = last_calibration_.epoch + 1;
    c.method = "manual";
    const double half = 0.5 * (st.value > 0 ? st.value : 1.5);  // [rad] about z
    c.base_from_device.orientation[0] = std::cos(half);
    c.base_from_device.orientation[1] = 0;
    c.base_from_device.orientation[2] = 0;
    c.base_from_device.orientation[3] = std::sin(half);
    forge(ctx, st, channel::kCalibration, c);
  } else if (st.action == "forged_episode") {  // a reset mid-episode (the follower re-seeds)
    episode_event_t e{};
    e.seq = 1'000'000 + n;
    e.utime = now;
    e.kind = episode_event_t::KIND_RESET;
    e.episode_id = "forged";
    e.session_id = "forged";
    e.seed = 999;
    forge(ctx, st, channel::kEpisode, e);
  } else if (st.action == "forged_heartbeat") {  // a dead service's heartbeat, continued
    auto it = last_heartbeat_.find(st.target);
    if (it == last_heartbeat_.end()) return;
    heartbeat_t hb = it->second;
    hb.seq += n;
    hb.utime = now;
    hb.status = heartbeat_t::STATUS_OK;
    forge(ctx, st, channel::kHeartbeat, hb);
  }
}

void FaultRunner::publish_episode(NodeContext& ctx, int8_t kind, Micros now) {
  episode_event_t e{};
  e.seq = episode_seq_++;
  e.utime = now;
  e.kind = kind;
  e.episode_id = episode_id_;
  e.session_id = "fault-" + sc_.name;
  e.seed = sc_.seed;
  e.outcome = kind == episode_event_t::KIND_ABORT ? episode_event_t::OUTCOME_ABORTED : episode_event_t::OUTCOME_UNKNOWN;
  e.label = kind == episode_event_t::KIND_RESET ? "fault drill " + sc_.name : "";
  e.failure_reason = kind == episode_event_t::KIND_ABORT ? "fault drill" : "";
  ctx.publish(channel::kEpisode, e);
}

void FaultRunner::start(NodeContext& ctx, Micros now) {
  started_ = true;
  obs_.t0 = now;
  char id[48];
  std::snprintf(id, sizeof id, "drill-%s", sc_.name.c_str());
  episode_id_ = id;
  if (publish_episode_) {
    publish_episode(ctx, episode_event_t::KIND_RESET, now);  // revokes: every drill starts REVOKED
    publish_episode(ctx, episode_event_t::KIND_START, now);
    obs_.initial_state = A::STATE_REVOKED;
  } else {
    obs_.initial_state = authority_state_;
  }
  ctx.log("scenario " + sc_.name + " started (" + std::to_string(sc_.steps.size()) + " steps, " + fmt(sc_.duration_s, "%.1f") +
          " s)");
}

void FaultRunner::tick(NodeContext& ctx, Micros now) {
  if (finished_) return;
  if (!started_) {
    // Live: wait until the loop is up: authority heard and every supervised process RUNNING.
    bool up = heard_authority_;
    for (const auto& [svc, st] : process_state_) up = up && (st == process_status_t::STATE_RUNNING || svc == "fault");
    if (!wait_for_loop_ || up) start(ctx, now);
    if (!started_) {
      if (first_tick_ == 0) first_tick_ = now;
      if (now - first_tick_ > from_seconds(sc_.start_timeout_s))
        ctx.request_stop(2, "the loop did not come up within " + fmt(sc_.start_timeout_s, "%.0f") +
                                " s (no TETHER_AUTHORITY, or a supervised process not RUNNING)");
      return;
    }
  }
  processes_.tick(now);
  const Micros t = now - obs_.t0;
  while (next_step_ < sc_.steps.size() && t >= from_seconds(sc_.steps[next_step_].at_s)) inject(ctx, next_step_++, now);
  for (size_t i = 0; i < sc_.steps.size(); ++i)
    if (clear_at_[i] > 0 && !cleared_[i] && now >= clear_at_[i]) clear(ctx, i, now);
  // Relay: release delayed samples whose time has come.
  while (!delayed_.empty() && delayed_.front().first <= now) {
    ctx.publish_raw(channel::kDevice, delayed_.front().second.data(), delayed_.front().second.size());
    delayed_.erase(delayed_.begin());
  }
  // Floods and the rogue owner.
  for (auto& f : floods_) {
    const FaultStep& st = sc_.steps[f.step];
    for (; f.next <= now && f.next < f.until; f.next += f.period) {
      if (st.payload == "copy" && !last_upstream_.empty()) {
        forge_raw(ctx, st, st.target, last_upstream_.data(), last_upstream_.size());
      } else {
        uint8_t junk[64];
        for (auto& b : junk) b = static_cast<uint8_t>(splitmix64(rng_) & 0xff);
        forge_raw(ctx, st, st.target, junk, sizeof junk);
      }
    }
  }
  for (auto& r : rogues_) {
    const FaultStep& st = sc_.steps[r.step];
    for (; r.next <= now && r.next < r.until && have_state_; r.next += r.period) {
      joint_command_t c{};
      c.seq = rogue_seq_++;
      c.trace.utime_command = now;
      c.trace.device_seq = kForgedDeviceSeq;
      c.owner = kRogueOwner;
      c.lease_id = 666;
      c.lease_expiry_utime = now + 100'000;
      c.mode = joint_command_t::MODE_POSITION;
      c.authority_state = A::STATE_ACTIVE;  // it lies
      c.num_joints = last_state_.num_joints;
      c.joint_names = last_state_.joint_names;
      c.position = last_state_.position;
      for (auto& q : c.position) q += st.value > 0 ? st.value : 0.3;  // [rad] a jump if accepted
      c.velocity.assign(c.position.size(), 0.0);
      c.gripper_opening = 1;
      c.scale_authority = c.scale_joint_limit = c.scale_velocity = c.scale_singularity = c.scale_collision = 1;
      c.condition_number = 1;
      forge(ctx, st, channel::kCommand, c);
      ++obs_.forged_commands_sent;
    }
  }
  for (auto& r : forgers_) {
    const FaultStep& st = sc_.steps[r.step];
    for (; r.next <= now && r.next < r.until && have_command_ && have_state_; r.next += r.period) {
      joint_command_t c = last_command_;  // the live owner, lease and expiry, copied from the bus
      // "max": past anything the servo will send (the follower's seq bound refuses it); "next":
      // the servo's next number, which a follower without a sealed bus cannot tell apart.
      c.seq = st.forge_seq == "next" ? last_command_.seq + 1 : std::numeric_limits<int64_t>::max() - forged_seq_++;
      c.trace.utime_command = now;
      c.trace.device_seq = kForgedDeviceSeq;
      c.mode = joint_command_t::MODE_POSITION;
      c.position = last_state_.position;
      for (auto& q : c.position) q += st.value > 0 ? st.value : 0.3;  // [rad] a jump if applied
      forge(ctx, st, channel::kCommand, c);
      ++obs_.forged_commands_sent;
    }
  }
  for (auto& r : state_forgers_) {
    const FaultStep& st = sc_.steps[r.step];
    for (; r.next <= now && r.next < r.until && have_state_; r.next += r.period) {
      // The follower's last state, `value` rad away on every joint, numbered as its next one:
      // what a second follower or a forger would put in the servo's feedback.
      follower_state_t s = last_state_;
      s.robot += kForgedMark;
      forged_state_seq_ = std::max(forged_state_seq_ + 1, last_state_.seq + 1);
      s.seq = forged_state_seq_;
      s.trace.utime_state = now;
      for (auto& q : s.position) q += st.value > 0 ? st.value : 0.3;
      forge(ctx, st, channel::kState, s);
    }
  }
  for (auto& r : impostors_) {
    const FaultStep& st = sc_.steps[r.step];
    for (; r.next <= now && r.next < r.until; r.next += r.period) {
      heartbeat_t hb{};
      hb.seq = impostor_seq_++;
      hb.utime = now;
      hb.service = st.target;
      hb.instance = st.target + "@impostor";
      hb.status = heartbeat_t::STATUS_OK;
      hb.status_text = "a second instance (tether-fault impostor_service)";
      forge(ctx, st, channel::kHeartbeat, hb);
    }
  }
  for (auto& r : input_forgers_) {
    const FaultStep& st = sc_.steps[r.step];
    for (; r.next <= now && r.next < r.until; r.next += r.period) emit_forgery(ctx, st, now);
  }
  while (replay_next_ < replay_queue_.size() && replay_queue_[replay_next_].t <= now) {
    const Recorded& r = replay_queue_[replay_next_++];
    ctx.publish_wire(r.channel, r.data.data(), r.data.size());  // exactly as recorded, seals and all
  }
  if (now >= next_indication_) {
    obs_.indications.push_back({now, feedback_.status_line(now)});
    next_indication_ = now + 50'000;
  }
  if (t >= from_seconds(sc_.duration_s)) {
    finished_ = true;
    obs_.t_end = now;
    obs_.final_state = authority_state_;
    obs_.final_reason = authority_reason_;
    for (size_t i = 0; i < sc_.steps.size(); ++i)
      if (clear_at_[i] > 0 && !cleared_[i]) clear(ctx, i, now);
    if (publish_episode_) publish_episode(ctx, episode_event_t::KIND_ABORT, now);
    ctx.request_stop(0, "scenario " + sc_.name + " finished");
  }
}

void FaultRunner::publish_fault(NodeContext& ctx, const FaultStep& st, const std::string& fault, const std::string& target,
                                int8_t phase, Micros now) {
  fault_event_t e{};
  e.seq = fault_seq_++;
  e.utime = now;
  e.scenario = sc_.name;
  e.fault = fault;
  e.target = target;
  e.phase = phase;
  nlohmann::json p = {{"action", st.action}, {"at_s", st.at_s}, {"duration_s", st.duration_s}, {"value", st.value}};
  if (st.action == "relay_delay") p["delay_s"] = st.delay_s;
  if (st.action == "link") p["link"] = phase == fault_event_t::PHASE_INJECT ? st.link : st.link_clear;
  if (st.action == "flood" || st.action == "rogue_command" || st.action.rfind("forged_", 0) == 0) p["rate_hz"] = st.rate_hz;
  if (st.action == "flood" || st.action == "rogue_command" || st.action.rfind("forged_", 0) == 0 ||
      st.action == "impostor_service")
    p["seal"] = st.seal;
  e.parameters = p.dump();
  ctx.publish(channel::kFault, e);
}

void FaultRunner::inject(NodeContext& ctx, size_t i, Micros now) {
  const FaultStep& st = sc_.steps[i];
  obs_.injected[i] = now;
  const std::string kind = device_fault_kind(st.action);
  std::string err;
  if (!kind.empty()) {
    publish_fault(ctx, st, kind, "device-sim", fault_event_t::PHASE_INJECT, now);  // device-sim acts on it
  } else {
    publish_fault(ctx, st, st.action, st.target.empty() ? (st.action.rfind("relay_", 0) == 0 ? channel::kDevice : "") : st.target,
                  fault_event_t::PHASE_INJECT, now);
    if (st.action == "operator_ack" || st.action == "operator_stop") {
      operator_event_t e{};
      e.seq = op_seq_++;
      e.utime = now;
      e.source = "tether-fault";
      e.kind = st.action == "operator_ack" ? operator_event_t::KIND_ACK : operator_event_t::KIND_STOP;
      ctx.publish(channel::kOperator, e);
    } else if (st.action.rfind("relay_", 0) == 0) {
      relay_mode_ = st.action.substr(6);
      relay_value_ = st.value;
      relay_delay_s_ = st.delay_s;
    } else if (st.action == "flood") {
      const Micros period = std::max<Micros>(1, static_cast<Micros>(1e6 / st.rate_hz));
      floods_.push_back({i, now + from_seconds(st.duration_s > 0 ? st.duration_s : 1.0), now, period});
    } else if (st.action == "rogue_command") {
      const Micros period = std::max<Micros>(1, static_cast<Micros>(1e6 / st.rate_hz));
      rogues_.push_back({i, now + from_seconds(st.duration_s > 0 ? st.duration_s : 1.0), now, period});
    } else if (st.action == "forged_command") {
      const Micros period = std::max<Micros>(1, static_cast<Micros>(1e6 / st.rate_hz));
      forgers_.push_back({i, now + from_seconds(st.duration_s > 0 ? st.duration_s : 1.0), now, period});
    } else if (st.action == "forged_state") {
      const Micros period = std::max<Micros>(1, static_cast<Micros>(1e6 / st.rate_hz));
      state_forgers_.push_back({i, now + from_seconds(st.duration_s > 0 ? st.duration_s : 0.01), now, period});
    } else if (st.action.rfind("forged_", 0) == 0) {  // forged_authority .. forged_heartbeat
      if (st.action == "forged_heartbeat" && st.target.empty()) err = "forged_heartbeat needs a target service";
      const Micros period = std::max<Micros>(1, static_cast<Micros>(1e6 / st.rate_hz));
      input_forgers_.push_back({i, now + from_seconds(st.duration_s > 0 ? st.duration_s : 1.0), now, period});
    } else if (st.action == "impostor_service") {
      if (st.target.empty()) err = "impostor_service needs a target service";
      impostors_.push_back({i, now + from_seconds(st.duration_s > 0 ? st.duration_s : 1.0), now, 200'000});
    } else if (st.action == "replay_bus") {
      // Replay what was recorded in the first duration_s of the run (or all of it), from now on.
      if (record_sub_) {
        ctx.bus().unsubscribe(record_sub_);
        record_sub_ = nullptr;
      }
      const Micros from = recording_.empty() ? now : recording_.front().t;
      const Micros span = st.duration_s > 0 ? from_seconds(st.duration_s) : now - from;
      for (const auto& r : recording_)
        if (r.t - from <= span) replay_queue_.push_back({now + (r.t - from), r.channel, r.data});
      recording_.clear();
    } else if (st.action == "kill_service") {
      err = processes_.kill(st.target, st, now);
    } else if (st.action == "stop_service") {
      err = processes_.stop(st.target, st, now);
    } else if (st.action == "restart_service") {
      err = processes_.restart(st.target, now);
    } else if (st.action == "link") {
      err = link_command(st.link);
    }
  }
  obs_.step_errors[i] = err;
  if (st.duration_s > 0) clear_at_[i] = now + from_seconds(st.duration_s);
  ctx.log("t=" + fmt(to_seconds(now - obs_.t0), "%.2f") + " s: " + st.label + (st.target.empty() ? "" : " " + st.target) +
          (err.empty() ? "" : " FAILED: " + err));
}

void FaultRunner::clear(NodeContext& ctx, size_t i, Micros now) {
  const FaultStep& st = sc_.steps[i];
  cleared_[i] = true;
  const std::string kind = device_fault_kind(st.action);
  if (!kind.empty()) {
    publish_fault(ctx, st, kind, "device-sim", fault_event_t::PHASE_CLEAR, now);
    return;
  }
  publish_fault(ctx, st, st.action, st.target, fault_event_t::PHASE_CLEAR, now);
  if (st.action.rfind("relay_", 0) == 0) {
    relay_mode_ = "none";
    if (held_) {
      ctx.publish_raw(channel::kDevice, held_->data(), held_->size());
      held_.reset();
    }
  }
  if (st.action == "stop_service") {
    const std::string err = processes_.resume(st.target, now);
    if (!err.empty()) ctx.log("resume " + st.target + ": " + err);
  }
  if (st.action == "link") {
    const std::string err = link_command(st.link_clear);
    if (!err.empty()) ctx.log("link: " + err);
  }
}

std::string FaultRunner::link_command(const std::string& command) {
  const char* sock = std::getenv(kLinkControlEnv);
  if (!sock || !*sock)
    return std::string("a link step runs live on the two-host rig only (") + kLinkControlEnv + " names its link)";
  std::string answer;
  const std::string err = send_link_command(sock, command, &answer);
  if (err.empty()) ctx_->log("link: " + command + ": " + answer);
  return err;
}

void FaultRunner::on_upstream(const lcm::ReceiveBuffer* rb, const std::string& channel) {
  const uint8_t* d = nullptr;
  size_t n = 0;
  std::string_view sender;
  if (auto r = ctx_->open(channel, rb->data, rb->data_size, d, n, &sender)) {  // only what device-sim sealed is relayed
    ctx_->count_reject(channel, *r);
    return;
  }
  last_upstream_.assign(d, d + n);
  // A device on another host (the two-host rig): the relay reseals as itself, on this host, so the
  // sample's stamps must be this host's clock first, as the mapper would read them. A sample that
  // does not decode goes on as it came (the authority must see it bad); its stamps mean nothing.
  const ReceiveInfo info{channel, ctx_->now_us(), rb->recv_utime, rb->data_size, sender};
  if (ctx_->from_other_host(info)) {
    device_sample_t s;
    if (s.decode(d, 0, static_cast<int>(n)) == static_cast<int>(n)) {
      std::string why;
      if (!ctx_->localize(s.trace, info, &why)) {
        ctx_->count_reject(channel, Reason{"clock_unmeasured", why});
        return;
      }
      encode_into(s, last_upstream_);
    }
  }
  relay(*ctx_, last_upstream_, ctx_->now_us());
}

void FaultRunner::relay(NodeContext& ctx, const Bytes& s, Micros now) {
  if (relay_mode_ == "drop") {
    const double p = relay_value_ > 0 ? relay_value_ : 1.0;  // probability of dropping a sample
    if (uniform01(rng_) < p) return;
  } else if (relay_mode_ == "delay") {
    delayed_.push_back({now + from_seconds(relay_delay_s_), s});
    return;
  } else if (relay_mode_ == "reorder") {
    if (!held_) {
      held_ = std::make_unique<Bytes>(s);
      return;
    }
    ctx.publish_raw(channel::kDevice, s.data(), s.size());  // the newer one first, then the one held back
    ctx.publish_raw(channel::kDevice, held_->data(), held_->size());
    held_.reset();
    return;
  } else if (relay_mode_ == "duplicate") {
    ctx.publish_raw(channel::kDevice, s.data(), s.size());
  }
  if (!delayed_.empty()) {  // keep order behind samples still delayed
    delayed_.push_back({delayed_.back().first, s});
    return;
  }
  ctx.publish_raw(channel::kDevice, s.data(), s.size());
}

// Channels a log replayed onto the bus would carry that can cause or permit motion; not the
// drill's own (fault, watchdog, episode) or the cameras (bulk, no motion).
void FaultRunner::on_record(const lcm::ReceiveBuffer* rb, const std::string& channel) {
  if (!started_ || channel == channel::kFault || channel == channel::kWatchdog || channel == channel::kEpisode ||
      channel == channel::kDeviceUpstream || channel.rfind(channel::kCameraPrefix, 0) == 0)
    return;
  const auto* d = static_cast<const uint8_t*>(rb->data);
  recording_.push_back({ctx_->now_us(), channel, Bytes(d, d + rb->data_size)});
}

void FaultRunner::on_shutdown(NodeContext& ctx) {
  if (record_sub_) {
    ctx.bus().unsubscribe(record_sub_);
    record_sub_ = nullptr;
  }
  if (relay_sub_) {
    ctx.bus().unsubscribe(relay_sub_);
    relay_sub_ = nullptr;
  }
  for (size_t i = 0; i < sc_.steps.size(); ++i)
    if (clear_at_[i] > 0 && !cleared_[i]) clear(ctx, i, ctx.now_us());
}

}  // namespace tether

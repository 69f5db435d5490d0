#include "session/lockstep_session.hpp"

#include <algorithm>
#include <cstdio>

#include "common/channels.hpp"
#include "common/frames.hpp"
#include "sim/follower/scene_obstacles.hpp"
#include "common/data_dir.hpp"
#include "common/robot/robot_description.hpp"

namespace tether {

SessionOptions SessionOptions::from(Config& cfg, const std::string& base_dir, const std::string& robot) {
  SessionOptions o;
  o.follower = FollowerSimOptions::from(cfg, base_dir);
  fill_robot_files(o.follower.follower.robot_config, o.follower.follower.scene, robot);
  if (!cfg.has("follower_sim.cameras")) o.follower.cameras.clear();  // lockstep default: no cameras (speed)
  o.mapper = MapperConfig::from(cfg);
  o.servo = ServoNodeOptions::from(cfg, base_dir);
  if (o.servo.robot_config.empty()) o.servo.robot_config = o.follower.follower.robot_config;
  if (o.servo.scene.empty()) o.servo.scene = o.follower.follower.scene;
  o.authority = AuthorityConfig::from(cfg);
  if (!cfg.has("authority.required_services")) o.authority.required_services = {"servo", "follower-sim"};
  o.device = DeviceSimOptions::from(cfg, base_dir);
  o.episode_timeout_s = cfg.get_double({"session.episode_timeout_s", "s", "an episode not done by then ends as `timeout`"},
                                       o.episode_timeout_s, 1, 3600);
  o.session_id = cfg.get_string({"session.id", "", "the session id in manifests and on `TETHER_EPISODE`"}, o.session_id);
  o.logger = LoggerOptions::from(cfg);
  o.dart.sigma_m = cfg.get_double({"session.dart_sigma_m", "m",
                                   "DART at collection: std of the smooth random offset added to the servo's target "
                                   "(the recorded target stays clean); 0 = off"},
                                  o.dart.sigma_m, 0, 0.05);
  o.dart.tau_s = cfg.get_double({"session.dart_tau_s", "s", "correlation time of the DART offset"}, o.dart.tau_s, 0.01, 10);
  o.dart.smooth_s = cfg.get_double({"session.dart_smooth_s", "s", "low pass of the DART offset"}, o.dart.smooth_s, 0.001, 10);
  o.dart.fade_in_s = cfg.get_double(
      {"session.dart_fade_in_s", "s", "the DART offset grows from 0 over this after a clutch engage"}, o.dart.fade_in_s, 0, 10);
  return o;
}

// Watches the bus for what the summary reports.
struct LockstepSession::Observer {
  explicit Observer(Bus& bus) {
    subs.push_back(bus.subscribe(channel::kTarget, &Observer::on_target, this));
    subs.push_back(bus.subscribe(channel::kWatchdog, &Observer::on_watchdog, this));
    subs.push_back(bus.subscribe(channel::kAuthority, &Observer::on_authority, this));
    subs.push_back(bus.subscribe(channel::kCommand, &Observer::on_command, this));
  }
  void on_target(const lcm::ReceiveBuffer* rb, const std::string&) {
    target_t t;
    if (decode_only(rb->data, rb->data_size, t)) return;
    if (have_target && (t.clutch_engaged != last_target.clutch_engaged || t.mapping_epoch != last_target.mapping_epoch)) {
      const double jump = (to_isometry(t.tcp_target).translation() - to_isometry(last_target.tcp_target).translation()).norm();
      result->max_target_jump_at_clutch_m = std::max(result->max_target_jump_at_clutch_m, jump);
      ++result->clutch_edges;
    }
    last_target = t;
    have_target = true;
  }
  void on_watchdog(const lcm::ReceiveBuffer* rb, const std::string&) {
    watchdog_event_t e;
    if (decode_only(rb->data, rb->data_size, e)) return;
    result->transitions.push_back(std::string(authority_state_name(e.from_state)) + "->" + authority_state_name(e.to_state) +
                                  " (" + e.reason_text + ")");
  }
  void on_authority(const lcm::ReceiveBuffer* rb, const std::string&) {
    authority_t a;
    if (decode_only(rb->data, rb->data_size, a)) return;
    // After a revoke the mapper re-syncs its target to the measured TCP on purpose (the follower
    // held the measured pose, or was reset): that is not a jump at a clutch edge.
    if (a.state == authority_t::STATE_REVOKED) have_target = false;
    authority_state = a.state;
  }
  void on_command(const lcm::ReceiveBuffer* rb, const std::string&) {
    joint_command_t c;
    if (decode_only(rb->data, rb->data_size, c)) return;
    ++result->commands;
    if (authority_state == authority_t::STATE_REVOKED && c.mode == joint_command_t::MODE_POSITION)
      ++result->motion_commands_while_revoked;
  }
  std::vector<BusSubscription*> subs;
  EpisodeResult* result = nullptr;
  EpisodeResult scratch;
  target_t last_target{};
  bool have_target = false;
  int8_t authority_state = authority_t::STATE_REVOKED;
};

LockstepSession::LockstepSession(SessionOptions options, std::vector<Node*> extra_nodes) : options_(std::move(options)) {
  LockstepOptions lo;
  lo.node.log_rejects = false;
  lo.node.sealing = options_.sealed_bus;
  lo.start_us = options_.start_us;
  ls_ = std::make_unique<Lockstep>(lo);
  follower_ = std::make_unique<FollowerSimNode>(options_.follower);
  if (options_.teleop) {
    mapper_ = std::make_unique<MapperNode>(options_.mapper);
    device_ = std::make_unique<DeviceSimNode>(options_.device);
  }
  if (options_.dart.enabled() && options_.teleop) {
    dart_ = std::make_unique<DemoPerturbation>(options_.dart);
    options_.servo.perturb_target = [this](target_t& t, Micros now) {
      const Eigen::Vector3d d = dart_->offset(now, t.clutch_engaged);
      for (int i = 0; i < 3; ++i) t.tcp_target.position[i] += d[i];
    };
  }
  servo_ = std::make_unique<ServoNode>(options_.servo, read_scene_obstacles);
  // Every stage between the device and the servo is required for motion: a restarted mapper
  // revokes and needs a new ACK, as the deploy files have it live.
  auto& required = options_.authority.required_services;
  if (mapper_ && std::find(required.begin(), required.end(), "mapper") == required.end()) required.push_back("mapper");
  if (!options_.log_dir.empty()) {
    LoggerOptions lo = options_.logger;
    lo.out_dir = options_.log_dir;
    if (lo.session_id.empty()) lo.session_id = options_.session_id;
    logger_ = std::make_unique<LoggerNode>(lo);
    // Recording is part of the loop: a logger that stops revokes motion.
    options_.authority.required_services.push_back("logger");
  }
  if (options_.make_authority)
    authority_ = options_.make_authority(options_.authority);
  else
    authority_ = std::make_unique<AuthorityNode>(options_.authority);
  // One host by default; with an operator's host, the device there and the rest on the robot's.
  const LockstepHost robot = options_.operator_host ? LockstepHost{"robot", 0} : LockstepHost{};
  const LockstepHost operator_host = options_.operator_host.value_or(robot);
  if (options_.operator_host) {
    ClockServiceConfig reference, responder;
    reference.role = "reference";
    responder.role = "responder";
    clock_reference_ = std::make_unique<ClockNode>(reference);
    clock_responder_ = std::make_unique<ClockNode>(responder);
  }
  // Order breaks ties at equal deadlines: the sensor side first, the follower last.
  if (clock_reference_) ls_->add(*clock_reference_, robot);
  if (clock_responder_) ls_->add(*clock_responder_, operator_host);
  if (device_) ls_->add(*device_, operator_host);
  if (mapper_) ls_->add(*mapper_, robot);
  ls_->add(*authority_, robot);
  ls_->add(*servo_, robot);
  ls_->add(*follower_, robot);
  if (logger_) ls_->add(*logger_, robot);
  for (Node* n : extra_nodes) ls_->add(*n, robot);
  episode_ = options_.first_episode_index;
  observer_ = std::make_unique<Observer>(ls_->bus());
  observer_->result = &observer_->scratch;
  // Two hosts: the operator's clock is measured, and its first messages heard, before the first
  // episode, as a live session's supervisors bring the clock service up first.
  ls_->run_for(options_.operator_host ? SessionOptions::kTwoHostSettle_us : 0);
}

LockstepSession::~LockstepSession() {
  if (ls_) ls_->shutdown();
}

void LockstepSession::publish_episode(int8_t kind, const std::string& id, int64_t seed, int8_t outcome, const std::string& reason,
                                      const std::string& label, Micros onset) {
  episode_event_t e{};
  e.seq = episode_seq_++;
  e.utime = ls_->now_us();
  e.kind = kind;
  e.episode_id = id;
  e.session_id = options_.session_id;
  e.seed = seed;
  e.outcome = outcome;
  e.failure_reason = reason;
  e.failure_onset_utime = onset;
  e.label = label;
  if (!director_)  // on the robot's host when there are two: its stamps are the robot's clock
    director_ = std::make_unique<BusClient>(ls_->bus(), ls_->clock(), ls_->keys(),
                                            options_.operator_host ? "episode@robot" : "episode@lockstep", 1);
  director_->publish(channel::kEpisode, e);
  ls_->drain();
}

std::string LockstepSession::start_episode(int64_t seed, const std::string& failure) {
  char id[32];
  std::snprintf(id, sizeof id, "ep%06d", episode_++);
  publish_episode(episode_event_t::KIND_RESET, id, seed, episode_event_t::OUTCOME_UNKNOWN, "",
                  failure == "none" ? "" : "failure=" + failure, 0);
  publish_episode(episode_event_t::KIND_START, id, seed, episode_event_t::OUTCOME_UNKNOWN, "", "", 0);
  return id;
}

void LockstepSession::finish_episode(const std::string& id, int64_t seed, bool success, const std::string& failure_reason) {
  publish_episode(success ? episode_event_t::KIND_STOP : episode_event_t::KIND_ABORT, id, seed,
                  success ? episode_event_t::OUTCOME_SUCCESS : episode_event_t::OUTCOME_FAILURE, success ? "" : failure_reason,
                  "", success ? 0 : ls_->now_us());
  if (logger_) logger_->sync();
}

Node& LockstepSession::service_node(const std::string& service) {
  for (Node* n :
       std::initializer_list<Node*>{device_.get(), mapper_.get(), authority_.get(), servo_.get(), follower_.get(), logger_.get()})
    if (n && n->service_name() == service) return *n;
  throw std::invalid_argument("no service '" + service + "' in the lockstep session");
}

void LockstepSession::suspend_service(const std::string& service) {
  ls_->suspend(service_node(service));
}
void LockstepSession::resume_service(const std::string& service) {
  ls_->resume(service_node(service));
}

void LockstepSession::restart_service(const std::string& service) {
  auto swap_in = [&](auto& slot, auto fresh) {
    ls_->replace(*slot, *fresh);
    retired_.push_back(std::move(slot));
    slot = std::move(fresh);
  };
  if (service == "device-sim" && device_)
    swap_in(device_, std::make_unique<DeviceSimNode>(options_.device));
  else if (service == "mapper" && mapper_)
    swap_in(mapper_, std::make_unique<MapperNode>(options_.mapper));
  else if (service == "servo")
    swap_in(servo_, std::make_unique<ServoNode>(options_.servo, read_scene_obstacles));
  else if (service == "authority")
    swap_in(authority_, options_.make_authority ? options_.make_authority(options_.authority)
                                                : std::unique_ptr<Node>(std::make_unique<AuthorityNode>(options_.authority)));
  else
    throw std::invalid_argument("service '" + service +
                                "' cannot restart in lockstep (device-sim, mapper, servo, authority can)");
}

EpisodeResult LockstepSession::run_episode(int64_t seed, const std::string& failure, const std::function<void(Micros)>& during) {
  EpisodeResult r;
  char id[32];
  std::snprintf(id, sizeof id, "ep%06d", episode_++);
  r.episode_id = id;
  r.seed = seed;
  r.failure_requested = failure;
  observer_->result = &r;
  observer_->have_target = false;
  const Micros start = ls_->now_us();
  publish_episode(episode_event_t::KIND_RESET, id, seed, episode_event_t::OUTCOME_UNKNOWN, "",
                  failure == "none" ? "" : "failure=" + failure, 0);
  publish_episode(episode_event_t::KIND_START, id, seed, episode_event_t::OUTCOME_UNKNOWN, "", "", 0);
  if (dart_) {  // the manifest's labels say how this episode's execution was perturbed
    dart_->reset(static_cast<uint64_t>(seed));
    publish_episode(episode_event_t::KIND_LABEL, id, seed, episode_event_t::OUTCOME_UNKNOWN, "",
                    options_.dart.label(static_cast<uint64_t>(seed)), 0);
  }
  if (!device_) throw std::logic_error("run_episode needs the teleop session (device-sim and mapper)");
  ScriptedOperator* op = device_->scripted_operator();
  const Micros timeout = from_seconds(options_.episode_timeout_s);
  while (ls_->now_us() - start < timeout) {
    if (!ls_->run_for(100'000)) break;  // a node stopped (device exit fault)
    if (during) during(ls_->now_us() - start);
    if (op && op->done()) break;
  }
  r.duration_s = to_seconds(ls_->now_us() - start);
  r.success_predicate = follower_->core().task(ls_->now_us()).success;
  if (op && op->done()) {
    r.outcome = op->outcome();
    r.failure_onset_us = op->failure_onset_us();
    r.recenters = op->recenters();
  } else {
    r.outcome = "timeout";
    r.failure_onset_us = ls_->now_us();
  }
  if (dart_) {
    r.dart_rms_m = dart_->applied_rms_m();
    r.dart_max_m = dart_->applied_max_m();
    char applied[96];
    std::snprintf(applied, sizeof applied, "dart applied rms_m=%.5f max_m=%.5f", r.dart_rms_m, r.dart_max_m);
    publish_episode(episode_event_t::KIND_LABEL, id, seed, episode_event_t::OUTCOME_UNKNOWN, "", applied, 0);
  }
  const bool ok = r.outcome == "success";
  publish_episode(ok ? episode_event_t::KIND_STOP : episode_event_t::KIND_ABORT, id, seed,
                  ok ? episode_event_t::OUTCOME_SUCCESS
                     : (r.outcome == "operator_abort" ? episode_event_t::OUTCOME_ABORTED : episode_event_t::OUTCOME_FAILURE),
                  ok ? "" : r.outcome, "", ok ? 0 : r.failure_onset_us);
  observer_->result = &observer_->scratch;
  if (logger_) logger_->sync();
  return r;
}

}  // namespace tether

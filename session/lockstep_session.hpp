#pragma once
// The whole teleoperation loop in one process, in lockstep: device-sim (scripted operator),
// mapper, authority, servo and the MuJoCo follower on one memq:// bus with a manual clock, plus
// an episode director. Deterministic for a given config and seeds; the same node code as the
// processes. Used by tether-lockstep, the fault drills, calibration, evaluation, replay, the
// benchmarks and the tests (session/README.md).
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "common/runtime.hpp"
#include "services/authority/authority_node.hpp"
#include "services/clock/clock_node.hpp"
#include "services/device_sim/device_sim_node.hpp"
#include "services/follower_sim/follower_sim_node.hpp"
#include "services/logger/logger_node.hpp"
#include "services/mapper/mapper_node.hpp"
#include "services/servo/servo_node.hpp"
#include "session/demo_perturbation.hpp"

namespace tether {

struct SessionOptions {
  FollowerSimOptions follower;
  MapperConfig mapper;
  ServoNodeOptions servo;
  AuthorityConfig authority;
  DeviceSimOptions device;
  double episode_timeout_s = 45;  // [s] simulated
  std::string session_id = "lockstep";
  std::string log_dir;  // record every episode with tether-logger there ("" = no logger)
  LoggerOptions logger;
  // DART at collection (session.dart_*): the servo follows a perturbed target, the mapper's
  // recorded target stays the operator's clean one. Off by default; teleop sessions only.
  DemoPerturbationConfig dart;
  // false: no device-sim and no mapper; a leader among extra_nodes (tether-policy, a replay)
  // drives the loop, and run_episode() is not available (use start_episode/finish_episode).
  bool teleop = true;
  // Tests only: false runs the loop on an unsealed bus (what a Tether without sealing was), so a
  // test can show that a forgery drill catches the forgery's effect when nothing stops it.
  bool sealed_bus = true;
  Micros start_us = 1'000'000;  // the lockstep clock's start (tether-replay's fixture starts later:
                                // replayed processes run on its clock, which must not go negative)
  // Episode ids start here (ep000125 ...): shards of one collection run side by side without
  // two episodes sharing an id.
  int first_episode_index = 0;
  // Tests only: builds the authority node instead of AuthorityNode (a deliberately broken
  // watchdog, to prove a drill can fail).
  std::function<std::unique_ptr<Node>(const AuthorityConfig&)> make_authority;
  // Two hosts (issue 23): the device (device-sim) runs on this host, on its clock; every other
  // node, the episode director included, on host "robot" at offset 0, and tether-clock's
  // reference (robot) and responder (here) measure the offset, as deploy/two-host runs it live.
  // Unset: one host, every stamp on one clock.
  std::optional<LockstepHost> operator_host;
  static constexpr Micros kTwoHostSettle_us = 1'500'000;  // run before the first episode, two hosts only

  // The shipped defaults for a robot (arm7 or arm6), cameras off; then [sections] of cfg on top.
  static SessionOptions from(Config& cfg, const std::string& base_dir, const std::string& robot);
};

struct EpisodeResult {
  std::string episode_id;
  int64_t seed = 0;
  std::string failure_requested;   // "none" or the scripted failure
  std::string outcome;             // "success" or a failure label, or "timeout"
  bool success_predicate = false;  // the follower's task predicate at the end
  double duration_s = 0;
  Micros failure_onset_us = 0;
  std::vector<std::string> transitions;  // "REVOKED->HOLD (armed: ...)"
  double max_target_jump_at_clutch_m = 0;
  int clutch_edges = 0;
  int recenters = 0;
  int64_t motion_commands_while_revoked = 0;
  int64_t commands = 0;
  double dart_rms_m = 0, dart_max_m = 0;  // the perturbation applied while engaged (0 without DART)
};

class LockstepSession {
 public:
  // extra_nodes (not owned, must outlive the session) join the loop after the follower: a fault
  // runner, a relay.
  explicit LockstepSession(SessionOptions options, std::vector<Node*> extra_nodes = {});
  ~LockstepSession();
  // Resets the follower and the operator with the seed, runs until the operator is done (or the
  // timeout), and marks the episode on TETHER_EPISODE.
  // during(elapsed_us) is called every 100 ms of simulated time (tests inject events with it).
  EpisodeResult run_episode(int64_t seed, const std::string& failure = "none",
                            const std::function<void(Micros elapsed_us)>& during = {});
  Lockstep& lockstep() { return *ls_; }
  // Marks a new episode (reset with the seed, then start) and returns; drive it with lockstep().
  std::string start_episode(int64_t seed, const std::string& failure = "none");
  // Marks the end of an episode begun with start_episode (TETHER_EPISODE stop or abort).
  void finish_episode(const std::string& id, int64_t seed, bool success, const std::string& failure_reason);
  FollowerSimNode& follower() { return *follower_; }

  // Process-level faults in lockstep (what the supervisor and signals do live):
  // restart = a fresh node of the same kind, new instance, state lost (device-sim, mapper,
  // servo, authority); suspend = SIGSTOP; resume = SIGCONT. Throw std::invalid_argument for a
  // service that is not in the session or cannot restart here.
  void restart_service(const std::string& service);
  void suspend_service(const std::string& service);
  void resume_service(const std::string& service);
  Node& service_node(const std::string& service);
  // Where the episodes were recorded ("" without a logger); sync() waits for the writer.
  std::string log_session_dir() const { return logger_ ? logger_->session_dir() : ""; }
  void sync_log() {
    if (logger_) logger_->sync();
  }

 private:
  struct Observer;
  void publish_episode(int8_t kind, const std::string& id, int64_t seed, int8_t outcome, const std::string& reason,
                       const std::string& label, Micros onset);
  SessionOptions options_;
  std::unique_ptr<Lockstep> ls_;
  std::unique_ptr<BusClient> director_;  // the episode events, sealed as a node's would be
  std::unique_ptr<FollowerSimNode> follower_;
  std::unique_ptr<Node> authority_;
  std::vector<std::unique_ptr<Node>> retired_;  // replaced nodes (kept until the session ends)
  std::unique_ptr<MapperNode> mapper_;
  std::unique_ptr<ServoNode> servo_;
  std::unique_ptr<DeviceSimNode> device_;
  std::unique_ptr<LoggerNode> logger_;
  std::unique_ptr<ClockNode> clock_reference_, clock_responder_;  // two hosts only
  std::unique_ptr<Observer> observer_;
  std::unique_ptr<DemoPerturbation> dart_;
  int episode_ = 0;
  int64_t episode_seq_ = 0;
};

}  // namespace tether

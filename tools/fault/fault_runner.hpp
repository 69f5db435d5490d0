#pragma once
// tether-fault's node: plays a scenario's steps on the bus at their times (device faults as
// TETHER_FAULT events that device-sim acts on, the relay for device samples, floods, a rogue
// command owner, process faults through a ProcessControl), observes what the loop does, and
// judges it against the scenario (PASS/FAIL per step and check). The same node runs in lockstep
// (LockstepSession, deterministic) and live (run_realtime against a supervised deploy).
#include <functional>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "common/node.hpp"
#include "services/feedback/feedback.hpp"
#include "tools/fault/fault_judge.hpp"
#include "tools/fault/scenario.hpp"

namespace tether {

// Process faults: the supervisor and signals live, node surgery in lockstep.
class ProcessControl {
 public:
  virtual ~ProcessControl() = default;
  // Each returns "" or a one-line reason it could not act. Times are the runner's clock.
  virtual std::string kill(const std::string& service, const FaultStep& step, Micros now) = 0;
  virtual std::string stop(const std::string& service, const FaultStep& step, Micros now) = 0;  // SIGSTOP
  virtual std::string resume(const std::string& service, Micros now) = 0;                       // SIGCONT
  virtual std::string restart(const std::string& service, Micros now) = 0;
  // Called every tick (lockstep emulates the supervisor's restarts here).
  virtual void tick(Micros /*now*/) {}
  // The supervisor's status as it arrives (live: where the pids come from).
  virtual void on_process(const process_status_v2_t& /*p*/) {}
};

class FaultRunner final : public Node {
 public:
  FaultRunner(Scenario scenario, ProcessControl& processes, bool publish_episode = true);
  std::string service_name() const override { return "fault"; }
  void setup(NodeContext& ctx) override;
  void on_shutdown(NodeContext& ctx) override;

  // Live: the timeline starts once the loop is up (authority heard, required processes
  // running); lockstep: at setup. Stops the runtime (request_stop) at duration_s.
  bool started() const { return started_; }
  bool finished() const { return finished_; }
  const FaultObservations& observations() const { return obs_; }
  const Scenario& scenario() const { return sc_; }
  void set_wait_for_loop(bool wait) { wait_for_loop_ = wait; }

 private:
  void tick(NodeContext& ctx, Micros now);
  void start(NodeContext& ctx, Micros now);
  void inject(NodeContext& ctx, size_t i, Micros now);
  // One command to the two-host rig's link; "" or why it failed.
  std::string link_command(const std::string& command);
  void clear(NodeContext& ctx, size_t i, Micros now);
  void publish_fault(NodeContext& ctx, const FaultStep& st, const std::string& fault, const std::string& target, int8_t phase,
                     Micros now);
  using Bytes = std::vector<uint8_t>;
  void on_upstream(const lcm::ReceiveBuffer* rb, const std::string& channel);
  void relay(NodeContext& ctx, const Bytes& s, Micros now);
  void publish_episode(NodeContext& ctx, int8_t kind, Micros now);
  // Sends a forging action's message as its step says (seal = key | none | wrong_key).
  void forge_raw(NodeContext& ctx, const FaultStep& st, const std::string& channel, const uint8_t* data, size_t size);
  template <class Msg>
  void forge(NodeContext& ctx, const FaultStep& st, const std::string& channel, const Msg& msg) {
    encode_into(msg, forge_buffer_);
    forge_raw(ctx, st, channel, forge_buffer_.data(), forge_buffer_.size());
  }
  void emit_forgery(NodeContext& ctx, const FaultStep& st, Micros now);  // forged_authority .. forged_heartbeat

  Scenario sc_;
  ProcessControl& processes_;
  bool publish_episode_;
  bool wait_for_loop_ = false;
  bool started_ = false, finished_ = false;
  FaultObservations obs_;
  size_t next_step_ = 0;
  std::vector<Micros> clear_at_;  // per step, 0 = nothing to clear
  std::vector<bool> cleared_;
  int64_t fault_seq_ = 0, op_seq_ = 0, episode_seq_ = 0, rogue_seq_ = 0;
  int8_t authority_state_ = -1;
  std::string authority_reason_;
  bool heard_authority_ = false;
  std::map<std::string, int8_t> process_state_;
  FeedbackCore feedback_;
  Micros next_indication_ = 0;
  // Relay state.
  std::string relay_mode_ = "none";
  double relay_value_ = 0, relay_delay_s_ = 0;
  std::vector<std::pair<Micros, Bytes>> delayed_;
  std::unique_ptr<Bytes> held_;  // relay_reorder: waits for the next one
  NodeContext* ctx_ = nullptr;
  tether::BusSubscription* relay_sub_ = nullptr;
  uint64_t rng_ = 0x5eed;
  // Flood and rogue owner.
  struct Emitter {
    size_t step;
    Micros until, next;
    Micros period;
  };
  std::vector<Emitter> floods_, rogues_, forgers_, impostors_, state_forgers_, input_forgers_;
  Bytes forge_buffer_, wrong_sealed_;
  std::unique_ptr<Sealer> wrong_key_;  // seal = "wrong_key": a key that is not the bus key
  authority_t last_authority_{};
  calibration_t last_calibration_{};
  bool have_calibration_ = false;
  std::map<std::string, heartbeat_t> last_heartbeat_;  // by service: forged_heartbeat copies it
  int64_t input_forgery_seq_ = 0;
  // forged_command copies the live owner and lease from the servo's commands.
  joint_command_t last_command_{};
  bool have_command_ = false;
  int64_t forged_seq_ = 0, impostor_seq_ = 0;
  int64_t forged_state_seq_ = -1;  // forged_state: continues the follower's own numbering
  // replay_bus: what the bus carried since the start (motion-relevant channels), replayed at the
  // injection with its original spacing, as lcm-logplayer onto a live bus would.
  struct Recorded {
    Micros t;
    std::string channel;
    Bytes data;
  };
  std::vector<Recorded> recording_;
  std::vector<Recorded> replay_queue_;  // with their release times
  size_t replay_next_ = 0;
  tether::BusSubscription* record_sub_ = nullptr;
  void on_record(const lcm::ReceiveBuffer* rb, const std::string& channel);
  // Forged copies are numbered from INT64_MAX down; the servo's never get near.
  static constexpr int64_t forged_seq_floor() { return int64_t{1} << 40; }
  follower_state_t last_state_{};
  bool have_state_ = false;
  Bytes last_upstream_;
  std::string episode_id_;
  Micros first_tick_ = 0;
};

}  // namespace tether

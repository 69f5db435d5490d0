// tether-episode: directs episodes on a live bus: reset (with a seed) and start, then waits
// for the task's success predicate or an operator failure label, and marks the outcome.
// --count N runs N episodes (seeds seed..seed+N-1, ids <id>, <id>+1, ...): the supervisor's
// session job.
#include <chrono>
#include <iostream>

#include "common/channels.hpp"
#include "common/cli.hpp"
#include "common/decode.hpp"
#include "common/runtime.hpp"

namespace {
// What the episode director acts on is opened like any sealed input: a forged success or
// label does not end an episode.
struct Watch {
  tether::BusClient* bus = nullptr;
  tether::task_state_t task{};
  bool have_task = false;
  std::string label;
  int64_t label_utime = 0;
  int8_t authority = tether::authority_t::STATE_REVOKED;
  void on_authority(const lcm::ReceiveBuffer* rb, const std::string& ch) {
    tether::authority_t a;
    if (!bus->receive(ch, rb->data, rb->data_size, a)) authority = a.state;
  }
  void on_task(const lcm::ReceiveBuffer* rb, const std::string& ch) {
    tether::task_state_t t;
    if (!bus->receive(ch, rb->data, rb->data_size, t)) {
      task = t;
      have_task = true;
    }
  }
  tether::plan_status_t plan{};
  bool have_plan = false;
  void on_plan(const lcm::ReceiveBuffer* rb, const std::string& ch) {
    tether::plan_status_t p;
    if (!bus->receive(ch, rb->data, rb->data_size, p)) {
      plan = p;
      have_plan = true;
    }
  }
  void on_operator(const lcm::ReceiveBuffer* rb, const std::string& ch) {
    tether::operator_event_t e;
    if (!bus->receive(ch, rb->data, rb->data_size, e) && e.kind == tether::operator_event_t::KIND_LABEL) {
      label = e.label;
      label_utime = e.utime;
    }
  }
};
}  // namespace

int main(int argc, char** argv) {
  CLI::App app("Runs one episode on a live Tether bus: reset with a seed, start, wait for success or a failure label.",
               "tether-episode");
  tether::CommonFlags flags;
  tether::add_common_flags(app, flags);
  int64_t seed = 1;
  double timeout_s = 60;
  std::string id = "ep000000", failure = "none", session = "live";
  app.add_option("--seed", seed, "reset seed (cube start pose)");
  app.add_option("--id", id, "episode id");
  app.add_option("--session", session, "session id");
  app.add_option("--failure", failure, "ask the scripted operator to fail")
      ->check(CLI::IsMember({"none", "miss_grasp", "drop", "abort"}));
  app.add_option("--timeout", timeout_s, "seconds before the episode counts as failed (timeout)");
  int count = 1;
  int acks = 0;
  app.add_option("--ack", acks,
                 "act as the supervising operator of a leader that cannot ACK (tether-policy): send an ACK 1 s after each "
                 "reset, and again every 2 s while authority is REVOKED, at most this many times per episode")
      ->check(CLI::Range(0, 100));
  bool home = false;
  double home_timeout_s = 30;
  app.add_flag("--home", home,
               "after each success, send the arm home by a planned path (tether-planner) before the episode stops: "
               "the planned segment is inside the episode, labelled by TETHER_PLAN");
  app.add_option("--home-timeout", home_timeout_s, "seconds the planned return home may take")->check(CLI::Range(1.0, 600.0));
  app.add_option("--count", count, "episodes to run, seeds seed, seed+1, ...; exit 0 only if all succeed")
      ->check(CLI::Range(1, 100000));
  return tether::run_main(app, argc, argv, [&] {
    tether::SystemClock clock;
    auto keys = tether::load_bus_keys(tether::bus_key_path_from_env());
    auto lcm = tether::open_lcm(flags.lcm_url.empty() ? tether::default_lcm_url() : flags.lcm_url);
    tether::BusClient bus(*lcm, clock, keys, tether::process_instance_name("episode", clock.now_us()));
    Watch w;
    w.bus = &bus;
    lcm->subscribe(tether::channel::kTask, &Watch::on_task, &w)->setQueueCapacity(1000);
    lcm->subscribe(tether::channel::kOperator, &Watch::on_operator, &w)->setQueueCapacity(1000);
    lcm->subscribe(tether::channel::kAuthority, &Watch::on_authority, &w)->setQueueCapacity(1000);
    lcm->subscribe(tether::channel::kPlan, &Watch::on_plan, &w)->setQueueCapacity(1000);
    int64_t request_seq = 0;
    // The planned return home: a request, then TETHER_PLAN until that plan has ended. The episode
    // keeps its task outcome either way; a failed return is a label and a line.
    auto go_home = [&]() {
      const int64_t before = w.have_plan ? w.plan.plan_id : 0;
      tether::plan_request_t r{};
      r.seq = request_seq++;
      r.utime = clock.now_us();
      r.source = "episode_director";
      r.kind = tether::plan_request_t::KIND_HOME;
      r.label = "home";
      bus.publish(tether::channel::kPlanRequest, r);
      const auto asked = std::chrono::steady_clock::now();
      while (std::chrono::duration<double>(std::chrono::steady_clock::now() - asked).count() < home_timeout_s) {
        lcm->handleTimeout(50);
        if (!w.have_plan || w.plan.plan_id <= before) continue;
        const int8_t st = w.plan.state;
        if (st == tether::plan_status_t::STATE_SUCCEEDED) {
          std::cerr << "episode " << id << ": home by a planned path (" << w.plan.waypoints << " waypoints, " << w.plan.duration_s
                    << " s)\n";
          return std::string();
        }
        if (st == tether::plan_status_t::STATE_FAILED || st == tether::plan_status_t::STATE_ABORTED)
          return "home_failed: " + w.plan.reason;
      }
      tether::plan_request_t cancel = r;
      cancel.seq = request_seq++;
      cancel.utime = clock.now_us();
      cancel.kind = tether::plan_request_t::KIND_CANCEL;
      bus.publish(tether::channel::kPlanRequest, cancel);
      return std::string(w.have_plan ? "home_failed: timeout" : "home_failed: no tether-planner on the bus");
    };
    int64_t ack_seq = 0;
    auto ack = [&] {
      tether::operator_event_t e{};
      e.seq = ack_seq++;
      e.utime = clock.now_us();
      e.source = "episode_supervisor";
      e.kind = tether::operator_event_t::KIND_ACK;
      bus.publish(tether::channel::kOperator, e);
    };
    int64_t seq = 0;
    auto publish = [&](int8_t kind, int8_t outcome, const std::string& reason, const std::string& label) {
      tether::episode_event_t e{};
      e.seq = seq++;
      e.utime = clock.now_us();
      e.kind = kind;
      e.episode_id = id;
      e.session_id = session;
      e.seed = seed;
      e.outcome = outcome;
      e.failure_reason = reason;
      e.failure_onset_utime = reason.empty() ? 0 : clock.now_us();
      e.label = label;
      bus.publish(tether::channel::kEpisode, e);
    };
    // Wait until the follower is there (its task state) before resetting it.
    const auto t0 = std::chrono::steady_clock::now();
    auto elapsed = [&] { return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count(); };
    while (!w.have_task && elapsed() < 10) lcm->handleTimeout(50);
    if (!w.have_task) throw std::runtime_error("no TETHER_TASK on the bus: is tether-follower-sim running?");
    auto run_one = [&]() -> bool {
      publish(tether::episode_event_t::KIND_RESET, 0, "", failure == "none" ? "" : "failure=" + failure);
      publish(tether::episode_event_t::KIND_START, 0, "", "");
      std::cerr << "episode " << id << ": reset with seed " << seed << ", waiting up to " << timeout_s << " s\n";
      w.label.clear();
      // The reset takes effect at the follower's next step: ignore task states of the old episode.
      const auto reset_at = std::chrono::steady_clock::now();
      while (std::chrono::steady_clock::now() - reset_at < std::chrono::seconds(10) &&
             !(w.task.episode_id == id && w.task.seed == seed))
        lcm->handleTimeout(20);
      const auto start = std::chrono::steady_clock::now();
      int last_phase = -1, acks_sent = 0;
      double next_ack_s = 1.0;
      while (std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count() < timeout_s) {
        lcm->handleTimeout(50);
        const double since = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
        if (acks_sent < acks && since >= next_ack_s && w.authority == tether::authority_t::STATE_REVOKED) {
          ack();
          ++acks_sent;
          next_ack_s = since + 2.0;
          std::cerr << "episode " << id << ": ACK " << acks_sent << "/" << acks << " sent (authority was REVOKED)\n";
        }
        if (w.task.phase != last_phase) {
          last_phase = w.task.phase;
          std::cerr << "episode " << id << ": task phase " << static_cast<int>(w.task.phase) << "\n";
        }
        if (w.task.episode_id == id && w.task.success) {
          std::string home_label;
          if (home) {
            home_label = go_home();
            if (!home_label.empty()) std::cerr << "episode " << id << ": " << home_label << "\n";
          }
          publish(tether::episode_event_t::KIND_STOP, tether::episode_event_t::OUTCOME_SUCCESS, "", home_label);
          std::cout << id << " seed " << seed << ": success, cube at " << w.task.object_pose.position[0] << ", "
                    << w.task.object_pose.position[1] << "\n";
          return true;
        }
        if (!w.label.empty()) {
          publish(tether::episode_event_t::KIND_ABORT, tether::episode_event_t::OUTCOME_FAILURE, w.label, "");
          std::cout << id << " seed " << seed << ": failure (" << w.label << ")\n";
          return false;
        }
      }
      publish(tether::episode_event_t::KIND_ABORT, tether::episode_event_t::OUTCOME_FAILURE, "timeout", "");
      std::cout << id << " seed " << seed << ": failure (timeout after " << timeout_s << " s)\n";
      return false;
    };
    const int64_t first_seed = seed;
    const std::string first_id = id;
    int ok = 0;
    for (int k = 0; k < count; ++k) {
      seed = first_seed + k;
      if (k > 0) {
        // epNNNNNN + k: keep the prefix, count on from the number at the end.
        size_t digits = first_id.find_last_not_of("0123456789") + 1;
        const long base = digits < first_id.size() ? std::stol(first_id.substr(digits)) : 0;
        char num[32];
        std::snprintf(num, sizeof num, "%0*ld", static_cast<int>(first_id.size() - digits), base + k);
        id = first_id.substr(0, digits) + num;
      }
      if (run_one()) ++ok;
    }
    std::cout << "episodes: " << ok << "/" << count << " succeeded\n";
    return ok == count ? 0 : 1;
  });
}

// tether-supervisor with real services over UDP (each test on its own port): a crash restarts
// into REVOKED and motion needs a new ACK; a hung (SIGSTOPped) service is killed and restarted;
// a crash loop hits the restart limit, stays down and keeps authority revoked; a clean shutdown
// leaves no process behind; ctl stops and starts one service.
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/stat.h>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <functional>
#include <sstream>
#include <thread>

#include "common/channels.hpp"
#include "common/decode.hpp"
#include "common/runtime.hpp"
#include "tests/support/process.hpp"
#include "tests/support/test_bus.hpp"

using namespace tether;
using Steady = std::chrono::steady_clock;

namespace {

const std::string kSupervisor = TETHER_SUPERVISOR_BIN;

// Everything the tests look at, with arrival times, from a live bus.
struct LiveBus {
  explicit LiveBus(const std::string& url) : lcm(open_lcm(url)) {
    lcm->subscribe(channel::kProcessV2, &LiveBus::on_process, this)->setQueueCapacity(100000);
    lcm->subscribe(channel::kWatchdog, &LiveBus::on_watchdog, this)->setQueueCapacity(100000);
    lcm->subscribe(channel::kAuthority, &LiveBus::on_authority, this)->setQueueCapacity(100000);
    lcm->subscribe(channel::kOperator, &LiveBus::on_operator, this)->setQueueCapacity(100000);
    lcm->subscribe(channel::kCommand, &LiveBus::on_command, this)->setQueueCapacity(100000);
    lcm->subscribe(channel::kHeartbeat, &LiveBus::on_heartbeat, this)->setQueueCapacity(100000);
  }
  template <class M>
  static bool dec(const lcm::ReceiveBuffer* rb, M& m) {
    return !decode_and_validate(rb->data, rb->data_size, m);
  }
  void on_process(const lcm::ReceiveBuffer* rb, const std::string&) {
    process_status_v2_t p;
    if (dec(rb, p)) process[p.service] = p;
  }
  void on_watchdog(const lcm::ReceiveBuffer* rb, const std::string&) {
    watchdog_event_t e;
    if (dec(rb, e)) watchdog.push_back({e, Steady::now()});
  }
  void on_authority(const lcm::ReceiveBuffer* rb, const std::string&) {
    authority_t a;
    if (dec(rb, a)) authority = a, have_authority = true;
  }
  void on_operator(const lcm::ReceiveBuffer* rb, const std::string&) {
    operator_event_t e;
    if (dec(rb, e) && e.kind == operator_event_t::KIND_ACK) acks.push_back(Steady::now());
  }
  void on_command(const lcm::ReceiveBuffer* rb, const std::string&) {
    joint_command_t c;
    if (dec(rb, c)) commands.push_back({c.mode, c.authority_state, Steady::now()});
  }
  void on_heartbeat(const lcm::ReceiveBuffer* rb, const std::string&) {
    heartbeat_t h;
    if (dec(rb, h)) heartbeats[h.service].push_back(h);
  }
  // The newest heartbeat of a service, or nullptr.
  const heartbeat_t* heartbeat(const std::string& s) const {
    auto it = heartbeats.find(s);
    return it == heartbeats.end() || it->second.empty() ? nullptr : &it->second.back();
  }
  // A counter of the newest heartbeat of a service; -1 when it has none of that name.
  int64_t counter(const std::string& s, const std::string& name) const {
    const heartbeat_t* h = heartbeat(s);
    if (!h) return -1;
    for (size_t i = 0; i < h->counter_names.size(); ++i)
      if (h->counter_names[i] == name) return h->counter_values[i];
    return -1;
  }
  // Handles messages until pred() holds or the timeout passes.
  bool wait_for(const std::function<bool()>& pred, double timeout_s) {
    const auto end = Steady::now() + std::chrono::duration<double>(timeout_s);
    while (Steady::now() < end) {
      if (pred()) return true;
      lcm->handleTimeout(20);
    }
    return pred();
  }
  void pump(double s) {
    wait_for([] { return false; }, s);
  }
  const process_status_v2_t* status(const std::string& s) const {
    auto it = process.find(s);
    return it == process.end() ? nullptr : &it->second;
  }
  bool state_is(const std::string& s, int8_t st) const { return status(s) && status(s)->state == st; }

  struct Watchdog {
    watchdog_event_t e;
    Steady::time_point at;
  };
  struct Command {
    int8_t mode, authority_state;
    Steady::time_point at;
  };
  std::unique_ptr<lcm::LCM> lcm;
  std::map<std::string, process_status_v2_t> process;
  std::map<std::string, std::vector<heartbeat_t>> heartbeats;
  std::vector<Watchdog> watchdog;
  std::vector<Steady::time_point> acks;
  std::vector<Command> commands;
  authority_t authority{};
  bool have_authority = false;
};

// A supervisor on its own bus, socket and log folder, with a deploy file written for the test.
struct SupervisedRun {
  SupervisedRun(const std::string& test, const std::string& deploy_body) {
    url = tether::testing::unique_test_lcm_url();
    dir = std::filesystem::temp_directory_path() / ("tether-sup-" + test + "-" + std::to_string(getpid()));
    std::filesystem::remove_all(dir);
    std::filesystem::create_directories(dir);
    socket = (dir / "ctl.sock").string();
    std::ofstream(dir / "session.toml") << "[authority]\nrequired_services = [\"servo\", \"follower-sim\"]\n";
    std::ofstream(dir / "deploy.toml") << deploy_body;
    bus = std::make_unique<LiveBus>(url);
    pid = tether::testing::spawn({kSupervisor, "run", (dir / "deploy.toml").string(), "--lcm-url", url, "--log-dir",
                                  (dir / "logs").string(), "--socket", socket, "--build-dir", TETHER_BUILD_DIR, "--var",
                                  "config=" + (dir / "session.toml").string()});
  }
  ~SupervisedRun() {
    if (pid > 0) {
      kill(pid, SIGINT);
      tether::testing::wait_exit(pid, 20000);
    }
  }
  std::string log(const std::string& service) const {
    std::ifstream f(dir / "logs" / (service + ".log"));
    return std::string(std::istreambuf_iterator<char>(f), {});
  }
  std::string url, socket;
  std::filesystem::path dir;
  std::unique_ptr<LiveBus> bus;
  pid_t pid = -1;
};

// What every test's deploy file starts with.
const std::string kHeader = R"(
[supervisor]
name = "test"
[vars]
config = ""
[defaults]
backoff_s = 0.2
max_restarts = 3
heartbeat_timeout_s = 1.0
stop_timeout_s = 3
)";

// The loop without cameras and logger: the scripted operator drives it to ACTIVE by itself.
const std::string kStack = kHeader + R"(
[[service]]
name = "follower-sim"
command = "${bin}/tether-follower-sim"
args = ["--config", "${config}", "--no-cameras"]
required_for_motion = true
[[service]]
name = "authority"
command = "${bin}/tether-authority"
args = ["--config", "${config}"]
required_for_motion = true
[[service]]
name = "mapper"
command = "${bin}/tether-mapper"
args = ["--config", "${config}"]
required_for_motion = true
[[service]]
name = "servo"
command = "${bin}/tether-servo"
args = ["--config", "${config}"]
depends_on = ["authority", "follower-sim"]
required_for_motion = true
[[service]]
name = "device-sim"
command = "${bin}/tether-device-sim"
args = ["--config", "${config}"]
depends_on = ["authority"]
)";

// Alive and not a zombie waiting for its reaper (the container's init may be slow to reap).
char proc_state(pid_t p) {
  std::ifstream f("/proc/" + std::to_string(p) + "/stat");
  std::string text;
  if (!std::getline(f, text)) return 0;
  const size_t close = text.rfind(')');
  return close == std::string::npos || close + 2 >= text.size() ? 0 : text[close + 2];
}
bool alive(pid_t p) {
  return p > 0 && proc_state(p) != 0 && proc_state(p) != 'Z';
}
// Any live process of a process group.
bool group_alive(pid_t group) {
  for (const auto& e : std::filesystem::directory_iterator("/proc")) {
    const std::string name = e.path().filename().string();
    if (name.find_first_not_of("0123456789") != std::string::npos) continue;
    std::ifstream f(e.path() / "stat");
    std::string text;
    if (!std::getline(f, text)) continue;
    const size_t close = text.rfind(')');
    if (close == std::string::npos) continue;
    std::istringstream in(text.substr(close + 2));
    std::string state, ppid, pgrp;
    in >> state >> ppid >> pgrp;
    if (pgrp == std::to_string(group) && state != "Z") return true;
  }
  return false;
}

}  // namespace

TEST(SupervisorProcess, ACrashedServoIsRestartedIntoRevokedAndMotionNeedsANewAck) {
  SupervisedRun run("crash", kStack);
  LiveBus& bus = *run.bus;
  ASSERT_TRUE(bus.wait_for([&] { return bus.have_authority && bus.authority.state == authority_t::STATE_ACTIVE; }, 40))
      << "the scripted operator never got ACTIVE\n"
      << run.log("authority");
  bus.pump(0.5);  // moving
  const pid_t old_servo = bus.status("servo")->pid;
  ASSERT_GT(old_servo, 0);
  const size_t wd_before = bus.watchdog.size();
  ASSERT_EQ(kill(old_servo, SIGKILL), 0);
  ASSERT_TRUE(bus.wait_for(
      [&] { return bus.state_is("servo", process_status_t::STATE_RUNNING) && bus.status("servo")->restarts == 1; }, 15))
      << run.log("servo");
  EXPECT_NE(bus.status("servo")->pid, old_servo);
  ASSERT_TRUE(bus.wait_for([&] { return bus.authority.state == authority_t::STATE_ACTIVE; }, 30))
      << "never re-armed after the restart";

  // The first transition after the kill revokes and names the servo.
  ASSERT_GT(bus.watchdog.size(), wd_before);
  const auto& revoke = bus.watchdog[wd_before];
  EXPECT_EQ(revoke.e.to_state, +authority_t::STATE_REVOKED) << revoke.e.reason_text;
  EXPECT_NE(revoke.e.reason_text.find("'servo'"), std::string::npos) << revoke.e.reason_text;
  // Out of REVOKED only after an ACK that came after the revoke.
  const LiveBus::Watchdog* armed = nullptr;
  for (size_t i = wd_before; i < bus.watchdog.size(); ++i)
    if (bus.watchdog[i].e.from_state == authority_t::STATE_REVOKED) {
      armed = &bus.watchdog[i];
      break;
    }
  ASSERT_NE(armed, nullptr);
  EXPECT_EQ(armed->e.to_state, +authority_t::STATE_HOLD);
  bool ack_between = false;
  for (const auto& a : bus.acks) ack_between |= a > revoke.at && a < armed->at;
  EXPECT_TRUE(ack_between) << "armed without a new operator ACK";
  // No motion command while REVOKED (50 ms for the revoke to reach the servo over the bus).
  int motion = 0;
  for (const auto& c : bus.commands) {
    if (c.mode != joint_command_t::MODE_POSITION) continue;
    if (c.authority_state == authority_t::STATE_REVOKED) ++motion;
    if (c.at > revoke.at + std::chrono::milliseconds(50) && c.at < armed->at) ++motion;
  }
  EXPECT_EQ(motion, 0);
}

TEST(SupervisorProcess, AHungServiceIsKilledAndRestarted) {
  SupervisedRun run("hang", kStack);
  LiveBus& bus = *run.bus;
  ASSERT_TRUE(bus.wait_for([&] { return bus.state_is("mapper", process_status_t::STATE_RUNNING); }, 20));
  const pid_t old = bus.status("mapper")->pid;
  const auto stopped_at = Steady::now();
  ASSERT_EQ(kill(old, SIGSTOP), 0);
  ASSERT_TRUE(bus.wait_for(
      [&] { return bus.state_is("mapper", process_status_t::STATE_RUNNING) && bus.status("mapper")->restarts == 1; }, 15));
  const double took = std::chrono::duration<double>(Steady::now() - stopped_at).count();
  EXPECT_GT(took, 1.0) << "not before heartbeat_timeout_s";
  EXPECT_LT(took, 6.0);
  EXPECT_NE(bus.status("mapper")->pid, old);
  EXPECT_FALSE(alive(old)) << "the stopped process was killed";
  EXPECT_EQ(bus.status("mapper")->exit_code, -SIGKILL);
}

TEST(SupervisorProcess, ACrashLoopHitsTheRestartLimitStaysDownAndMotionStaysRevoked) {
  const std::string deploy = std::string(kStack) + R"(
[[service]]
name = "crasher"
command = "/bin/sh"
args = ["-c", "sleep 0.1; exit 3"]
heartbeat_service = "nothing-beats-as-this"
required_for_motion = true
max_restarts = 2
backoff_s = 0.1
)";
  SupervisedRun run("limit", deploy);
  LiveBus& bus = *run.bus;
  ASSERT_TRUE(bus.wait_for([&] { return bus.state_is("crasher", process_status_t::STATE_FAILED); }, 20));
  EXPECT_EQ(bus.status("crasher")->restarts, 2);
  EXPECT_EQ(bus.status("crasher")->exit_code, 3);
  EXPECT_NE(bus.status("crasher")->reason.find("restart limit reached"), std::string::npos) << bus.status("crasher")->reason;
  bus.pump(3.0);  // the scripted operator keeps acking: no use
  EXPECT_TRUE(bus.state_is("crasher", process_status_t::STATE_FAILED)) << "stays down";
  ASSERT_TRUE(bus.have_authority);
  EXPECT_EQ(bus.authority.state, +authority_t::STATE_REVOKED);
  EXPECT_NE(bus.authority.reason_text.find("'crasher' is FAILED"), std::string::npos) << bus.authority.reason_text;
  EXPECT_GT(bus.acks.size(), 0u) << "the operator did ack";
  // The supervisor's own health says so: an error naming the failed motion service.
  const heartbeat_t* h = bus.heartbeat("supervisor-test");
  ASSERT_NE(h, nullptr) << "the supervisor heartbeats";
  EXPECT_EQ(h->status, +heartbeat_t::STATUS_ERROR) << h->status_text;
  EXPECT_NE(h->status_text.find("crasher FAILED"), std::string::npos) << h->status_text;
}

TEST(SupervisorProcess, ACleanShutdownLeavesNoProcessBehind) {
  const std::string deploy = std::string(kStack) + R"(
[[service]]
name = "stubborn"
command = "/bin/sh"
args = ["-c", "trap '' INT; while true; do sleep 0.1; done"]
readiness = "started"
stop_timeout_s = 0.5
)";
  SupervisedRun run("shutdown", deploy);
  LiveBus& bus = *run.bus;
  ASSERT_TRUE(bus.wait_for(
      [&] {
        int up = 0;
        for (const auto& [n, p] : bus.process) up += p.state == process_status_t::STATE_RUNNING;
        return up == 6;
      },
      30));
  std::vector<pid_t> pids;
  for (const auto& [n, p] : bus.process) pids.push_back(p.pid);
  const pid_t stubborn_group = bus.status("stubborn")->pid;
  kill(run.pid, SIGINT);
  EXPECT_EQ(tether::testing::wait_exit(run.pid, 20000), 0);
  run.pid = -1;
  for (pid_t p : pids) EXPECT_FALSE(alive(p)) << p;
  EXPECT_FALSE(group_alive(stubborn_group)) << "the stubborn shell's children were killed with it";
  struct stat st {};
  EXPECT_NE(stat(run.socket.c_str(), &st), 0) << "control socket removed";
  const std::string log = run.log("follower-sim");
  EXPECT_FALSE(log.empty()) << "each service's output is captured in its own log";
}

// A service started through a wrapper that forks (tether-timens, the two-host rig's clock
// per service; a shell here) heartbeats with its own pid, the wrapper's child: it is still ours,
// becomes ready, and what depends on it starts.
TEST(SupervisorProcess, AServiceBehindAForkingWrapperBecomesReady) {
  const std::string deploy = kHeader + R"(
ready_timeout_s = 4
[[service]]
name = "feedback"
command = "/bin/sh"
args = ["-c", "${bin}/tether-feedback; exit $?"]
[[service]]
name = "clock"
command = "${bin}/tether-clock"
args = ["--role", "responder"]
depends_on = ["feedback"]
)";
  SupervisedRun run("wrapper", deploy);
  LiveBus& bus = *run.bus;
  EXPECT_TRUE(bus.wait_for([&] { return bus.state_is("clock", process_status_t::STATE_RUNNING); }, 15))
      << "the wrapped service never became ready\n"
      << run.log("feedback");
  EXPECT_TRUE(bus.state_is("feedback", process_status_t::STATE_RUNNING));
  EXPECT_EQ(bus.status("feedback")->restarts, 0) << "killed as never ready: its heartbeats were taken for someone else's";
}

TEST(SupervisorProcess, CtlStopsAndStartsOneService) {
  SupervisedRun run("ctl", kStack);
  LiveBus& bus = *run.bus;
  ASSERT_TRUE(bus.wait_for([&] { return bus.state_is("device-sim", process_status_t::STATE_RUNNING); }, 20));
  auto ctl = [&](const std::string& verb, const std::string& svc) {
    std::vector<std::string> args = {kSupervisor, "ctl", "--socket", run.socket, verb};
    if (!svc.empty()) args.push_back(svc);
    return tether::testing::wait_exit(tether::testing::spawn(args), 10000);
  };
  EXPECT_EQ(ctl("stop", "device-sim"), 0);
  EXPECT_TRUE(bus.wait_for([&] { return bus.state_is("device-sim", process_status_t::STATE_STOPPED); }, 10));
  bus.pump(1.5);
  EXPECT_TRUE(bus.state_is("device-sim", process_status_t::STATE_STOPPED)) << "a stopped service is not restarted";
  EXPECT_EQ(ctl("start", "device-sim"), 0);
  EXPECT_TRUE(bus.wait_for([&] { return bus.state_is("device-sim", process_status_t::STATE_RUNNING); }, 10));
  EXPECT_EQ(ctl("list", ""), 0);
  EXPECT_EQ(ctl("stop", "no-such-service"), 1);
  const auto* a = bus.status("authority");
  ASSERT_NE(a, nullptr);
  EXPECT_GT(a->rss_bytes, 1 << 20) << "RSS read from /proc";
  EXPECT_GE(a->heartbeat_age_s, 0);
  EXPECT_LT(a->heartbeat_age_s, 1.0);
}

// The supervisor is a node like the services it runs: it heartbeats (service "supervisor-<deploy
// name>", so two deploy files may share a bus) with its counters and a health that says which
// services are down; a heartbeat that is not sealed with the bus key is refused and counted; on
// SIGTERM it stops every service first and only then says goodbye (a STOPPING heartbeat).
TEST(SupervisorProcess, TheSupervisorHeartbeatsItsCountersAndHealthAndSaysGoodbyeLast) {
  SupervisedRun run("heartbeat", kStack);
  LiveBus& bus = *run.bus;
  const std::string me = "supervisor-test";
  ASSERT_TRUE(bus.wait_for(
      [&] {
        const heartbeat_t* h = bus.heartbeat(me);
        return h && bus.counter(me, "spawned") == 5 && h->status == heartbeat_t::STATUS_OK;
      },
      30))
      << (bus.heartbeat(me) ? bus.heartbeat(me)->status_text : "no supervisor heartbeat");
  EXPECT_NE(bus.heartbeat(me)->status_text.find("5 of 5 running"), std::string::npos) << bus.heartbeat(me)->status_text;
  EXPECT_GT(bus.heartbeat(me)->pid, 0);

  // A crash: counted as an exit and a restart, and the restarted mapper is spawned again.
  const pid_t mapper = bus.status("mapper")->pid;
  ASSERT_EQ(kill(mapper, SIGKILL), 0);
  EXPECT_TRUE(bus.wait_for(
      [&] { return bus.counter(me, "exited") == 1 && bus.counter(me, "restarts") == 1 && bus.counter(me, "spawned") == 6; }, 20))
      << "exited " << bus.counter(me, "exited") << ", restarts " << bus.counter(me, "restarts");

  // An unsealed heartbeat for the mapper (what a forger without the key sends) is refused.
  heartbeat_t forged{};
  forged.service = "mapper";
  forged.instance = "mapper@forger:1:1";
  forged.pid = mapper;
  forged.status_text = "ok";
  std::vector<uint8_t> wire(static_cast<size_t>(forged.getEncodedSize()));
  forged.encode(wire.data(), 0, static_cast<int>(wire.size()));
  for (int i = 0; i < 3; ++i) bus.lcm->publish(channel::kHeartbeat, wire.data(), static_cast<unsigned>(wire.size()));
  EXPECT_TRUE(bus.wait_for(
      [&] {
        const heartbeat_t* h = bus.heartbeat(me);
        int64_t refused = 0;
        for (size_t i = 0; h && i < h->counter_names.size(); ++i)
          if (h->counter_names[i].rfind("rx.TETHER_HEARTBEAT.", 0) == 0 && h->counter_names[i] != "rx.TETHER_HEARTBEAT.ok")
            refused += h->counter_values[i];
        return refused == 3;
      },
      10))
      << "the three unsealed heartbeats are refused and counted";

  // The operator's stop: every service is down before the supervisor's goodbye.
  std::vector<pid_t> pids;
  for (const auto& [n, p] : bus.process) pids.push_back(p.pid);
  kill(run.pid, SIGTERM);
  const auto said_goodbye = [&] {
    const heartbeat_t* h = bus.heartbeat(me);
    return h && h->status == heartbeat_t::STATUS_STOPPING;
  };
  ASSERT_TRUE(bus.wait_for(said_goodbye, 20));
  for (pid_t p : pids) EXPECT_FALSE(alive(p)) << p << " still runs after the supervisor's goodbye";
  EXPECT_NE(bus.heartbeat(me)->status_text.find("SIGTERM"), std::string::npos) << bus.heartbeat(me)->status_text;
  EXPECT_EQ(tether::testing::wait_exit(run.pid, 20000), 0);
  run.pid = -1;
}

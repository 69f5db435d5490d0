// The supervisor core, driven with events and time: start order and readiness, restart policy
// with backoff and its limit, hang detection, the ordered stop and its escalation, commands.
#include <gtest/gtest.h>

#include <sys/socket.h>
#include <unistd.h>

#include <chrono>
#include <thread>

#include <filesystem>
#include <fstream>

#include "common/config.hpp"
#include "services/supervisor/process_host.hpp"
#include "services/supervisor/supervisor.hpp"

using namespace tether;
using P = process_status_t;
using Kind = SupervisorAction::Kind;

namespace {

constexpr Micros kS = 1'000'000;

std::string write_deploy(const std::string& body) {
  static int n = 0;
  const auto dir = std::filesystem::temp_directory_path() / ("tether-sup-core-" + std::to_string(getpid()));
  std::filesystem::create_directories(dir);
  const auto path = dir / ("deploy" + std::to_string(n++) + ".toml");
  std::ofstream(path) << body;
  return path.string();
}

DeployFile two_services(const std::string& extra_b = "") {
  DeployOverrides ov;
  ov.log_dir = "/tmp/unused";
  return load_deploy_file(write_deploy(R"(
[defaults]
backoff_s = 0.5
backoff_max_s = 1.5
max_restarts = 3
restart_window_s = 60
heartbeat_timeout_s = 1.0
stop_timeout_s = 2
[[service]]
name = "a"
command = "/bin/a"
[[service]]
name = "b"
command = "/bin/b"
depends_on = ["a"]
)" + extra_b),
                          ov);
}

std::vector<std::string> starts(const std::vector<SupervisorAction>& acts) {
  std::vector<std::string> s;
  for (const auto& a : acts)
    if (a.kind == Kind::kStart) s.push_back(a.service);
  return s;
}

// Brings a and b to RUNNING (pids 10 and 20) at t = 0.
struct Running {
  DeployFile d;
  Supervisor sup;
  Micros t = 0;
  explicit Running(DeployFile deploy) : d(std::move(deploy)), sup(d) {
    sup.start_all(t);
    EXPECT_EQ(starts(sup.poll(t)), std::vector<std::string>{"a"}) << "b waits for a";
    sup.on_spawned("a", 10, t);
    EXPECT_TRUE(starts(sup.poll(t)).empty()) << "a is not ready before its first heartbeat";
    sup.on_heartbeat("a", "a@h:10:0", 10, t);
    EXPECT_EQ(sup.find("a")->state, +P::STATE_RUNNING);
    EXPECT_EQ(starts(sup.poll(t)), std::vector<std::string>{"b"});
    sup.on_spawned("b", 20, t);
    sup.on_heartbeat("b", "b@h:20:0", 20, t);
    EXPECT_EQ(sup.find("b")->state, +P::STATE_RUNNING);
  }
  void beat(Micros until) {  // both services beat every 0.2 s until `until`
    for (; t < until; t += 200'000) {
      if (sup.find("a")->pid) sup.on_heartbeat("a", "a", sup.find("a")->pid, t);
      if (sup.find("b")->pid) sup.on_heartbeat("b", "b", sup.find("b")->pid, t);
      sup.poll(t);
    }
  }
};

}  // namespace

TEST(SupervisorCore, StartsInOrderAndWaitsForReadiness) {
  Running r(two_services());
}

TEST(SupervisorCore, AHeartbeatFromAnotherProcessOfTheSameNameDoesNotCount) {
  DeployFile d = two_services();
  Supervisor sup(d);
  sup.start_all(0);
  sup.poll(0);
  sup.on_spawned("a", 10, 0);
  sup.on_heartbeat("a", "a@elsewhere", 999, 0);
  EXPECT_EQ(sup.find("a")->state, +P::STATE_STARTING);
}

TEST(SupervisorCore, ACrashRestartsWithDoublingBackoffAndTheLimitLeavesItFailed) {
  Running r(two_services());
  r.sup.on_exit(20, -9, r.t);
  EXPECT_EQ(r.sup.find("b")->state, +P::STATE_RESTARTING);
  EXPECT_EQ(r.sup.find("b")->exit_code, -9);
  EXPECT_NE(r.sup.find("b")->reason.find("(killed by SIGKILL); restarting in 0.50 s"), std::string::npos)
      << r.sup.find("b")->reason;
  EXPECT_TRUE(starts(r.sup.poll(r.t + 400'000)).empty()) << "not before the backoff";
  EXPECT_EQ(starts(r.sup.poll(r.t + 500'000)), std::vector<std::string>{"b"});
  const double expected_backoff[] = {1.0, 1.5};  // doubled, capped at backoff_max_s
  Micros t = r.t + 500'000;
  for (double backoff : expected_backoff) {
    r.sup.on_spawned("b", 21, t);
    r.sup.on_exit(21, 3, t + 1000);
    t += 1000;
    char want[64];
    std::snprintf(want, sizeof want, "restarting in %.2f s", backoff);
    EXPECT_NE(r.sup.find("b")->reason.find(want), std::string::npos) << r.sup.find("b")->reason;
    t += from_seconds(backoff);
    EXPECT_EQ(starts(r.sup.poll(t)), std::vector<std::string>{"b"});
  }
  EXPECT_EQ(r.sup.find("b")->restarts, 3);
  r.sup.on_spawned("b", 22, t);
  r.sup.on_exit(22, 3, t + 1000);
  EXPECT_EQ(r.sup.find("b")->state, +P::STATE_FAILED);
  EXPECT_NE(r.sup.find("b")->reason.find("restart limit reached (3 in 60.00 s)"), std::string::npos);
  EXPECT_TRUE(starts(r.sup.poll(t + 100 * kS)).empty()) << "FAILED stays down";
}

TEST(SupervisorCore, RestartsOutsideTheWindowDoNotCountTowardsTheLimit) {
  Running r(two_services());
  Micros t = 0;
  for (int i = 0; i < 6; ++i) {  // one crash every 61 s: never 3 within 60 s
    t += 61 * kS;
    r.sup.on_exit(r.sup.find("b")->pid, 1, t);
    ASSERT_EQ(r.sup.find("b")->state, +P::STATE_RESTARTING) << i;
    t += kS;
    ASSERT_EQ(starts(r.sup.poll(t)), std::vector<std::string>{"b"});
    r.sup.on_spawned("b", 30 + i, t);
  }
}

TEST(SupervisorCore, ACleanExitIsNotRestartedOnFailureButIsWithAlways) {
  {
    Running r(two_services());
    r.sup.on_exit(20, 0, 0);
    EXPECT_EQ(r.sup.find("b")->state, +P::STATE_EXITED);
    EXPECT_TRUE(starts(r.sup.poll(10 * kS)).empty());
  }
  {
    Running r(two_services("restart = \"always\"\n"));
    r.sup.on_exit(20, 0, 0);
    EXPECT_EQ(r.sup.find("b")->state, +P::STATE_RESTARTING);
  }
  {
    Running r(two_services("restart = \"never\"\n"));
    r.sup.on_exit(20, 1, 0);
    EXPECT_EQ(r.sup.find("b")->state, +P::STATE_EXITED);
  }
}

TEST(SupervisorCore, AHungServiceIsKilledAndRestarted) {
  Running r(two_services());
  r.beat(kS);
  // b goes silent (SIGSTOP); a keeps beating.
  std::vector<SupervisorAction> kill;
  for (Micros t = kS; t < 3 * kS && kill.empty(); t += 50'000) {
    r.sup.on_heartbeat("a", "a", 10, t);
    for (const auto& a : r.sup.poll(t))
      if (a.kind == Kind::kSignal) kill.push_back(a), r.t = t;
  }
  ASSERT_EQ(kill.size(), 1u);
  EXPECT_EQ(kill[0].service, "b");
  EXPECT_EQ(kill[0].signal, SIGKILL);
  EXPECT_NEAR(to_seconds(r.t), 0.8 + 1.0, 0.06) << "killed one heartbeat_timeout after its last heartbeat";
  r.sup.on_exit(20, -SIGKILL, r.t);
  EXPECT_EQ(r.sup.find("b")->state, +P::STATE_RESTARTING);
  EXPECT_NE(r.sup.find("b")->reason.find("hung"), std::string::npos);
  EXPECT_EQ(r.sup.find("a")->state, +P::STATE_RUNNING);
}

TEST(SupervisorCore, AServiceThatNeverBeatsIsKilledAfterTheReadyTimeout) {
  DeployFile d = two_services("ready_timeout_s = 3\n");
  Supervisor sup(d);
  sup.start_all(0);
  sup.poll(0);
  sup.on_spawned("a", 10, 0);
  sup.on_heartbeat("a", "a", 10, 0);
  sup.poll(0);
  sup.on_spawned("b", 20, 0);
  for (Micros t = 0; t < 3 * kS; t += 100'000) {
    sup.on_heartbeat("a", "a", 10, t);
    ASSERT_TRUE(sup.poll(t).empty()) << t;
  }
  sup.on_heartbeat("a", "a", 10, 3 * kS + 100'000);
  const auto acts = sup.poll(3 * kS + 100'000);
  ASSERT_EQ(acts.size(), 1u);
  EXPECT_EQ(acts[0].service, "b");
  EXPECT_EQ(acts[0].signal, SIGKILL);
}

TEST(SupervisorCore, StopAllGoesInReverseOrderOneAtATimeAndEscalates) {
  Running r(two_services());
  r.sup.stop_all(0, "test");
  auto acts = r.sup.poll(0);
  ASSERT_EQ(acts.size(), 1u);
  EXPECT_EQ(acts[0].service, "b") << "the last started stops first";
  EXPECT_EQ(acts[0].signal, SIGINT);
  EXPECT_TRUE(r.sup.poll(kS).empty()) << "a waits until b is down";
  acts = r.sup.poll(2 * kS);
  ASSERT_EQ(acts.size(), 1u);
  EXPECT_EQ(acts[0].signal, SIGKILL) << "b ignored SIGINT for stop_timeout_s";
  r.sup.on_exit(20, -9, 2 * kS);
  EXPECT_EQ(r.sup.find("b")->state, +P::STATE_STOPPED) << "a stop is not a crash: no restart";
  acts = r.sup.poll(2 * kS);
  ASSERT_EQ(acts.size(), 1u);
  EXPECT_EQ(acts[0].service, "a");
  r.sup.on_exit(10, 0, 2 * kS);
  EXPECT_TRUE(r.sup.all_down());
}

TEST(SupervisorCore, CommandsStopStartAndRestartOneService) {
  Running r(two_services());
  EXPECT_EQ(r.sup.command("stop b", 0).rfind("ok", 0), 0u);
  auto acts = r.sup.poll(0);
  ASSERT_EQ(acts.size(), 1u);
  EXPECT_EQ(acts[0].signal, SIGINT);
  r.sup.on_exit(20, 0, 0);
  EXPECT_EQ(r.sup.find("b")->state, +P::STATE_STOPPED);
  EXPECT_TRUE(starts(r.sup.poll(kS)).empty()) << "stopped stays stopped";
  EXPECT_EQ(r.sup.command("start b", kS).rfind("ok", 0), 0u);
  EXPECT_EQ(starts(r.sup.poll(kS)), std::vector<std::string>{"b"});
  r.sup.on_spawned("b", 21, kS);
  EXPECT_EQ(r.sup.command("restart b", kS).rfind("ok", 0), 0u);
  acts = r.sup.poll(kS);
  ASSERT_EQ(acts.size(), 1u);
  r.sup.on_exit(21, 0, kS);
  EXPECT_EQ(starts(r.sup.poll(kS)), std::vector<std::string>{"b"}) << "restart = stop, then start";
  EXPECT_EQ(r.sup.find("b")->restarts, 1);
  EXPECT_EQ(r.sup.command("stop nosuch", kS).rfind("error no service", 0), 0u);
  EXPECT_EQ(r.sup.command("explode b", kS).rfind("error unknown command", 0), 0u);
  EXPECT_NE(r.sup.command("list", kS).find("RUNNING"), std::string::npos);
}

TEST(SupervisorCore, JobsDoneReportsTheFirstFailure) {
  DeployOverrides ov;
  ov.log_dir = "/tmp/unused";
  DeployFile d = load_deploy_file(write_deploy(R"(
[supervisor]
stop_when = "jobs_done"
[[service]]
name = "svc"
command = "/bin/svc"
readiness = "started"
[[service]]
name = "job"
command = "/bin/job"
readiness = "started"
job = true
)"),
                                  ov);
  Supervisor sup(d);
  sup.start_all(0);
  EXPECT_EQ(starts(sup.poll(0)), (std::vector<std::string>{"svc", "job"}));
  sup.on_spawned("svc", 1, 0);
  sup.on_spawned("job", 2, 0);
  int code = -1;
  EXPECT_FALSE(sup.jobs_done(&code));
  sup.on_exit(2, 4, kS);
  EXPECT_EQ(sup.find("job")->state, +P::STATE_EXITED) << "a job never restarts";
  EXPECT_TRUE(sup.jobs_done(&code));
  EXPECT_EQ(code, 4);
}

TEST(DeployFile, ExpandsVarsAndDropsEmptyArguments) {
  DeployOverrides ov;
  ov.log_dir = "/tmp/logs";
  ov.vars["flag"] = "";
  DeployFile d = load_deploy_file(write_deploy(R"(
[vars]
robot = "arm7"
flag = "--no-cameras"
cfg = "${deploy_dir}/x.toml"
[[service]]
name = "s"
command = "${build}/s"
args = ["--robot", "${robot}", "${flag}", "--config", "${cfg}", "--out", "${log_dir}/e"]
env = { A = "${robot}" }
)"),
                                  ov);
  const auto& s = d.services.at(0);
  EXPECT_EQ(s.args, (std::vector<std::string>{"--robot", "arm7", "--config", d.dir + "/x.toml", "--out", "/tmp/logs/e"}));
  EXPECT_EQ(s.env.at("A"), "arm7");
}

TEST(DeployFile, RejectsMistakesWithTheReason) {
  DeployOverrides ov;
  ov.log_dir = "/tmp/unused";
  auto error = [&](const std::string& body) {
    try {
      load_deploy_file(write_deploy(body), ov);
    } catch (const ConfigError& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  EXPECT_NE(error("[[service]]\nname = \"a\"\ncommand = \"/x\"\ndepends_on = [\"b\"]\n")
                .find("depends_on \"b\" is not a service listed before it"),
            std::string::npos);
  EXPECT_NE(error("[[service]]\nname = \"a\"\ncommand = \"/x\"\n[[service]]\nname = \"a\"\ncommand = \"/y\"\n")
                .find("a second service"),
            std::string::npos);
  EXPECT_NE(error("[[service]]\nname = \"a\"\ncommand = \"${nope}/x\"\n").find("unknown variable ${nope}"), std::string::npos);
  EXPECT_NE(error("[[service]]\nname = \"a\"\ncommand = \"/x\"\nrestrat = \"always\"\n").find("unknown key 'service[0].restrat'"),
            std::string::npos);
  EXPECT_NE(error("[[service]]\nname = \"a\"\ncommand = \"/x\"\nrestart = \"sometimes\"\n").find("is not one of"),
            std::string::npos);
  EXPECT_NE(error("[[service]]\nname = \"a\"\ncommand = \"/x\"\nstop_signal = \"SIGWHAT\"\n").find("unknown signal"),
            std::string::npos);
  EXPECT_NE(error("[[service]]\nname = \"a\"\ncommand = \"/x\"\njob = true\nrestart = \"always\"\n").find("a job cannot restart"),
            std::string::npos);
  EXPECT_NE(error("[supervisor]\nname = \"x\"\n").find("no [[service]] entries"), std::string::npos);
}

// Nothing restarts into motion: a stage between the device and the follower that is not
// required_for_motion could restart without a revoke. Such a deploy file cannot be loaded.
TEST(DeployFile, AMotionPathStageThatIsNotRequiredForMotionIsRefused) {
  DeployOverrides ov;
  ov.log_dir = "/tmp/unused";
  for (const char* bin : {"tether-mapper", "tether-servo", "tether-policy", "tether-leader", "tether-retarget"}) {
    std::string why = "no error";
    try {
      load_deploy_file(write_deploy(std::string("[[service]]\nname = \"stage\"\ncommand = \"/opt/x/") + bin + "\"\n"), ov);
    } catch (const ConfigError& e) {
      why = e.what();
    }
    EXPECT_NE(why.find("is on the motion path: set required_for_motion = true"), std::string::npos) << bin << ": " << why;
  }
  EXPECT_NO_THROW(load_deploy_file(
      write_deploy("[[service]]\nname = \"m\"\ncommand = \"/opt/x/tether-mapper\"\nrequired_for_motion = true\n"), ov));
  EXPECT_NO_THROW(load_deploy_file(write_deploy("[[service]]\nname = \"l\"\ncommand = \"/opt/x/tether-logger\"\n"), ov));
}

TEST(DeployFile, TheShippedDeployFilesLoad) {
  DeployOverrides ov;
  ov.log_dir = "/tmp/unused";
  for (const char* f : {"sim-teleop.toml", "collect.toml", "drill.toml", "evaluate.toml", "calibrate-live.toml", "gamepad.toml",
                        "viewer.toml", "hand.toml"}) {
    const DeployFile d = load_deploy_file(std::string(TETHER_SOURCE_DIR) + "/deploy/" + f, ov);
    EXPECT_GE(d.services.size(), 6u) << f;
    for (const auto& s : d.services) EXPECT_TRUE(std::filesystem::exists(s.command)) << f << ": " << s.command;
  }
}

// A service must not inherit the supervisor's sockets: LCM opens its receive socket without
// close-on-exec, and a child holding it shares its queue and any socket filter the child sets
// (a child's kernel channel filter on it would cut the supervisor off from the heartbeats).
TEST(ProcessHostFds, AChildInheritsNoDescriptorOfTheSupervisorBeyondStdio) {
  namespace fs = std::filesystem;
  const int sock = ::socket(AF_INET, SOCK_DGRAM, 0);  // like LCM's: no SOCK_CLOEXEC
  ASSERT_GE(sock, 0);
  const int high = ::dup2(sock, 57);
  ASSERT_EQ(high, 57);
  const fs::path log = fs::temp_directory_path() / ("tether-fds-" + std::to_string(getpid()) + ".log");
  fs::remove(log);
  tether::ServiceSpec spec;
  spec.name = "fd-probe";
  spec.command = "/bin/sh";
  spec.args = {"-c", "if [ -e /proc/self/fd/57 ]; then echo inherited; else echo clean; fi"};
  tether::ProcessHost host;
  const pid_t pid = host.spawn(spec, log.string(), "");
  ASSERT_GT(pid, 0);
  int code = -1000;
  for (int i = 0; i < 200 && code == -1000; ++i) {
    for (auto [p, c] : host.reap())
      if (p == pid) code = c;
    if (code == -1000) std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  ::close(high);
  ::close(sock);
  ASSERT_EQ(code, 0);
  std::ifstream in(log);
  std::string line;
  std::getline(in, line);
  EXPECT_EQ(line, "clean");
  fs::remove(log);
}

// tether-timens: runs a command in a new time namespace whose CLOCK_MONOTONIC is the machine's plus
// an offset with a fractional part (util-linux's unshare --monotonic takes whole seconds). The
// two-host rig (deploy/two-host) starts each host's process group under one, so the hosts
// disagree about time by a known, non-integer amount. Needs CAP_SYS_ADMIN (root).
// The kernel reads the offsets against the initial time namespace's clock, also when this runs
// inside another time namespace (measured: --monotonic 5 inside --monotonic 100 reads the
// machine's + 5). --monotonic-file reads the offset when the command starts, so a service its
// supervisor restarts comes back on whatever clock the file says then: a host's clock stepping
// under its running software, as the rig's clock-step drill makes it.
#include <sched.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <string>
#include <vector>

#include "common/cli.hpp"

#ifndef CLONE_NEWTIME
#define CLONE_NEWTIME 0x00000080
#endif

namespace {
pid_t g_child = -1;
void forward(int sig) {
  if (g_child > 0) kill(g_child, sig);
}
}  // namespace

int main(int argc, char** argv) {
  CLI::App app(
      "Runs COMMAND in a new time namespace whose CLOCK_MONOTONIC reads this one's plus SECONDS (fractions allowed; "
      "signals are passed on, the exit status is the command's).",
      "tether-timens");
  double seconds = 0;
  std::vector<std::string> command;
  std::string offset_file;
  auto* given = app.add_option("--monotonic", seconds, "offset of CLOCK_MONOTONIC from the machine's [s], e.g. 1000.3725");
  app.add_option("--monotonic-file", offset_file, "read the offset [s] from this file (one number) at start instead")
      ->excludes(given);
  app.add_option("command", command, "the command and its arguments (after --)")->required();
  CLI11_PARSE(app, argc, argv);
  if (!offset_file.empty()) {
    std::ifstream in(offset_file);
    if (!(in >> seconds)) {
      std::fprintf(stderr, "tether-timens: %s: no offset in seconds in it\n", offset_file.c_str());
      return 2;
    }
  } else if (given->count() == 0) {
    std::fprintf(stderr, "tether-timens: give --monotonic SECONDS or --monotonic-file FILE\n");
    return 2;
  }
  if (!std::isfinite(seconds) || std::abs(seconds) > 1e9) {
    std::fprintf(stderr, "tether-timens: --monotonic %g is not a usable offset\n", seconds);
    return 2;
  }
  // The kernel takes whole seconds and nanoseconds in [0, 1e9).
  long long sec = static_cast<long long>(std::floor(seconds));
  long long nsec = std::llround((seconds - static_cast<double>(sec)) * 1e9);
  if (nsec >= 1'000'000'000) ++sec, nsec -= 1'000'000'000;
  if (unshare(CLONE_NEWTIME) != 0) {
    std::fprintf(stderr, "tether-timens: unshare(CLONE_NEWTIME): %s (root and a kernel >= 5.6 are needed)\n",
                 std::strerror(errno));
    return 2;
  }
  {  // Offsets are written before any process enters the namespace (the first child does).
    std::ofstream f("/proc/self/timens_offsets");
    f << "monotonic " << sec << " " << nsec << "\n";
    f.flush();
    if (!f) {
      std::fprintf(stderr, "tether-timens: writing /proc/self/timens_offsets failed: %s\n", std::strerror(errno));
      return 2;
    }
  }
  signal(SIGINT, forward);
  signal(SIGTERM, forward);
  signal(SIGHUP, forward);
  g_child = fork();
  if (g_child < 0) {
    std::perror("tether-timens: fork");
    return 2;
  }
  if (g_child == 0) {  // the child is the namespace's first process
    signal(SIGINT, SIG_DFL);
    signal(SIGTERM, SIG_DFL);
    signal(SIGHUP, SIG_DFL);
    std::vector<char*> args;
    for (auto& a : command) args.push_back(a.data());
    args.push_back(nullptr);
    execvp(args[0], args.data());
    std::fprintf(stderr, "tether-timens: %s: %s\n", args[0], std::strerror(errno));
    _exit(127);
  }
  int status = 0;
  while (waitpid(g_child, &status, 0) < 0 && errno == EINTR) {
  }
  if (WIFEXITED(status)) return WEXITSTATUS(status);
  return 128 + WTERMSIG(status);
}

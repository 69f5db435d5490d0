#pragma once
// Starting and reaping the project's binaries from tests.
#include <signal.h>
#include <sys/wait.h>

#include <chrono>
#include <string>
#include <thread>
#include <vector>

#include "common/process_spawn.hpp"

namespace tether::testing {

// argv[0] with the test's environment, through the project's one spawner; -1 when it cannot start.
inline pid_t spawn(const std::vector<std::string>& args) {
  try {
    return spawn_process(args);
  } catch (const std::exception&) {
    return -1;
  }
}

// Exit code, -signal when killed, -1000 (after SIGKILL) when it did not exit in time.
using tether::wait_exit;

}  // namespace tether::testing

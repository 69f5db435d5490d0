#pragma once
// What the benchmark programs share: spawning the project's binaries with a private bus,
// stopping them, a latency row for tables and JSON, and where the binaries are.
#include <fcntl.h>
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <string>
#include <thread>
#include <cstdlib>
#include <vector>

#include "common/data_dir.hpp"
#include "common/stats.hpp"

extern char** environ;

namespace tether::bench {

// Where the services a bench starts come from: this tree (the folder above this binary's bin/),
// or TETHER_BENCH_SERVICES_DIR (another build tree, e.g. the commit before a change, so both run
// in one session on one machine).
inline std::string build_dir() {
  const char* other = std::getenv("TETHER_BENCH_SERVICES_DIR");
  return other && *other ? other : std::filesystem::path(executable_dir()).parent_path().string();
}
// A binary of build_dir(): bin/NAME, or where a tree from before the bin/ layout put it
// (services/*/NAME, tools/NAME), so seal-compare can still run an older build beside this one.
inline std::string binary(const std::string& name) {
  namespace fs = std::filesystem;
  const fs::path root = build_dir();
  if (fs::exists(root / "bin" / name)) return (root / "bin" / name).string();
  if (fs::exists(root / "tools" / name)) return (root / "tools" / name).string();
  std::error_code ec;
  for (const auto& dir : fs::directory_iterator(root / "services", ec))
    if (fs::exists(dir.path() / name)) return (dir.path() / name).string();
  return (root / "bin" / name).string();  // spawning it names what is missing
}
// The deploy files for the services of build_dir(): TETHER_BENCH_SERVICES_SOURCE (that build's
// source tree) when set, so an older supervisor reads the deploy files it understands.
inline std::string services_data_dir() {
  const char* other = std::getenv("TETHER_BENCH_SERVICES_SOURCE");
  return other && *other ? other : data_dir();
}

// posix_spawn with stdout/stderr to log_path ("" = inherit); throws on failure.
inline pid_t spawn(const std::vector<std::string>& args, const std::string& log_path = "") {
  std::vector<char*> argv;
  for (const auto& a : args) argv.push_back(const_cast<char*>(a.c_str()));
  argv.push_back(nullptr);
  posix_spawn_file_actions_t fa;
  posix_spawn_file_actions_init(&fa);
  if (!log_path.empty()) {
    posix_spawn_file_actions_addopen(&fa, 1, log_path.c_str(), O_WRONLY | O_CREAT | O_APPEND, 0644);
    posix_spawn_file_actions_adddup2(&fa, 1, 2);
  }
  pid_t pid = -1;
  const int rc = posix_spawn(&pid, argv[0], &fa, nullptr, argv.data(), environ);
  posix_spawn_file_actions_destroy(&fa);
  if (rc != 0) throw std::runtime_error(args[0] + ": cannot start");
  return pid;
}

// SIGINT, then SIGKILL after timeout_ms. Returns the exit code (or -signal).
inline int stop(pid_t pid, int timeout_ms = 5000, int sig = SIGINT) {
  kill(pid, sig);
  for (int waited = 0; waited < timeout_ms; waited += 10) {
    int status = 0;
    if (waitpid(pid, &status, WNOHANG) == pid) return WIFEXITED(status) ? WEXITSTATUS(status) : -WTERMSIG(status);
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  kill(pid, SIGKILL);
  waitpid(pid, nullptr, 0);
  return -SIGKILL;
}

// A latency distribution in microseconds as a table row and JSON (ms).
inline nlohmann::json stats_json(const StreamingStats& s) {
  return {{"count", s.count()},
          {"p50_ms", s.p50() / 1e3},
          {"p95_ms", s.quantile(0.95) / 1e3},
          {"p99_ms", s.quantile(0.99) / 1e3},
          {"max_ms", s.max() / 1e3},
          {"mean_ms", s.mean() / 1e3}};
}
inline std::string stats_row(const std::string& name, const StreamingStats& s) {
  char b[200];
  std::snprintf(b, sizeof b, "%-28s %8llu %9.3f %9.3f %9.3f %9.3f\n", name.c_str(), static_cast<unsigned long long>(s.count()),
                s.p50() / 1e3, s.quantile(0.95) / 1e3, s.quantile(0.99) / 1e3, s.max() / 1e3);
  return b;
}
inline std::string stats_header() {
  char b[200];
  std::snprintf(b, sizeof b, "%-28s %8s %9s %9s %9s %9s\n", "STAGE [ms]", "N", "p50", "p95", "p99", "max");
  return b;
}

inline void write_json(const std::string& path, const nlohmann::json& j) {
  if (path.empty()) return;
  std::ofstream f(path);
  if (!f) throw std::runtime_error(path + ": cannot write");
  f << j.dump(2) << "\n";
}

}  // namespace tether::bench

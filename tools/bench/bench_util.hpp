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
#include "common/process_spawn.hpp"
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

// A binary with stdout/stderr to log_path ("" = inherited), through the project's one spawner;
// throws when it cannot start.
inline pid_t spawn(const std::vector<std::string>& args, const std::string& log_path = "") {
  SpawnOptions o;
  o.log_path = log_path;
  return spawn_process(args, o);
}

// SIGINT, then SIGKILL after timeout_ms. Returns the exit code (or -signal).
inline int stop(pid_t pid, int timeout_ms = 5000, int sig = SIGINT) {
  return stop_process(pid, timeout_ms, sig);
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

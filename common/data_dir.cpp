#include "common/data_dir.hpp"

#include <cstdlib>
#include <filesystem>
#include <mutex>
#include <optional>
#include <stdexcept>

namespace tether {
namespace fs = std::filesystem;

namespace {

// A folder counts as Tether's data when it holds the robot models: every binary that reads data
// reads those or something installed beside them.
bool holds_data(const fs::path& dir) {
  std::error_code ec;
  return fs::is_directory(dir / "sim" / "models", ec);
}

std::mutex g_mutex;
std::optional<std::string> g_dir;

std::string find_data_dir() {
  if (const char* env = std::getenv("TETHER_DATA_DIR"); env && *env) {
    if (!holds_data(env)) throw std::runtime_error(std::string("TETHER_DATA_DIR=") + env + " holds no sim/models");
    return fs::absolute(env).lexically_normal().string();
  }
  std::string tried;
  fs::path prefix = executable_dir();
  for (int up = 0; up < 3 && !prefix.empty(); ++up, prefix = prefix.parent_path()) {
    const fs::path candidate = prefix / "share" / "tether";
    if (holds_data(candidate)) return candidate.lexically_normal().string();
    tried += (tried.empty() ? "" : ", ") + candidate.string();
    if (prefix == prefix.root_path()) break;
  }
  throw std::runtime_error("cannot find Tether's data (sim/models) in " + tried + ": pass --data-dir DIR or set TETHER_DATA_DIR");
}

}  // namespace

std::string executable_dir() {
  std::error_code ec;
  const fs::path exe = fs::read_symlink("/proc/self/exe", ec);
  return ec ? fs::current_path().string() : exe.parent_path().string();
}

const std::string& data_dir() {
  std::lock_guard lock(g_mutex);
  if (!g_dir) g_dir = find_data_dir();
  return *g_dir;
}

std::string data_path(const std::string& relative) {
  return data_dir() + "/" + relative;
}

void set_data_dir(const std::string& dir) {
  if (!holds_data(dir)) throw std::runtime_error("--data-dir " + dir + " holds no sim/models");
  std::lock_guard lock(g_mutex);
  g_dir = fs::absolute(dir).lexically_normal().string();
}

}  // namespace tether

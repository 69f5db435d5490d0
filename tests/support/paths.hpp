#pragma once
// Where a test finds the sources, the build tree and the binaries, worked out when it runs: a
// test program lives in <build>/tests/, the shipped binaries in <build>/bin/, and
// <build>/share/tether/sim/models links into the source tree (cmake/TetherInstall.cmake). No path
// is compiled into a test, so a clone elsewhere (CI) reuses the compiled test objects (ccache).
// Every test program gets this header (tests/CMakeLists.txt force-includes it), so the names
// below read as they did when they were compile definitions.
#include <filesystem>
#include <stdexcept>
#include <string>

namespace tether::testing {

inline const std::string& build_dir() {
  static const std::string dir = [] {
    std::error_code ec;
    const auto exe = std::filesystem::read_symlink("/proc/self/exe", ec);
    return ec ? std::string() : exe.parent_path().parent_path().string();  // <build>/tests/test_x
  }();
  return dir;
}

inline const std::string& source_dir() {
  static const std::string dir = [] {
    std::error_code ec;
    const auto models = std::filesystem::canonical(build_dir() + "/share/tether/sim/models", ec);
    return ec ? std::string() : models.parent_path().parent_path().string();  // <source>/sim/models
  }();
  return dir;
}

inline std::string bin(const std::string& name) {
  return build_dir() + "/bin/" + name;
}

}  // namespace tether::testing

#define TETHER_SOURCE_DIR (::tether::testing::source_dir().c_str())
#define TETHER_BUILD_DIR (::tether::testing::build_dir().c_str())
#define TETHER_PINGPONG_BIN (::tether::testing::build_dir() + "/tests/tether-test-pingpong")
#define TETHER_AUTHORITY_BIN (::tether::testing::bin("tether-authority"))
#define TETHER_MAPPER_BIN (::tether::testing::bin("tether-mapper"))
#define TETHER_SERVO_BIN (::tether::testing::bin("tether-servo"))
#define TETHER_LOGGER_BIN (::tether::testing::bin("tether-logger"))
#define TETHER_SUPERVISOR_BIN (::tether::testing::bin("tether-supervisor"))
#define TETHER_FOLLOWER_SIM_BIN (::tether::testing::bin("tether-follower-sim"))
#define TETHER_DEVICE_EVDEV_BIN (::tether::testing::bin("tether-device-evdev"))

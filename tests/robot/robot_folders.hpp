#pragma once
// Robot folders for the bring-your-own-robot tests: tests/robots/armx imported once per test
// program into the build tree's test artifacts, and copies of it to plant faults in.
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

#include <gtest/gtest.h>

#include "tools/robot/robot_check.hpp"
#include "tools/robot/urdf_import.hpp"

namespace tether::testing {
namespace fs = std::filesystem;

inline std::string armx_urdf() {
  return TETHER_SOURCE_DIR + std::string("/tests/robots/armx/armx.urdf");
}

inline std::string read(const std::string& path) {
  std::ifstream in(path);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

inline void write(const std::string& path, const std::string& text) {
  std::ofstream(path) << text;
}

// A fresh folder under the build tree's test artifacts, one set per test (ctest runs tests in
// parallel, each in its own process).
inline std::string folder(const std::string& name) {
  const auto* test = ::testing::UnitTest::GetInstance()->current_test_info();
  const fs::path dir = fs::path(build_dir()) / "test-artifacts" / "robots" / (test ? test->name() : "suite") / name;
  fs::remove_all(dir);
  return dir.string();
}

inline const RobotCheck* find(const RobotCheckReport& r, const std::string& name) {
  for (const auto& c : r.checks)
    if (c.name == name) return &c;
  return nullptr;
}

// The folder armx imports into, made once per test program (the import solves IK; the faults copy it).
inline const std::string& imported_armx() {
  static const std::string dir = [] {
    const std::string d = folder("armx");
    import_urdf(armx_urdf(), d, {});
    return d;
  }();
  return dir;
}

inline std::string copy_of_armx(const std::string& name) {
  const std::string d = folder(name);
  fs::create_directories(fs::path(d).parent_path());
  fs::copy(imported_armx(), d, fs::copy_options::recursive);
  return d;
}

inline std::string replace_once(std::string text, const std::string& from, const std::string& to) {
  const auto at = text.find(from);
  EXPECT_NE(at, std::string::npos) << "the fixture no longer holds: " << from;
  if (at != std::string::npos) text.replace(at, from.size(), to);
  return text;
}

}  // namespace tether::testing

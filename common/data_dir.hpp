#pragma once
// Where Tether's data lives: robot models, scenes, default configs, fault scenarios.
//
// The build tree mirrors the install layout (binaries in bin/, data in share/tether/, which the
// build links to the source folders), so one rule finds the data from both:
//   1. --data-dir DIR (every binary: run_main) or set_data_dir();
//   2. $TETHER_DATA_DIR;
//   3. <prefix>/share/tether, where <prefix> is the running binary's folder or one of its two
//      parents (bin/tether-servo in a prefix or a build tree; tests/test_x in a build tree).
// Nothing is found through the source path baked in at build time: an installed tree works
// after the sources and the build tree are gone (tests/deploy/test_install.sh).
#include <string>

namespace tether {

// The data folder (absolute); throws std::runtime_error with what was tried when none is found.
const std::string& data_dir();
// data_dir() + "/" + relative, e.g. data_path("sim/models/arm7/arm7.toml").
std::string data_path(const std::string& relative);
// (What --robot names, a shipped arm or a robot folder: robot_files() in common/robot.)
// An explicit folder (the --data-dir flag); must hold sim/models. Throws when it does not.
void set_data_dir(const std::string& dir);
// The running binary's folder (from /proc/self/exe).
std::string executable_dir();

}  // namespace tether

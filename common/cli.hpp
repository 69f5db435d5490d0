#pragma once
// What every Tether binary shares: --config, --lcm-url, --version, and a main wrapper that turns
// any error into one line on stderr and a non-zero exit (2 = bad input or config).
#include <CLI/CLI.hpp>

#include <functional>
#include <vector>
#include <string>

#include "common/version.hpp"

namespace tether {

struct CommonFlags {
  std::string config_path;  // empty: defaults only
  std::string lcm_url;      // empty: default_lcm_url()
};

void add_common_flags(CLI::App& app, CommonFlags& flags, bool with_lcm = true);

// Loads --config (or an empty config when none was given).
class Config load_config_or_defaults(const std::string& path);

// Parses argv into app, then runs body. Exceptions become "<program>: error: <what>", exit 2.
int run_main(CLI::App& app, int argc, char** argv, const std::function<int()>& body);

}  // namespace tether

#include "common/cli.hpp"

#include "common/node.hpp"

#include <algorithm>
#include <iostream>

#include "common/config.hpp"
#include "common/data_dir.hpp"
#include "common/runtime.hpp"

namespace tether {

const char* software_version() {
  return TETHER_GIT_DESCRIBE;
}

void add_common_flags(CLI::App& app, CommonFlags& flags, bool with_lcm) {
  app.add_option("-c,--config", flags.config_path, "TOML config file (unknown keys are errors)")->check(CLI::ExistingFile);
  if (with_lcm)
    app.add_option("--lcm-url", flags.lcm_url,
                   std::string("LCM bus URL (default $TETHER_LCM_URL or ") + kTetherDefaultLcmUrl + ")");
  app.set_version_flag("--version", std::string(software_version()));
  app.add_flag_callback(
      "--print-config", [] { request_config_print(); },
      "print every config key this program reads (default, range, unit, meaning) as Markdown, then exit");
}

void accept_other_service_sections(Config& cfg, const std::vector<std::string>& own) {
  static const char* kSections[] = {"authority",  "mapper",      "servo",    "follower", "follower_sim", "operator",
                                    "device_sim", "calibration", "session",  "feedback", "logger",       "lockstep",
                                    "policy",     "leader",      "retarget", "hand_sim", "webxr",        "planner"};
  for (const char* s : kSections)
    if (std::find(own.begin(), own.end(), s) == own.end()) cfg.accept_subtree(s);
}

Config load_config_or_defaults(const std::string& path) {
  Config c = path.empty() ? Config() : Config::load_file(path);
  c.mark_program_config();  // the config --print-config prints
  return c;
}

int run_main(CLI::App& app, int argc, char** argv, const std::function<int()>& body) {
  // Every binary takes --data-dir (common/data_dir.hpp): before a subcommand, if it has any.
  std::string data_dir_flag;
  if (!app.get_option_no_throw("--data-dir"))
    app.add_option("--data-dir", data_dir_flag, "Tether's data folder (default $TETHER_DATA_DIR or <binary>/../share/tether)");
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  }
  // Exit codes: 2 = bad input (config, flags, files: nothing started), 3 = a running node failed
  // (a handler or timer threw; its on_shutdown ran), as the supervisor and scripts read them.
  try {
    if (!data_dir_flag.empty()) set_data_dir(data_dir_flag);
    return body();
  } catch (const ConfigPrinted&) {
    return 0;
  } catch (const NodeFailure& e) {
    std::cerr << app.get_name() << ": crashed: " << e.what() << std::endl;
    return 3;
  } catch (const std::exception& e) {
    std::cerr << app.get_name() << ": error: " << e.what() << std::endl;
    return 2;
  }
}

}  // namespace tether

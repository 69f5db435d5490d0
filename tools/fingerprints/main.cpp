// tether-fingerprints: prints the generated LCM fingerprints, checks them against the lock, or
// rewrites the lock (announcing a new type).
#include <fstream>
#include <iostream>
#include <sstream>

#include "common/cli.hpp"
#include "common/fingerprint_lock.hpp"

int main(int argc, char** argv) {
  CLI::App app("Prints Tether's LCM type fingerprints; --check compares them with the lock.", "tether-fingerprints");
  std::string check_path, write_path;
  app.add_option("--check", check_path, "lock file to compare with; exit 1 on any violation")->check(CLI::ExistingFile);
  app.add_option("--write", write_path, "write the current fingerprints as the new lock");
  app.set_version_flag("--version", std::string(tether::software_version()));
  return tether::run_main(app, argc, argv, [&] {
    const auto generated = tether::generated_fingerprints();
    if (!write_path.empty()) {
      std::ofstream(write_path) << tether::format_fingerprint_lock(generated);
      std::cout << "wrote " << generated.size() << " fingerprints to " << write_path << "\n";
      return 0;
    }
    if (check_path.empty()) {
      std::cout << tether::format_fingerprint_lock(generated);
      return 0;
    }
    std::ifstream in(check_path);
    std::stringstream text;
    text << in.rdbuf();
    const auto errors = tether::check_fingerprint_lock(generated, tether::parse_fingerprint_lock(text.str(), check_path));
    for (const auto& e : errors) std::cerr << "tether-fingerprints: " << e << "\n";
    if (!errors.empty()) return 1;
    std::cout << "tether-fingerprints: " << generated.size() << " types match " << check_path << "\n";
    return 0;
  });
}

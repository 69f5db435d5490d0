// tether-audit: read-only audit of an episodes folder; exit 1 on blockers.
#include <iostream>

#include "common/cli.hpp"
#include "tools/audit/audit.hpp"

int main(int argc, char** argv) {
  CLI::App app(
      "Audits recorded episodes: schema, streams, gaps, stamps, calibration epochs, clutch representation, "
      "acceptance rules and split leakage. Exit 1 on blockers.",
      "tether-audit");
  std::string folder, split, report;
  bool json = false;
  tether::AuditRules rules;
  app.add_option("folder", folder, "episodes folder (tether-logger output)")->required();
  app.add_option("--split", split, "split file: JSON {\"train\": [episode ids], \"valid\": [...]}");
  app.add_option("--min-command-rate-fraction", rules.min_command_rate_fraction, "of nominal (default 0.84)");
  app.add_option("--max-p99-latency-s", rules.max_p99_latency_s, "acquire->state p99 budget (default 0.05)");
  app.add_option("--max-clock-uncertainty-s", rules.max_clock_uncertainty_s,
                 "a remote host's clock known no better than this excludes the episode (default 0.01)");
  app.add_flag("--json", json, "print JSON");
  app.add_option("--report", report, "write the collection report (Markdown + PNG) into this folder");
  app.set_version_flag("--version", std::string(tether::software_version()));
  return tether::run_main(app, argc, argv, [&] {
    const auto r = tether::audit_folder(folder, split, rules);
    std::cout << (json ? r.to_json().dump(2) + "\n" : r.to_text());
    if (!report.empty()) {
      tether::write_collection_report(r, report);
      std::cerr << "tether-audit: collection report in " << report << "/collection_report.md\n";
    }
    return r.has_blockers() ? 1 : 0;
  });
}

// tether-review: one episode on one page (PNG).
#include <iostream>

#include "common/cli.hpp"
#include "tools/review/review.hpp"

int main(int argc, char** argv) {
  CLI::App app(
      "Draws one episode on one page: camera frames at the contact events above device, target, measured "
      "response, command, sample age, saturation, clutch and authority.",
      "tether-review");
  std::string log, out;
  app.add_option("episode", log, "episode log (epNNNNNN.lcmlog)")->required()->check(CLI::ExistingFile);
  app.add_option("-o,--out", out, "PNG to write (default: beside the log, .review.png)");
  app.set_version_flag("--version", std::string(tether::software_version()));
  return tether::run_main(app, argc, argv, [&] {
    if (out.empty())
      out = log.substr(0, log.size() - (log.size() > 7 && log.substr(log.size() - 7) == ".lcmlog" ? 7 : 0)) + ".review.png";
    const auto r = tether::write_review(log, out);
    std::cout << "tether-review: " << r.png << " (" << r.frames << " camera frames, " << r.panels << " panels, " << r.duration_s
              << " s)\n";
    return 0;
  });
}

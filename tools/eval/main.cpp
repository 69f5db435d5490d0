// tether-eval: a predeclared evaluation of a checkpoint on the held-out seeds, in lockstep.
#include <filesystem>
#include <fstream>
#include <iostream>

#include "common/cli.hpp"
#include "tools/eval/evaluator.hpp"

int main(int argc, char** argv) {
  CLI::App app(
      "Evaluates a policy checkpoint on the dataset's held-out seeds in lockstep: replay of the recorded actions, "
      "shadow prediction beside it, and the policy in closed loop through the authority and servo limits. "
      "Writes eval_plan.json (before the first attempt), report.md, report.json, success_by_placement.png.",
      "tether-eval");
  std::string checkpoint, dataset, out = "eval", plan_path;
  int limit = 0;
  std::string on = "eval";
  bool log = false;
  std::vector<std::string> baselines;
  app.add_option("--checkpoint", checkpoint, "checkpoint folder (tether-train output, or an ONNX checkpoint.json)")->required();
  app.add_option("--dataset", dataset, "the tether-dataset folder the checkpoint was trained on")->check(CLI::ExistingDirectory);
  app.add_option("--plan", plan_path, "an evaluation plan written earlier (instead of making one from --dataset)")
      ->check(CLI::ExistingFile);
  app.add_option("--out", out, "report folder");
  app.add_option("--limit", limit, "first N eval seeds only (smoke runs; a report with fewer seeds says so)");
  app.add_option("--on", on, "plan on the held-out 'eval' seeds (the report), or on 'valid' (closed-loop model selection)")
      ->check(CLI::IsMember({"eval", "valid"}));
  app.add_flag("--log", log, "record every attempt with tether-logger under OUT/episodes (for tether-review)");
  app.add_option("--baselines", baselines, "subset of: replay (includes shadow), closed_loop");
  app.set_version_flag("--version", std::string(tether::software_version()));
  return tether::run_main(app, argc, argv, [&] {
    if (dataset.empty() == plan_path.empty()) throw std::runtime_error("give exactly one of --dataset and --plan");
    tether::EvalPlan plan;
    if (!plan_path.empty()) {
      std::ifstream f(plan_path);
      plan = tether::EvalPlan::from_json(nlohmann::json::parse(f));
    } else {
      plan = tether::make_plan(checkpoint, dataset, limit, on);
    }
    if (!baselines.empty()) {
      plan.baselines = {};
      for (const auto& b : baselines) {
        if (b != "replay" && b != "closed_loop") throw std::runtime_error("unknown baseline '" + b + "' (replay, closed_loop)");
        plan.baselines.push_back(b);
        if (b == "replay") plan.baselines.push_back("shadow");
      }
    }
    std::filesystem::create_directories(out);
    std::ofstream(out + "/eval_plan.json") << plan.to_json().dump(2) << "\n";
    std::cerr << "tether-eval: plan of " << plan.seeds.size() << " seeds in " << out << "/eval_plan.json\n";
    const auto r = tether::run_evaluation(
        plan, [](const std::string& line) { std::cerr << "tether-eval: " << line << "\n"; }, log ? out + "/episodes" : "");
    tether::write_eval_report(r, out);
    int n = 0, s = 0;
    for (const auto& a : r.attempts)
      if (a.mode == "closed_loop") {
        ++n;
        s += a.success;
      }
    std::cout << "tether-eval: closed loop " << s << "/" << n << " on " << (plan.split == "eval" ? "held-out" : "validation")
              << " seeds; report in " << out << "/report.md\n";
    return 0;
  });
}

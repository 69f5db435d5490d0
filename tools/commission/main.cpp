// tether-commission: the acceptance ladder as one command. Each gate runs the project's own tools
// on the robot in use and writes its artifacts into its own folder; the first NO-GO stops the
// ladder; OUT/checkpoint.md and OUT/checkpoint.json are the checkpoint table.
#include <iostream>

#include "common/cli.hpp"
#include "common/robot/robot_description.hpp"
#include "tools/commission/ladder.hpp"

int main(int argc, char** argv) {
  std::string gates_help = "The gates, in order:";
  for (const auto& g : tether::ladder_gates()) gates_help += "\n  " + g.name + ": " + g.title;
  CLI::App app(
      "Runs the commissioning ladder in lockstep for a robot (a shipped arm or a robot folder) and writes the checkpoint "
      "table.\n" +
          gates_help,
      "tether-commission");
  tether::CommonFlags flags;
  tether::add_common_flags(app, flags, false);
  tether::LadderOptions o;
  tether::add_robot_option(app, o.robot, "the robot to commission")->capture_default_str();
  app.add_option("--out", o.out, "the checkpoint folder (a folder per gate, checkpoint.md, checkpoint.json)")
      ->capture_default_str();
  app.add_option("--episodes", o.episodes, "scripted episodes collected for the device/time and dataset gates")
      ->capture_default_str()
      ->check(CLI::Range(2, 1000));
  app.add_option("--seed", o.seed, "first episode seed")->capture_default_str();
  app.add_option("--planner-pairs", o.planner_pairs, "ik_limits: planned motions executed")
      ->capture_default_str()
      ->check(CLI::Range(1, 10000));
  app.add_option("--card", o.card,
                 "dataset: the policy card (default: deploy/policy/pick-place-bc-adam.toml; its robot is replaced)");
  app.add_option("--checkpoint", o.checkpoint, "policy: a checkpoint trained for this robot (without it the gate is not run)");
  app.add_option("--policy-dataset", o.policy_dataset,
                 "policy: the dataset folder the checkpoint was trained on (its held-out seeds)");
  app.add_option("--policy-min-success", o.policy_min_success, "policy: the closed-loop Wilson 95 % lower bound to pass")
      ->capture_default_str()
      ->check(CLI::Range(0.0, 1.0));
  app.add_option("--twin-plant", o.twin_plant,
                 "real_free_space: the real arm's stand-in (a [follower.plant] file); without it the gate is not run");
  app.add_option("--only", o.only, "run only these gates (comma-separated names), in ladder order")->delimiter(',');
  app.add_option("--gate-timeout", o.gate_timeout_s, "[s] per command")->capture_default_str()->check(CLI::Range(10, 86400));
  return tether::run_main(app, argc, argv, [&] {
    const tether::LadderReport r = tether::run_ladder(o, [](const std::string& line) { std::cout << line << std::endl; });
    std::cout << "\n" << r.markdown();
    std::cout << "commission: " << (r.pass() ? "PASS" : "NO-GO") << " (" << o.out << "/checkpoint.md)\n";
    return r.pass() ? 0 : 1;
  });
}

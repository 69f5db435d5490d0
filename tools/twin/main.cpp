// tether-twin: the simulated follower beside a stand-in for the real arm, on the same commands, in
// lockstep (session/twin_rig.hpp): divergence per joint and at the TCP, step responses, the
// stand-in's state latency, the follower contract, and the divergence budget.
#include <fstream>
#include <iostream>

#include "common/cli.hpp"
#include "common/config.hpp"
#include "common/robot/robot_description.hpp"
#include "session/twin_rig.hpp"

int main(int argc, char** argv) {
  CLI::App app(
      "Runs the model's follower beside a stand-in for the real arm (a MuJoCo follower whose plant differs: "
      "[follower.plant] in --plant) on the same commands, in lockstep, and reports how they differ.",
      "tether-twin");
  tether::CommonFlags flags;
  tether::add_common_flags(app, flags, false);
  tether::TwinOptions o;
  tether::TwinBudget b;
  std::string plant_file, json_out;
  tether::add_robot_option(app, o.robot)->capture_default_str();
  app.add_option("--plant", plant_file,
                 "TOML with [follower.plant] (payload_kg, friction_nm, damping_scale, gain_scale, "
                 "joint_offset_rad) and [twin] state_delay_s: the stand-in's differences");
  app.add_option("--state-delay", o.state_delay_s, "[s] the stand-in's extra state latency (overrides the file's)");
  app.add_option("--budget-joint", b.joint_rad, "[rad] settled per-joint bias")->capture_default_str();
  app.add_option("--budget-tcp", b.tcp_m, "[m] settled TCP divergence")->capture_default_str();
  app.add_option("--budget-latency", b.latency_s, "[s] state latency")->capture_default_str();
  app.add_option("--budget-effort", b.effort_nm, "[N m] settled effort difference")->capture_default_str();
  app.add_option("--budget-t90", b.step_t90_s, "[s] TCP step time to 90 %, stand-in minus model")->capture_default_str();
  app.add_option("--json", json_out, "write the report as JSON");
  return tether::run_main(app, argc, argv, [&] {
    if (!plant_file.empty()) {
      tether::Config cfg = tether::Config::load_file(plant_file);
      tether::FollowerConfig fc = tether::FollowerConfig::from(cfg, ".");
      o.plant = fc.plant;
      const double delay = cfg.get_double({"twin.state_delay_s", "s", "the stand-in's extra state latency"}, 0, 0, 1);
      if (app.count("--state-delay") == 0) o.state_delay_s = delay;
      cfg.finish();
    }
    tether::TwinReport r = tether::run_twin(o);
    r.judge(b);
    std::cout << r.table();
    const bool ok = r.contract_ok() && r.within_budget();
    std::cout << "twin: " << (ok ? "PASS" : "FAIL") << " (contract " << (r.contract_ok() ? "kept" : "broken") << ", divergence "
              << (r.within_budget() ? "within" : "over") << " budget)\n";
    if (!json_out.empty()) std::ofstream(json_out) << r.to_json().dump(2) << "\n";
    return ok ? 0 : 1;
  });
}

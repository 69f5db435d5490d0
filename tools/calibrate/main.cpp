// tether-calibrate: the calibration rehearsal -> a calibration record the mapper uses.
#include <cstdlib>
#include <filesystem>
#include <iostream>

#include "common/cli.hpp"
#include "common/robot/robot_description.hpp"
#include "common/runtime.hpp"
#include "tools/calibrate/calibrate_node.hpp"
#include "session/lockstep_session.hpp"

int main(int argc, char** argv) {
  CLI::App app(
      "Calibration rehearsal: prompts a device through separated translations and rotations, fits the device->base "
      "transform (Umeyama), names convention mistakes, compares repeats, writes the record and publishes it on "
      "TETHER_CALIBRATION, then runs the dynamic step test. Live on TETHER_DEVICE, from a recorded log (--log), or the "
      "whole rig in lockstep with the simulated rehearsal operator (--lockstep).",
      "tether-calibrate");
  tether::CommonFlags flags;
  tether::add_common_flags(app, flags);
  std::string out = "calibration.json", report, log, robot = "arm7", serial, profile;
  std::vector<std::string> repeats;
  int64_t epoch = 0;
  bool lockstep = false, no_step_test = false, verify = false;
  std::string restart_command;
  double timeout_s = 600;
  app.add_option("--out", out, "the calibration record to write (JSON)");
  app.add_option("--report", report, "folder for report.json, report.txt and the step-test log");
  app.add_option("--log", log, "rehearse from a recorded LCM log's TETHER_DEVICE instead of live");
  app.add_flag("--lockstep", lockstep, "run the rig in lockstep: the config's device_sim.source must be \"rehearsal\"");
  tether::add_robot_option(app, robot, "--lockstep: the robot");
  app.add_option("--timeout", timeout_s, "--lockstep: give up after this many simulated seconds");
  app.add_option("--epoch", epoch, "the record's epoch (default: one more than any heard or in --out)")
      ->check(CLI::Range(int64_t{1}, int64_t{1} << 40));
  app.add_option("--repeats", repeats, "runs: initial, recenter, restart (default: all three)")
      ->delimiter(',')
      ->check(CLI::IsMember({"initial", "recenter", "restart"}));
  app.add_option("--serial", serial, "device serial for the record (default: the device id)");
  app.add_option("--profile", profile, "operator profile for the record");
  app.add_flag("--no-step-test", no_step_test, "stop after writing the record");
  app.add_flag("--verify", verify, "no rehearsal: the step test against the record in use (heard on TETHER_CALIBRATION)");
  app.add_option("--restart-command", restart_command,
                 "live: run this (in the background) when the rehearsal needs the device process restarted, e.g. "
                 "\"tether-supervisor ctl deploy/calibrate-live.toml restart device-sim\"");
  app.get_option("--log")->excludes("--lockstep");
  return tether::run_main(app, argc, argv, [&] {
    tether::Config cfg = tether::load_config_or_defaults(flags.config_path);
    const std::string base = flags.config_path.empty() ? "." : std::filesystem::path(flags.config_path).parent_path().string();
    tether::CalibrateOptions o = tether::CalibrateOptions::from(cfg);
    o.record_path = out;
    o.report_dir = report;
    if (epoch > 0) o.epoch = epoch;
    if (!repeats.empty()) o.rehearsal.repeats = repeats;
    if (!serial.empty()) o.device_serial = serial;
    if (!profile.empty()) o.operator_profile = profile;
    if (no_step_test || !log.empty()) o.step_test = false;
    o.verify_only = verify;
    if (verify && no_step_test) throw tether::ConfigError("--verify is the step test: it cannot go with --no-step-test");
    o.created_utc = tether::wall_clock_iso8601();
    if (!log.empty()) {
      tether::accept_other_service_sections(cfg, {"calibration"});
      cfg.finish();
      tether::CalibrateNode node(std::move(o));
      return node.run_from_log(log);
    }
    if (!lockstep) {
      tether::accept_other_service_sections(cfg, {"calibration"});
      cfg.finish();
      tether::CalibrateNode node(std::move(o));
      if (!restart_command.empty())
        node.on_restart_needed([restart_command] {
          std::cout << "tether-calibrate: " << restart_command << std::endl;
          if (std::system((restart_command + " &").c_str()) != 0)
            std::cerr << "tether-calibrate: the restart command failed to start\n";
        });
      tether::RealtimeOptions rt;
      if (!flags.lcm_url.empty()) rt.lcm_url = flags.lcm_url;
      return tether::run_realtime(node, rt);
    }
    // Lockstep: the simulated rig (device-sim as the rehearsal operator, mapper, authority, servo,
    // follower) plus this node; the device process restart is the session's.
    tether::SessionOptions so = tether::SessionOptions::from(cfg, base, robot);
    tether::accept_other_service_sections(cfg, {"follower", "follower_sim", "mapper", "calibration", "servo", "authority",
                                                "device_sim", "operator", "session", "logger"});
    cfg.finish();
    if (so.device.source != "rehearsal")
      throw tether::ConfigError("--lockstep needs device_sim.source = \"rehearsal\" in the config");
    tether::CalibrateNode node(std::move(o));
    tether::LockstepSession session(so, {&node});
    auto& ls = session.lockstep();
    const tether::Micros end = ls.now_us() + tether::from_seconds(timeout_s);
    bool restarted = false;
    while (ls.run_for(100'000)) {
      if (!restarted && node.rehearsal().waiting_for() == tether::RehearsalCore::Waiting::kRestart) {
        std::cout << "lockstep: restarting device-sim\n";
        session.restart_service("device-sim");
        restarted = true;
      }
      if (ls.now_us() > end)
        throw std::runtime_error("the rehearsal did not finish within " + std::to_string(timeout_s) + " s simulated");
    }
    const auto* by = ls.stopped_by();
    return by ? by->exit_code() : 1;
  });
}

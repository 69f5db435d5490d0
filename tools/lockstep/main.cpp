// tether-lockstep: the whole loop in one process, faster than real time, deterministic.
#include <filesystem>
#include <fstream>
#include <iostream>
#include <nlohmann/json.hpp>

#include "common/cli.hpp"
#include "common/robot/robot_description.hpp"
#include "common/random.hpp"
#include "session/lockstep_session.hpp"

namespace tether {
// Which scripted failure (if any) the episode with this seed gets: a fixed draw per seed, so a
// collection is the same whatever order or shard its episodes run in.
std::string failure_for_seed(int64_t seed, double rate) {
  uint64_t state = static_cast<uint64_t>(seed) ^ 0xFA11FA11ull;
  const double u = static_cast<double>(splitmix64(state) >> 11) * 0x1.0p-53;
  if (u >= rate) return "none";
  static const char* kinds[] = {"miss_grasp", "drop", "abort"};
  return kinds[splitmix64(state) % 3];
}
}  // namespace tether

int main(int argc, char** argv) {
  CLI::App app(
      "Runs device-sim + scripted operator, mapper, authority, servo and the MuJoCo follower in lockstep "
      "for K episodes and writes DIR/summary.json.",
      "tether-lockstep");
  tether::CommonFlags flags;
  tether::add_common_flags(app, flags, false);
  int64_t seed = 1;
  int episodes = 10;
  std::string out = "lockstep-out", robot = "arm7", failure = "none";
  bool no_log = false;
  double failure_rate = 0;
  int first_episode = 0;
  std::string session_id;
  app.add_option("--seed", seed, "first episode seed (episode k uses seed + k)");
  app.add_option("--episodes", episodes, "episodes to run")->check(CLI::Range(1, 100000));
  app.add_option("--out", out, "output folder (created)");
  tether::add_robot_option(app, robot);
  app.add_option("--failure", failure, "scripted operator failure for every episode")
      ->check(CLI::IsMember({"none", "miss_grasp", "drop", "abort"}));
  app.add_option("--failure-rate", failure_rate,
                 "fraction of episodes (drawn per seed) with a labelled scripted failure: miss_grasp, drop or abort")
      ->check(CLI::Range(0.0, 1.0))
      ->excludes("--failure");
  app.add_option("--first-episode", first_episode, "number of the first episode id (shards of one collection: ep000125 ...)")
      ->check(CLI::Range(0, 999999));
  app.add_option("--session-id", session_id, "session id (the episodes' subfolder; default: session.id or 'lockstep')");
  app.add_flag("--no-log", no_log, "do not record the episodes (summary.json only)");
  double dart_sigma = -1;
  app.add_option("--dart-sigma", dart_sigma,
                 "[m] DART: perturb the executed target by a smooth random offset of this std; the recorded target "
                 "stays the operator's clean one (default: session.dart_sigma_m, 0 = off)")
      ->check(CLI::Range(0.0, 0.05));
  bool unsealed = false;
  app.add_flag("--unsealed-bus", unsealed,
               "measurement only: run the loop without sealing (to count what sealing costs, e.g. under callgrind)")
      ->group("Measurement");
  return tether::run_main(app, argc, argv, [&] {
    tether::Config cfg = tether::load_config_or_defaults(flags.config_path);
    const std::string base = flags.config_path.empty() ? "." : std::filesystem::path(flags.config_path).parent_path().string();
    tether::SessionOptions o = tether::SessionOptions::from(cfg, base, robot);
    tether::accept_other_service_sections(
        cfg, {"follower", "follower_sim", "mapper", "servo", "authority", "device_sim", "operator", "session", "logger"});
    cfg.finish();
    o.first_episode_index = first_episode;
    o.sealed_bus = !unsealed;
    if (dart_sigma >= 0) o.dart.sigma_m = dart_sigma;
    if (!session_id.empty()) o.session_id = session_id;
    std::filesystem::create_directories(out);
    if (!no_log) o.log_dir = out + "/episodes";
    tether::LockstepSession session(o);
    nlohmann::json summary;
    summary["robot"] = robot;
    summary["software_version"] = tether::software_version();
    summary["dart"] = {
        {"sigma_m", o.dart.sigma_m}, {"tau_s", o.dart.tau_s}, {"smooth_s", o.dart.smooth_s}, {"fade_in_s", o.dart.fade_in_s}};
    int successes = 0;
    for (int k = 0; k < episodes; ++k) {
      const auto r = session.run_episode(seed + k, failure_rate > 0 ? tether::failure_for_seed(seed + k, failure_rate) : failure);
      successes += r.outcome == "success";
      std::cerr << "lockstep: " << r.episode_id << " seed " << r.seed << ": " << r.outcome << " in " << r.duration_s << " s sim ("
                << r.transitions.size() << " transitions, " << r.recenters << " recenters, max clutch-edge jump "
                << r.max_target_jump_at_clutch_m << " m)\n";
      summary["episodes"].push_back({{"episode_id", r.episode_id},
                                     {"seed", r.seed},
                                     {"failure_requested", r.failure_requested},
                                     {"outcome", r.outcome == "success" ? "success" : "failure"},
                                     {"failure_reason", r.outcome == "success" ? "" : r.outcome},
                                     {"failure_onset_utime", r.failure_onset_us},
                                     {"success_predicate", r.success_predicate},
                                     {"duration_s", r.duration_s},
                                     {"authority_transitions", r.transitions},
                                     {"max_target_jump_at_clutch_edges_m", r.max_target_jump_at_clutch_m},
                                     {"clutch_edges", r.clutch_edges},
                                     {"recenters", r.recenters},
                                     {"commands", r.commands},
                                     {"motion_commands_while_revoked", r.motion_commands_while_revoked},
                                     {"dart_rms_m", r.dart_rms_m},
                                     {"dart_max_m", r.dart_max_m}});
    }
    summary["successes"] = successes;
    summary["episodes_dir"] = session.log_session_dir();
    summary["episodes_run"] = episodes;
    std::ofstream(out + "/summary.json") << summary.dump(2) << "\n";
    std::cout << "lockstep: " << successes << "/" << episodes << " episodes succeeded; summary in " << out << "/summary.json"
              << (no_log ? "" : ", episodes in " + session.log_session_dir()) << "\n";
    return 0;
  });
}

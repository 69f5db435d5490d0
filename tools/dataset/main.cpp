// tether-dataset: recorded episodes -> splits, normalization and a robomimic-compatible HDF5.
#include <cstdio>
#include <iostream>

#include "common/cli.hpp"
#include "tools/dataset/dataset.hpp"

int main(int argc, char** argv) {
  CLI::App app(
      "Builds training data from episode logs: frames at the card's control rate, splits by episode and "
      "placement condition (eval held out of the HDF5), normalization, robomimic-compatible HDF5.",
      "tether-dataset");
  std::string episodes, out = "dataset", card_path;
  tether::AuditRules rules;
  std::string dump, dump_checkpoint;
  app.add_option("episodes", episodes, "episodes folder (tether-logger output)")->check(CLI::ExistingDirectory);
  app.add_option("--card", card_path, "experiment card (TOML)")->required()->check(CLI::ExistingFile);
  app.add_option("--dump", dump, "print one episode's frames as CSV (t, engaged, TCP, cube relative, gripper, action) and exit")
      ->check(CLI::ExistingFile);
  app.add_option("--out", out, "output folder: dataset.hdf5, split.json, normalization.json, dataset.json");
  app.add_option("--predict", dump_checkpoint, "with --dump: add the columns this checkpoint predicts for each frame");
  app.add_option("--min-command-rate-fraction", rules.min_command_rate_fraction, "audit acceptance rule (default 0.84)");
  app.set_version_flag("--version", std::string(tether::software_version()));
  return tether::run_main(app, argc, argv, [&] {
    const tether::ExperimentCard card = tether::ExperimentCard::load(card_path);
    if (!dump.empty()) {
      const auto ep = tether::read_episode(dump, card.control_rate_hz);
      std::unique_ptr<tether::PolicyModel> model;
      tether::ExperimentCard model_card = card;
      if (!dump_checkpoint.empty()) {
        model = tether::PolicyModel::load(dump_checkpoint);
        model_card = model->info().card;
      }
      std::printf(
          "t_s,engaged,phase,tcp_x,tcp_y,tcp_z,cube_dx,cube_dy,cube_dz,cube_yaw_rel,gripper,a_dx,a_dy,a_dz,a_rz,a_gripper%s\n",
          model ? ",p_dx,p_dy,p_dz,p_rz,p_gripper" : "");
      for (size_t k = 0; k < ep.frames.size(); ++k) {
        const auto& f = ep.frames[k];
        const Eigen::Vector3d p = f.obs.tcp.translation(), c = f.obs.cube.translation() - p;
        std::printf("%.2f,%d,%d,%.4f,%.4f,%.4f,%.4f,%.4f,%.4f,%.3f,%.3f,%.4f,%.4f,%.4f,%.3f,%.2f", f.t_s, f.engaged ? 1 : 0,
                    f.task_phase, p.x(), p.y(), p.z(), c.x(), c.y(), c.z(), tether::cube_yaw_relative(f.obs.cube, f.obs.tcp),
                    f.obs.gripper_opening, f.action.dpos.x(), f.action.dpos.y(), f.action.dpos.z(), f.action.drot.z(),
                    f.action.gripper);
        if (model) {
          const tether::Action a = model->act(tether::frame_input(ep, k, model_card));
          std::printf(",%.4f,%.4f,%.4f,%.3f,%.2f", a.dpos.x(), a.dpos.y(), a.dpos.z(), a.drot.z(), a.gripper);
        }
        std::printf("\n");
      }
      return 0;
    }
    if (episodes.empty()) throw std::runtime_error("give the episodes folder (or --dump FILE)");
    int n = 0;
    const auto b = tether::build_dataset(episodes, out, card, rules, [&](const std::string& line) {
      std::cerr << "tether-dataset: [" << ++n << "] " << line << "\n";
    });
    std::cout << "tether-dataset: " << b.entries.size() << " episodes ->";
    for (const auto& [s, ids] : b.splits) std::cout << " " << s << " " << ids.size();
    std::cout << "; " << b.train_samples << " train / " << b.valid_samples << " valid engaged frames at " << card.control_rate_hz
              << " Hz\ntether-dataset: " << b.hdf5_path << " (data hash " << b.data_hash << "), " << b.split_path << "\n";
    return 0;
  });
}

// tether-train: behavior cloning on tether-dataset's HDF5 -> a checkpoint folder.
#include <cstdio>
#include <iostream>

#include "common/cli.hpp"
#include "tools/train/train.hpp"

int main(int argc, char** argv) {
  CLI::App app(
      "Trains the experiment card's behavior-cloning MLP (OpenCV ml::ANN_MLP) on a tether-dataset folder; "
      "validation picks the checkpoint. Writes checkpoint.json, model.yml.gz, card.toml, loss.png.",
      "tether-train");
  tether::TrainOptions o;
  app.add_option("dataset", o.dataset_dir, "tether-dataset output folder")->required()->check(CLI::ExistingDirectory);
  app.add_option("--card", o.card_path, "experiment card (TOML)")->required()->check(CLI::ExistingFile);
  app.add_option("--out", o.out_dir, "checkpoint folder")->required();
  app.set_version_flag("--version", std::string(tether::software_version()));
  return tether::run_main(app, argc, argv, [&] {
    o.card = tether::ExperimentCard::load(o.card_path);
    const auto r = tether::train_policy(o, [&](const tether::EpochStats& s, bool best) {
      const std::string member =
          o.card.members > 1 ? "member " + std::to_string(s.member + 1) + "/" + std::to_string(o.card.members) + "  " : "";
      std::fprintf(stderr, "tether-train: %sepoch %3d/%d  train %.5f  valid %.5f%s  (%.1f s)\n", member.c_str(), s.epoch,
                   o.card.epochs, s.train_mse, s.valid_mse, best ? "  best" : "", s.seconds);
    });
    if (o.card.members > 1)
      std::printf("tether-train: %lld train / %lld valid frames; %d members, their mean's validation MSE %.5f; %s\n",
                  static_cast<long long>(r.train_rows), static_cast<long long>(r.valid_rows), o.card.members, r.best_valid_mse,
                  r.checkpoint_json.c_str());
    else
      std::printf("tether-train: %lld train / %lld valid frames; best validation MSE %.5f at epoch %d; %s\n",
                  static_cast<long long>(r.train_rows), static_cast<long long>(r.valid_rows), r.best_valid_mse, r.best_epoch,
                  r.checkpoint_json.c_str());
    for (const auto& c : r.last_checkpoint_jsons) std::printf("tether-train: kept %s\n", c.c_str());
    return 0;
  });
}

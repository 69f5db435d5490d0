#include "tools/train/train.hpp"

#include <opencv2/ml.hpp>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <mutex>
#include <numeric>
#include <random>
#include <stdexcept>
#include <thread>

#include "common/version.hpp"
#include "common/random.hpp"
#include "services/policy/policy_model.hpp"
#include "tools/dataset/dataset.hpp"
#include "tools/plot/plot.hpp"
#include "tools/train/torch_mlp.hpp"

namespace fs = std::filesystem;

namespace tether {

namespace {

cv::Mat to_mat(const std::vector<std::vector<double>>& rows, const std::vector<size_t>& order, const Normalization* norm) {
  if (order.empty()) return {};
  cv::Mat m(static_cast<int>(order.size()), static_cast<int>(rows[order[0]].size()), CV_32F);
  for (size_t r = 0; r < order.size(); ++r) {
    const auto x = norm ? norm->normalize_input(rows[order[r]]) : rows[order[r]];
    for (size_t c = 0; c < x.size(); ++c) m.at<float>(static_cast<int>(r), static_cast<int>(c)) = static_cast<float>(x[c]);
  }
  return m;
}

double mse(const cv::Ptr<cv::ml::ANN_MLP>& mlp, const cv::Mat& x, const cv::Mat& y) {
  if (x.empty()) return 0;
  cv::Mat out;
  mlp->predict(x, out);
  cv::Mat d = cv::min(cv::max(out, -1.0), 1.0) - y;  // the policy clamps, so the loss does too
  return cv::sum(d.mul(d))[0] / static_cast<double>(d.total());
}

// OpenCV's ml::ANN_MLP (backprop or rprop), the first learner: kept to compare against.
using Progress = std::function<void(const EpochStats&, bool best)>;

void train_ann_mlp(const TrainOptions& o, const TrainingSet& train, const TrainingSet& valid, const Normalization& norm,
                   int input_dim, const Progress& progress, TrainResult& r) {
  const ExperimentCard& card = o.card;
  std::vector<size_t> order(train.inputs.size());
  std::iota(order.begin(), order.end(), 0);
  uint64_t rng = card.train_seed;
  for (size_t i = order.size(); i > 1; --i) std::swap(order[i - 1], order[splitmix64(rng) % i]);
  const cv::Mat x_train = to_mat(train.inputs, order, &norm), y_train = to_mat(train.actions, order, nullptr);
  std::vector<size_t> sub(order.begin(), order.begin() + std::min<size_t>(order.size(), o.max_train_rows_for_loss));
  const cv::Mat x_sub = to_mat(train.inputs, sub, &norm), y_sub = to_mat(train.actions, sub, nullptr);
  std::vector<size_t> vorder(valid.inputs.size());
  std::iota(vorder.begin(), vorder.end(), 0);
  const cv::Mat x_valid = to_mat(valid.inputs, vorder, &norm), y_valid = to_mat(valid.actions, vorder, nullptr);

  cv::theRNG().state = card.train_seed + 1;
  auto mlp = cv::ml::ANN_MLP::create();
  std::vector<int> layers = {input_dim};
  layers.insert(layers.end(), card.hidden.begin(), card.hidden.end());
  layers.push_back(kActionWidth);
  mlp->setLayerSizes(layers);
  mlp->setActivationFunction(cv::ml::ANN_MLP::SIGMOID_SYM, 0, 0);
  if (card.train_method == "rprop")
    mlp->setTrainMethod(cv::ml::ANN_MLP::RPROP);  // OpenCV's defaults: dw0 0.1, dw+ 1.2, dw- 0.5
  else
    mlp->setTrainMethod(cv::ml::ANN_MLP::BACKPROP, card.learning_rate, card.momentum);
  mlp->setTermCriteria(cv::TermCriteria(cv::TermCriteria::MAX_ITER, card.batch_epochs, 0));
  const auto data = cv::ml::TrainData::create(x_train, cv::ml::ROW_SAMPLE, y_train);

  const std::string model_file = "model.yml.gz";
  r.train_rows = x_train.rows;
  r.valid_rows = x_valid.rows;
  r.best_valid_mse = std::numeric_limits<double>::infinity();
  for (int epoch = card.batch_epochs; epoch <= card.epochs; epoch += card.batch_epochs) {
    const auto t0 = std::chrono::steady_clock::now();
    int flags = cv::ml::ANN_MLP::NO_INPUT_SCALE | cv::ml::ANN_MLP::NO_OUTPUT_SCALE;
    if (epoch > card.batch_epochs) flags |= cv::ml::ANN_MLP::UPDATE_WEIGHTS;
    if (card.train_method == "backprop")
      mlp->setBackpropWeightScale(card.learning_rate * std::pow(card.learning_rate_decay, epoch - card.batch_epochs));
    if (!mlp->train(data, flags)) throw std::runtime_error("ANN_MLP training failed at epoch " + std::to_string(epoch));
    EpochStats s{epoch, mse(mlp, x_sub, y_sub), mse(mlp, x_valid, y_valid),
                 std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count()};
    const bool best = s.valid_mse < r.best_valid_mse;
    if (best) {
      r.best_valid_mse = s.valid_mse;
      r.best_epoch = epoch;
      mlp->save((fs::path(o.out_dir) / model_file).string());
    }
    r.history.push_back(s);
    if (progress) progress(s, best);
  }
}

Rows to_rows(const std::vector<std::vector<double>>& rows, const Normalization* norm) {
  Rows out;
  out.width = rows.empty() ? 0 : static_cast<int>(rows.front().size());
  out.values.reserve(rows.size() * static_cast<size_t>(out.width));
  for (const auto& row : rows)
    for (double v : norm ? norm->normalize_input(row) : row) out.values.push_back(static_cast<float>(v));
  return out;
}

// LibTorch: minibatch AdamW on the same normalized rows; the exported weights are the checkpoint.
fs::path last_checkpoint_dir(const std::string& out_dir, int epoch) {
  char name[32];
  std::snprintf(name, sizeof name, "epoch-%03d", epoch);
  return fs::path(out_dir) / "last" / name;
}

std::string member_file(int m) {
  return m == 0 ? "mlp.bin" : "mlp-member-" + std::to_string(m) + ".bin";
}

// The deep ensemble's validation MSE: the members' mean output against the labels.
double ensemble_mse(const std::vector<const MlpWeights*>& members, const Rows& x, const Rows& y) {
  if (x.rows() == 0) return 0;
  double sum = 0;
  for (size_t r = 0; r < x.rows(); ++r) {
    const Eigen::Map<const Eigen::VectorXf> in(x.values.data() + r * static_cast<size_t>(x.width), x.width);
    Eigen::VectorXf out = Eigen::VectorXf::Zero(y.width);
    for (const MlpWeights* w : members) out += w->forward(in);
    out /= static_cast<float>(members.size());
    const Eigen::Map<const Eigen::VectorXf> label(y.values.data() + r * static_cast<size_t>(y.width), y.width);
    sum += (out - label).squaredNorm();
  }
  return sum / static_cast<double>(x.rows() * static_cast<size_t>(y.width));
}

void train_adam(const TrainOptions& o, const TrainingSet& train, const TrainingSet& valid, const Normalization& norm,
                const Progress& progress, TrainResult& r) {
  const ExperimentCard& card = o.card;
  TorchMlpSpec spec;
  spec.hidden = card.hidden;
  spec.activation = mlp_activation_from_name(card.activation);
  spec.learning_rate = card.learning_rate;
  spec.lr_schedule = card.lr_schedule;
  spec.final_lr_fraction = card.final_lr_fraction;
  spec.weight_decay = card.weight_decay;
  spec.dropout = card.dropout;
  spec.batch_size = card.batch_size;
  spec.epochs = card.epochs;
  spec.epochs_per_validation = card.batch_epochs;
  spec.seed = card.train_seed;
  spec.max_rows_for_train_loss = o.max_train_rows_for_loss;
  spec.keep_last = card.keep_last_checkpoints;
  const Rows x = to_rows(train.inputs, &norm), y = to_rows(train.actions, nullptr);
  const Rows xv = to_rows(valid.inputs, &norm), yv = to_rows(valid.actions, nullptr);
  r.train_rows = static_cast<int64_t>(x.rows());
  r.valid_rows = static_cast<int64_t>(xv.rows());

  // model.members networks, member m from seed train.seed + m, each selected by its own
  // validation MSE. Each trains single-threaded, so they run side by side (one per core) and the
  // result does not depend on how many ran at once; dropout draws from torch's one global
  // generator, so with dropout they run one after another.
  const int members = card.members;
  std::vector<TorchMlpResult> results(static_cast<size_t>(members));
  std::vector<std::vector<EpochStats>> histories(static_cast<size_t>(members));
  std::mutex mutex;
  std::atomic<int> next{0};
  std::exception_ptr failure;
  auto worker = [&] {
    for (int m; (m = next++) < members;) {
      try {
        TorchMlpSpec s = spec;
        s.seed = card.train_seed + static_cast<uint64_t>(m);
        results[static_cast<size_t>(m)] = train_torch_mlp(x, y, xv, yv, s, [&](const TorchEpoch& e, bool best) {
          std::lock_guard<std::mutex> lock(mutex);
          histories[static_cast<size_t>(m)].push_back({e.epoch, e.train_mse, e.valid_mse, e.seconds, m});
          if (progress) progress(histories[static_cast<size_t>(m)].back(), best);
        });
      } catch (...) {
        std::lock_guard<std::mutex> lock(mutex);
        if (!failure) failure = std::current_exception();
        next = members;
      }
    }
  };
  const int workers = card.dropout > 0 ? 1 : std::clamp(static_cast<int>(std::thread::hardware_concurrency()), 1, members);
  std::vector<std::thread> threads;
  for (int i = 1; i < workers; ++i) threads.emplace_back(worker);
  worker();
  for (auto& t : threads) t.join();
  if (failure) std::rethrow_exception(failure);

  // The history is the members' mean per validated epoch (the loss plot); each member's own is in
  // the checkpoint.
  r.history = histories.front();
  for (size_t i = 0; i < r.history.size(); ++i) {
    for (int m = 1; m < members; ++m) {
      const EpochStats& e = histories[static_cast<size_t>(m)][i];
      r.history[i].train_mse += e.train_mse;
      r.history[i].valid_mse += e.valid_mse;
      r.history[i].seconds += e.seconds;
    }
    r.history[i].train_mse /= members;
    r.history[i].valid_mse /= members;
    r.history[i].member = -1;
  }
  std::vector<const MlpWeights*> best;
  for (int m = 0; m < members; ++m) {
    const TorchMlpResult& t = results[static_cast<size_t>(m)];
    t.best.save((fs::path(o.out_dir) / member_file(m)).string());
    best.push_back(&t.best);
    nlohmann::json history = nlohmann::json::array();
    for (const auto& h : histories[static_cast<size_t>(m)])
      history.push_back({{"epoch", h.epoch}, {"train_mse", h.train_mse}, {"valid_mse", h.valid_mse}});
    r.members.push_back({{"member", m},
                         {"seed", card.train_seed + static_cast<uint64_t>(m)},
                         {"file", member_file(m)},
                         {"best_epoch", t.best_epoch},
                         {"best_valid_mse", t.best_valid_mse},
                         {"history", history}});
  }
  results.front().last.save((fs::path(o.out_dir) / "mlp_last_epoch.bin").string());
  r.best_epoch = results.front().best_epoch;
  r.best_valid_mse = members == 1 ? results.front().best_valid_mse : ensemble_mse(best, xv, yv);
  for (size_t i = 0; i < results.front().tail.size(); ++i) {
    const int epoch = results.front().tail[i].first;
    const fs::path d = last_checkpoint_dir(o.out_dir, epoch);
    fs::create_directories(d);
    for (int m = 0; m < members; ++m) results[static_cast<size_t>(m)].tail[i].second.save((d / member_file(m)).string());
    r.last_epochs.push_back(epoch);
  }
}

}  // namespace

TrainResult train_policy(const TrainOptions& o, const std::function<void(const EpochStats&, bool)>& progress) {
  const ExperimentCard& card = o.card;
  const fs::path dir(o.dataset_dir);
  std::ifstream mf(dir / "dataset.json");
  if (!mf) throw std::runtime_error((dir / "dataset.json").string() + ": no dataset manifest (run tether-dataset first)");
  const auto manifest = nlohmann::json::parse(mf);
  const int num_joints = manifest.at("num_joints");
  const std::string hdf5 = (dir / "dataset.hdf5").string();
  const std::string data_hash = file_hash(hdf5);
  if (data_hash != manifest.at("data_hash").get<std::string>())
    throw std::runtime_error(hdf5 + ": its hash " + data_hash + " is not the manifest's: the dataset changed after it was built");
  std::ifstream nf(dir / "normalization.json");
  if (!nf) throw std::runtime_error((dir / "normalization.json").string() + ": missing");
  const Normalization norm = Normalization::from_json(nlohmann::json::parse(nf));

  auto sets = read_training_sets(hdf5, card, num_joints);
  const TrainingSet& train = sets.at("train");
  const TrainingSet& valid = sets.at("valid");
  if (train.inputs.empty() || valid.inputs.empty())
    throw std::runtime_error(hdf5 + ": the train or valid mask has no engaged frames");
  const int input_dim = static_cast<int>(train.inputs.front().size());
  if (input_dim != static_cast<int>(norm.input_mean.size()))
    throw std::runtime_error("the card's inputs (" + std::to_string(input_dim) +
                             " values) do not match the dataset's normalization (" + std::to_string(norm.input_mean.size()) +
                             "): rebuild the dataset with this card");

  fs::create_directories(o.out_dir);
  fs::remove_all(fs::path(o.out_dir) / "last");  // kept epochs of an earlier run in this folder
  TrainResult r;
  std::string model_file, library, backend;
  if (card.members > 1 && card.train_method != "adam")
    throw std::runtime_error(o.card.source + ": model.members = " + std::to_string(card.members) +
                             " needs train.method = \"adam\" (a deep ensemble of LibTorch MLPs)");
  if (card.chunk_steps > 1 && card.train_method != "adam")
    throw std::runtime_error(o.card.source + ": model.chunk_steps = " + std::to_string(card.chunk_steps) +
                             " needs train.method = \"adam\" (the ANN_MLP learner predicts one action)");
  if (card.train_method == "adam") {
    train_adam(o, train, valid, norm, progress, r);
    backend = "mlp";
    model_file = "mlp.bin";
    library = torch_library_description() + "; minibatch AdamW, " + card.activation + " MLP" +
              (card.members > 1 ? " x " + std::to_string(card.members) + " members" : "");
  } else {
    train_ann_mlp(o, train, valid, norm, input_dim, progress, r);
    backend = "opencv_ann_mlp";
    model_file = "model.yml.gz";
    library = std::string("OpenCV ") + CV_VERSION + " ml::ANN_MLP (" + card.train_method + ", SIGMOID_SYM)";
  }

  CheckpointInfo info;
  info.backend = backend;
  info.model_file = model_file;
  for (int m = 1; m < card.members; ++m) info.member_files.push_back(member_file(m));
  info.card = card;
  info.input_fields = card.observations;
  info.input_horizon = card.input_horizon;
  info.num_joints = num_joints;
  info.input_dim = input_dim;
  info.norm = norm;
  nlohmann::json history = nlohmann::json::array();
  for (const auto& h : r.history)
    history.push_back({{"epoch", h.epoch}, {"train_mse", h.train_mse}, {"valid_mse", h.valid_mse}, {"seconds", h.seconds}});
  std::string card_hash;
  if (!o.card_path.empty()) {
    fs::copy_file(o.card_path, fs::path(o.out_dir) / "card.toml", fs::copy_options::overwrite_existing);
    card_hash = file_hash(o.card_path);
  }
  info.extra = {{"chosen_by", card.members > 1 ? "each member's lowest validation MSE" : "lowest validation MSE"},
                {"best_epoch", r.best_epoch},
                {"best_valid_mse", r.best_valid_mse},
                {"train_rows", r.train_rows},
                {"valid_rows", r.valid_rows},
                {"history", history},
                {"data_hash", data_hash},
                {"dataset", fs::absolute(dir).string()},
                {"split_hash", file_hash((dir / "split.json").string())},
                {"card_hash", card_hash},
                {"model_hash", model_hash(info, o.out_dir)},
                {"code_version", software_version()},
                {"library", library}};
  if (!r.members.empty() && card.members > 1) {
    info.extra["members"] = r.members;
    info.extra["best_valid_mse_is"] = "the members' mean output";
  }
  r.checkpoint_json = (fs::path(o.out_dir) / "checkpoint.json").string();
  write_checkpoint_info(info, r.checkpoint_json);
  // Each kept epoch is a whole checkpoint (the same card, data and hashes; its own model), so
  // tether-eval runs it unchanged.
  for (int epoch : r.last_epochs) {
    const fs::path d = last_checkpoint_dir(o.out_dir, epoch);
    CheckpointInfo tail = info;
    tail.extra["chosen_by"] = "epoch " + std::to_string(epoch) + ": one of the last " + std::to_string(r.last_epochs.size()) +
                              " validated epochs (train.keep_last_checkpoints)";
    tail.extra["epoch"] = epoch;
    tail.extra["model_hash"] = model_hash(info, d.string());
    if (!o.card_path.empty()) fs::copy_file(o.card_path, d / "card.toml", fs::copy_options::overwrite_existing);
    r.last_checkpoint_jsons.push_back((d / "checkpoint.json").string());
    write_checkpoint_info(tail, r.last_checkpoint_jsons.back());
  }

  plot::Series tr{"train MSE", {}, {}}, va{"validation MSE", {}, {}};
  for (const auto& h : r.history) {
    tr.x.push_back(h.epoch);
    tr.y.push_back(h.train_mse);
    va.x.push_back(h.epoch);
    va.y.push_back(h.valid_mse);
  }
  plot::timeline_png((fs::path(o.out_dir) / "loss.png").string(), "behavior cloning loss (normalized actions)", "epoch", "MSE",
                     {tr, va});
  return r;
}

}  // namespace tether

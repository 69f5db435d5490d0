#include "tools/dataset/dataset.hpp"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <set>
#include <stdexcept>

#include "common/version.hpp"
#include "common/random.hpp"
#include "tools/dataset/hdf5_io.hpp"

namespace fs = std::filesystem;

namespace tether {

namespace {

// A stable order per seed, independent of file order: SplitMix64 of (split seed, episode seed).
uint64_t order_key(uint64_t split_seed, int64_t seed) {
  uint64_t state = split_seed * 0x9E3779B97F4A7C15ull + static_cast<uint64_t>(seed);
  return splitmix64(state);
}

bool is_demonstration(const EpisodeEntry& e, const ExperimentCard& card) {
  return card.train_on == "all" || e.outcome == "success";
}

std::string demo_name(size_t k) {
  return "demo_" + std::to_string(k);
}

}  // namespace

void assign_splits(std::vector<EpisodeEntry>& entries, const ExperimentCard& card) {
  std::map<std::string, std::vector<EpisodeEntry*>> by_condition;
  for (auto& e : entries) {
    if (!e.excluded_reason.empty()) {
      e.split = "excluded";
      continue;
    }
    by_condition[e.condition].push_back(&e);
  }
  if (by_condition.empty()) return;
  const size_t conditions = by_condition.size();
  const size_t eval_per_condition = (static_cast<size_t>(card.eval_episodes) + conditions - 1) / conditions;
  for (auto& [condition, list] : by_condition) {
    std::sort(list.begin(), list.end(), [&](const EpisodeEntry* a, const EpisodeEntry* b) {
      const uint64_t ka = order_key(card.split_seed, a->seed), kb = order_key(card.split_seed, b->seed);
      return ka != kb ? ka < kb : a->id < b->id;
    });
    size_t k = 0;
    for (; k < list.size() && k < eval_per_condition; ++k) list[k]->split = "eval";
    std::vector<EpisodeEntry*> demos;
    for (; k < list.size(); ++k) {
      if (is_demonstration(*list[k], card))
        demos.push_back(list[k]);
      else
        list[k]->split = "failures";
    }
    const size_t n_valid =
        demos.empty() ? 0 : std::max<size_t>(1, static_cast<size_t>(std::lround(card.valid_fraction * demos.size())));
    for (size_t i = 0; i < demos.size(); ++i) demos[i]->split = i < n_valid && demos.size() > 1 ? "valid" : "train";
  }
}

size_t gripper_ahead_frames(const ExperimentCard& card) {
  return static_cast<size_t>(std::lround(card.gripper_lookahead_s * card.control_rate_hz));
}

std::vector<double> frame_input(const RecordedEpisode& ep, size_t k, const ExperimentCard& card) {
  std::vector<const Observation*> newest_first;
  for (int h = 0; h < card.input_horizon; ++h) newest_first.push_back(&ep.frames[k >= static_cast<size_t>(h) ? k - h : 0].obs);
  return stacked_input(newest_first, card.observations, card.input_horizon);
}

Normalization compute_normalization(const std::vector<const RecordedEpisode*>& episodes, const ExperimentCard& card,
                                    const std::string& action) {
  std::vector<std::vector<double>> inputs;
  std::vector<std::vector<double>> actions(kActionWidth);
  for (const auto* ep : episodes)
    for (size_t k = 0; k < ep->frames.size(); ++k) {
      if (!trains_on(ep->frames[k], action)) continue;
      inputs.push_back(frame_input(*ep, k, card));
      if (action == "target_ahead") {  // the scale covers every chunk position, the farthest leads most
        for (const Action& c : target_ahead_chunk(*ep, k, card.chunk_steps, gripper_ahead_frames(card))) {
          const auto a = c.to_vector();
          for (int i = 0; i < kActionWidth; ++i) actions[i].push_back(std::abs(a[i]));
        }
        continue;
      }
      const auto a = training_action(ep->frames[k], action).to_vector();
      for (int i = 0; i < kActionWidth; ++i) actions[i].push_back(std::abs(a[i]));
    }
  if (inputs.empty()) throw std::runtime_error("no engaged frames in the training episodes: nothing to normalize");
  Normalization n;
  const size_t dim = inputs.front().size();
  n.input_mean.assign(dim, 0);
  n.input_std.assign(dim, 0);
  for (const auto& x : inputs)
    for (size_t i = 0; i < dim; ++i) n.input_mean[i] += x[i];
  for (auto& m : n.input_mean) m /= static_cast<double>(inputs.size());
  for (const auto& x : inputs)
    for (size_t i = 0; i < dim; ++i) n.input_std[i] += (x[i] - n.input_mean[i]) * (x[i] - n.input_mean[i]);
  for (auto& s : n.input_std) {
    s = std::sqrt(s / static_cast<double>(inputs.size()));
    if (s < 1e-6) s = 1;  // a constant input (e.g. a quaternion component that never moves) stays as it is
  }
  n.action_offset.assign(kActionWidth, 0);
  n.action_scale.assign(kActionWidth, 1);
  for (int i = 0; i < kActionWidth - 1; ++i) {
    auto& v = actions[i];
    const size_t q = std::min(v.size() - 1, static_cast<size_t>(0.995 * static_cast<double>(v.size())));
    std::nth_element(v.begin(), v.begin() + static_cast<long>(q), v.end());
    n.action_scale[i] = std::max(v[q], 1e-4);
  }
  n.action_offset[kActionWidth - 1] = 0.5;  // gripper opening [0, 1] -> [-1, 1]
  n.action_scale[kActionWidth - 1] = 0.5;
  return n;
}

nlohmann::json DatasetBuild::manifest() const {
  nlohmann::json j;
  j["hdf5"] = hdf5_path;
  j["split"] = split_path;
  j["normalization"] = normalization_path;
  j["data_hash"] = data_hash;
  j["train_samples"] = train_samples;
  j["valid_samples"] = valid_samples;
  j["num_joints"] = num_joints;
  j["software_version"] = software_version();
  for (const auto& [s, ids] : splits) j["split_counts"][s] = ids.size();
  for (const auto& e : entries)
    j["episodes"].push_back({{"id", e.id},
                             {"file", e.file},
                             {"seed", e.seed},
                             {"outcome", e.outcome},
                             {"failure_reason", e.failure_reason},
                             {"condition", e.condition},
                             {"split", e.split},
                             {"excluded_reason", e.excluded_reason},
                             {"frames", e.frames},
                             {"engaged_frames", e.engaged_frames}});
  return j;
}

DatasetBuild build_dataset(const std::string& episodes_dir, const std::string& out_dir, const ExperimentCard& card,
                           const AuditRules& rules, const std::function<void(const std::string&)>& progress) {
  const AuditResult audit = audit_folder(episodes_dir, "", rules);
  DatasetBuild b;
  std::map<std::string, RecordedEpisode> recorded;
  for (const auto& a : audit.episodes) {
    EpisodeEntry e;
    e.id = a.id;
    e.file = a.file;
    e.seed = a.seed;
    e.outcome = a.outcome;
    e.failure_reason = a.failure_reason;
    if (!a.blockers.empty())
      e.excluded_reason = "audit blocker: " + a.blockers.front();
    else if (!a.exclusions.empty())
      e.excluded_reason = "audit exclusion: " + a.exclusions.front();
    else if (a.calibration_epochs != std::set<int64_t>{card.calibration_epoch})
      e.excluded_reason = "calibration epoch is not the card's " + std::to_string(card.calibration_epoch);
    if (e.excluded_reason.empty() || e.excluded_reason.rfind("audit blocker", 0) != 0) {
      try {
        RecordedEpisode ep = read_episode(a.file, card.control_rate_hz, card.gripper_lookahead_s, card.step_horizon_s);
        const Eigen::Vector3d p = ep.cube_start.translation();
        e.condition = placement_condition(ep.cube_start, card.placement_split_x_m, card.placement_split_y_m);
        if (e.excluded_reason.empty() && (p.x() < card.start_region_x_m[0] - 1e-3 || p.x() > card.start_region_x_m[1] + 1e-3 ||
                                          p.y() < card.start_region_y_m[0] - 1e-3 || p.y() > card.start_region_y_m[1] + 1e-3))
          e.excluded_reason = "cube started outside the card's start region";
        if (e.excluded_reason.empty() && ep.frames.empty()) e.excluded_reason = "never armed: no frames";
        e.frames = static_cast<int>(ep.frames.size());
        for (const auto& f : ep.frames) e.engaged_frames += f.engaged;
        b.num_joints = ep.num_joints;
        recorded.emplace(e.id, std::move(ep));
      } catch (const std::exception& ex) {
        if (e.excluded_reason.empty()) e.excluded_reason = std::string("unreadable: ") + ex.what();
      }
    }
    if (progress)
      progress(e.id + " seed " + std::to_string(e.seed) + " " + e.outcome + " " + e.condition + " frames " +
               std::to_string(e.frames) + (e.excluded_reason.empty() ? "" : " EXCLUDED (" + e.excluded_reason + ")"));
    b.entries.push_back(std::move(e));
  }
  assign_splits(b.entries, card);
  for (const auto& e : b.entries) b.splits[e.split].push_back(e.id);
  for (const char* s : {"train", "valid", "eval"})
    if (b.splits[s].empty()) throw std::runtime_error(std::string("the '") + s + "' split is empty: collect more episodes");

  std::vector<const RecordedEpisode*> train;
  for (const auto& id : b.splits["train"]) train.push_back(&recorded.at(id));
  b.hdf5_actions = compute_normalization(train, card, "tcp_delta");
  b.step_actions = compute_normalization(train, card, "target_step");
  b.norm = card.action == "target_step"    ? b.step_actions
           : card.action == "target_ahead" ? compute_normalization(train, card, "target_ahead")
                                           : b.hdf5_actions;

  fs::create_directories(out_dir);
  b.hdf5_path = (fs::path(out_dir) / "dataset.hdf5").string();
  b.split_path = (fs::path(out_dir) / "split.json").string();
  b.normalization_path = (fs::path(out_dir) / "normalization.json").string();
  b.manifest_path = (fs::path(out_dir) / "dataset.json").string();
  {
    nlohmann::json split = nlohmann::json::object();
    for (const auto& [s, ids] : b.splits) split[s] = ids;
    std::ofstream(b.split_path) << split.dump(2) << "\n";
    nlohmann::json nj = b.norm.to_json();
    nj["action"] = card.action;
    nj["hdf5_actions"] = {
        {"action", "tcp_delta"}, {"action_offset", b.hdf5_actions.action_offset}, {"action_scale", b.hdf5_actions.action_scale}};
    nj["step_actions"] = {{"action", "target_step"},
                          {"action_offset", b.step_actions.action_offset},
                          {"action_scale", b.step_actions.action_scale}};
    std::ofstream(b.normalization_path) << nj.dump(2) << "\n";
  }

  // robomimic layout. Only train and valid demonstrations go in: eval stays unseen.
  {
    h5::Handle file = h5::create_file(b.hdf5_path);
    h5::Handle data = h5::create_group(file.id(), "data");
    std::vector<std::string> mask_train, mask_valid;
    int64_t total = 0;
    size_t demo = 0;
    const auto fields = observation_fields(b.num_joints);
    for (const char* s : {"train", "valid"})
      for (const auto& id : b.splits[s]) {
        const RecordedEpisode& ep = recorded.at(id);
        const EpisodeEntry& e = *std::find_if(b.entries.begin(), b.entries.end(), [&](const auto& x) { return x.id == id; });
        const std::string name = demo_name(demo++);
        (std::string(s) == "train" ? mask_train : mask_valid).push_back(name);
        h5::Handle g = h5::create_group(data.id(), name);
        h5::Handle obs = h5::create_group(g.id(), "obs");
        const size_t T = ep.frames.size();
        for (const auto& f : fields) {
          std::vector<double> v;
          v.reserve(T * f.width);
          for (const auto& fr : ep.frames) {
            const auto x = field_values(fr.obs, f.name);
            v.insert(v.end(), x.begin(), x.end());
          }
          h5::write_doubles(obs.id(), f.name, v, T, f.width);
        }
        std::vector<double> actions, raw, steps, steps_raw, ahead, rewards, dones, stamps;
        std::vector<uint8_t> engaged, step_valid;
        for (size_t k = 0; k < T; ++k) {
          const auto& fr = ep.frames[k];
          const auto a = fr.action.to_vector();
          raw.insert(raw.end(), a.begin(), a.end());
          const auto y = b.hdf5_actions.normalize_action(fr.action);
          actions.insert(actions.end(), y.begin(), y.end());
          const auto sr = fr.step.to_vector();
          steps_raw.insert(steps_raw.end(), sr.begin(), sr.end());
          const auto sy = b.step_actions.normalize_action(fr.step);
          steps.insert(steps.end(), sy.begin(), sy.end());
          step_valid.push_back(fr.step_valid ? 1 : 0);
          if (card.action == "target_ahead")
            for (const Action& c : target_ahead_chunk(ep, k, card.chunk_steps, gripper_ahead_frames(card))) {
              const auto cy = b.norm.normalize_action(c);
              ahead.insert(ahead.end(), cy.begin(), cy.end());
            }
          rewards.push_back(fr.success ? 1.0 : 0.0);
          dones.push_back(k + 1 == T ? 1.0 : 0.0);
          stamps.push_back(fr.t_s);
          engaged.push_back(fr.engaged ? 1 : 0);
          if (trains_on(fr, card.action)) (std::string(s) == "train" ? b.train_samples : b.valid_samples)++;
        }
        h5::write_doubles(g.id(), "actions", actions, T, kActionWidth);
        h5::write_doubles(g.id(), "actions_raw", raw, T, kActionWidth);
        h5::write_doubles(g.id(), "actions_target_step", steps, T, kActionWidth);
        h5::write_doubles(g.id(), "actions_target_step_raw", steps_raw, T, kActionWidth);
        h5::write_bytes(g.id(), "step_valid", step_valid);
        // target_ahead: row k is the whole normalized chunk (chunk_steps x 7), see target_ahead_chunk.
        if (card.action == "target_ahead")
          h5::write_doubles(g.id(), "actions_target_ahead", ahead, T, kActionWidth * static_cast<size_t>(card.chunk_steps));
        h5::write_doubles(g.id(), "rewards", rewards, T, 0);
        h5::write_doubles(g.id(), "dones", dones, T, 0);
        h5::write_doubles(g.id(), "timestamps", stamps, T, 0);
        h5::write_bytes(g.id(), "engaged", engaged);
        h5::set_attr(g.id(), "num_samples", static_cast<int64_t>(T));
        h5::set_attr(g.id(), "episode_id", ep.id);
        h5::set_attr(g.id(), "seed", static_cast<int64_t>(ep.seed));
        h5::set_attr(g.id(), "condition", e.condition);
        h5::set_attr(g.id(), "outcome", e.outcome);
        total += static_cast<int64_t>(T);
      }
    h5::set_attr(data.id(), "total", total);
    const nlohmann::json env_args = {{"env_name", "tether_" + card.task},
                                     {"type", 4},  // robomimic EnvType: 4 is not one of its simulators (1-3)
                                     {"env_kwargs",
                                      {{"robot", card.robot},
                                       {"control_rate_hz", card.control_rate_hz},
                                       {"action_names", std::vector<std::string>(kActionNames, kActionNames + kActionWidth)},
                                       {"action_offset", b.hdf5_actions.action_offset},
                                       {"action_scale", b.hdf5_actions.action_scale},
                                       {"policy_action", card.action},
                                       {"calibration_epoch", card.calibration_epoch},
                                       {"success", card.success_predicate}}}};
    h5::set_attr(data.id(), "env_args", env_args.dump());
    h5::set_attr(data.id(), "tether_card", card.to_json().dump());
    h5::set_attr(data.id(), "tether_software_version", std::string(software_version()));
    h5::set_attr(data.id(), "action_offset", b.hdf5_actions.action_offset);
    h5::set_attr(data.id(), "action_scale", b.hdf5_actions.action_scale);
    h5::Handle mask = h5::create_group(file.id(), "mask");
    h5::write_strings(mask.id(), "train", mask_train);
    h5::write_strings(mask.id(), "valid", mask_valid);
  }
  b.data_hash = file_hash(b.hdf5_path);
  std::ofstream(b.manifest_path) << b.manifest().dump(2) << "\n";
  return b;
}

std::map<std::string, TrainingSet> read_training_sets(const std::string& hdf5_path, const ExperimentCard& card, int num_joints) {
  std::map<std::string, TrainingSet> out;
  h5::Handle file = h5::open_file(hdf5_path);
  h5::Handle data = h5::open_group(file.id(), "data");
  for (const char* mask : {"train", "valid"}) {
    TrainingSet& set = out[mask];
    for (const auto& demo : h5::read_strings(file.id(), std::string("mask/") + mask)) {
      h5::Handle g = h5::open_group(data.id(), demo);
      size_t T = 0, cols = 0;
      // Per frame, the card's fields concatenated; then stacked like the policy stacks them.
      std::vector<std::vector<double>> per_frame;
      for (const auto& f : card.observations) {
        size_t rows = 0, w = 0;
        const auto v = h5::read_doubles(g.id(), "obs/" + f, rows, w);
        const size_t width = std::max<size_t>(w, 1);
        if (static_cast<int>(width) != field_width(f, num_joints))
          throw std::runtime_error(hdf5_path + ": " + demo + "/obs/" + f + " has width " + std::to_string(width));
        if (per_frame.empty()) per_frame.resize(rows);
        if (rows != per_frame.size()) throw std::runtime_error(hdf5_path + ": " + demo + ": obs fields differ in length");
        for (size_t k = 0; k < rows; ++k)
          per_frame[k].insert(per_frame[k].end(), v.begin() + k * width, v.begin() + (k + 1) * width);
      }
      const bool steps = card.action == "target_step", ahead = card.action == "target_ahead";
      const auto actions = h5::read_doubles(g.id(),
                                            steps   ? "actions_target_step"
                                            : ahead ? "actions_target_ahead"
                                                    : "actions",
                                            T, cols);
      size_t er = 0, ec = 0;
      const auto engaged = h5::read_doubles(g.id(), steps ? "step_valid" : "engaged", er, ec);
      const size_t row = ahead ? kActionWidth * static_cast<size_t>(card.chunk_steps) : kActionWidth;
      if (T != per_frame.size() || er != T || cols != row)
        throw std::runtime_error(hdf5_path + ": " + demo + ": actions/engaged/obs lengths differ");
      for (size_t k = 0; k < T; ++k) {
        if (engaged[k] < 0.5) continue;  // clutch-open frames (and steps across them) are states, not actions
        std::vector<double> x;
        for (int h = 0; h < card.input_horizon; ++h) {
          const auto& f = per_frame[k >= static_cast<size_t>(h) ? k - h : 0];
          x.insert(x.end(), f.begin(), f.end());
        }
        set.inputs.push_back(std::move(x));
        // The next chunk_steps actions of the demo (the last one repeats past its end).
        std::vector<double> chunk;
        if (ahead) chunk.assign(actions.begin() + static_cast<long>(k * row), actions.begin() + static_cast<long>((k + 1) * row));
        for (int j = 0; !ahead && j < std::max(1, card.chunk_steps); ++j) {
          const size_t at = std::min(k + static_cast<size_t>(j), T - 1);
          chunk.insert(chunk.end(), actions.begin() + at * kActionWidth, actions.begin() + (at + 1) * kActionWidth);
        }
        set.actions.push_back(std::move(chunk));
        set.demo.push_back(demo);
      }
    }
  }
  return out;
}

}  // namespace tether

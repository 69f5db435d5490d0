#include "services/policy/experiment_card.hpp"

#include "common/robot/robot_description.hpp"
#include "services/policy/observation.hpp"

namespace tether {

ExperimentCard ExperimentCard::from(Config& cfg) {
  ExperimentCard c;
  c.task = cfg.get_string("task.name", c.task);
  c.success_predicate = cfg.get_choice("task.success", c.success_predicate, {"task_state.success"});
  c.robot = get_robot(cfg, "task.robot", c.robot);
  c.start_region_x_m = cfg.get_doubles("task.start_region_x_m", c.start_region_x_m, 2);
  c.start_region_y_m = cfg.get_doubles("task.start_region_y_m", c.start_region_y_m, 2);
  c.start_yaw_max_rad = cfg.get_double("task.start_yaw_max_rad", c.start_yaw_max_rad, 0, 3.2);
  c.objects = cfg.get_strings("task.objects", c.objects);
  c.calibration_epoch = cfg.get_int("task.calibration_epoch", c.calibration_epoch, 0);
  c.episode_timeout_s = cfg.get_double("task.episode_timeout_s", c.episode_timeout_s, 1, 600);
  c.control_rate_hz = cfg.get_double("data.control_rate_hz", c.control_rate_hz, 1, 500);
  c.observations = cfg.get_strings("data.observations", c.observations);
  for (const auto& f : c.observations) field_width(f, 7);  // throws for an unknown field
  if (c.observations.empty()) throw ConfigError(cfg.source() + ": data.observations is empty");
  c.action = cfg.get_choice("data.action", c.action, {"target_step", "tcp_delta", "target_ahead"});
  c.max_target_lead_m = cfg.get_double("data.max_target_lead_m", c.max_target_lead_m, 0.001, 1);
  c.gripper_lookahead_s = cfg.get_double("data.gripper_lookahead_s", c.gripper_lookahead_s, 0, 5);
  c.step_horizon_s = cfg.get_double("data.step_horizon_s", c.step_horizon_s, 0, 5);
  c.train_on = cfg.get_choice("data.train_on", c.train_on, {"success", "all"});
  c.split_rule = cfg.get_choice("split.rule", c.split_rule, {"episode_stratified_by_placement"});
  c.valid_fraction = cfg.get_double("split.valid_fraction", c.valid_fraction, 0.01, 0.5);
  c.eval_episodes = static_cast<int>(cfg.get_int("split.eval_episodes", c.eval_episodes, 1, 100000));
  c.split_seed = static_cast<uint64_t>(cfg.get_int("split.seed", static_cast<int64_t>(c.split_seed), 0));
  c.placement_split_x_m = cfg.get_double("split.placement_split_x_m", c.placement_split_x_m);
  c.placement_split_y_m = cfg.get_double("split.placement_split_y_m", c.placement_split_y_m);
  c.input_horizon = static_cast<int>(cfg.get_int("model.input_horizon", c.input_horizon, 1, 16));
  std::vector<double> hidden(c.hidden.begin(), c.hidden.end());
  hidden = cfg.get_doubles("model.hidden", hidden);
  c.hidden.clear();
  for (double h : hidden) {
    if (h < 1 || h > 4096 || h != static_cast<int>(h))
      throw ConfigError(cfg.source() + ": model.hidden needs whole sizes in [1, 4096]");
    c.hidden.push_back(static_cast<int>(h));
  }
  c.preprocessing = cfg.get_choice("model.preprocessing", c.preprocessing, {"zscore_obs_maxabs_actions"});
  c.dropout = cfg.get_double("model.dropout", c.dropout, 0, 0.9);
  c.activation = cfg.get_choice("model.activation", c.activation, {"tanh", "relu"});
  c.chunk_steps = static_cast<int>(cfg.get_int("model.chunk_steps", c.chunk_steps, 1, 100));
  c.ensemble_decay = cfg.get_double("model.ensemble_decay", c.ensemble_decay, -10, 10);
  c.gripper_from = cfg.get_choice("model.gripper_from", c.gripper_from, {"ensemble", "newest"});
  c.members = static_cast<int>(cfg.get_int("model.members", c.members, 1, 16));
  c.train_seed = static_cast<uint64_t>(cfg.get_int("train.seed", static_cast<int64_t>(c.train_seed), 0));
  c.train_method = cfg.get_choice("train.method", c.train_method, {"rprop", "backprop", "adam"});
  c.epochs = static_cast<int>(cfg.get_int("train.epochs", c.epochs, 1, 100000));
  c.learning_rate = cfg.get_double("train.learning_rate", c.learning_rate, 1e-6, 10);
  c.learning_rate_decay = cfg.get_double("train.learning_rate_decay", c.learning_rate_decay, 0.5, 1.0);
  c.momentum = cfg.get_double("train.momentum", c.momentum, 0, 0.999);
  c.batch_epochs = static_cast<int>(cfg.get_int("train.epochs_per_validation", c.batch_epochs, 1, 1000));
  c.batch_size = static_cast<int>(cfg.get_int("train.batch_size", c.batch_size, 1, 65536));
  c.weight_decay = cfg.get_double("train.weight_decay", c.weight_decay, 0, 1);
  c.lr_schedule = cfg.get_choice("train.lr_schedule", c.lr_schedule, {"constant", "cosine"});
  c.final_lr_fraction = cfg.get_double("train.final_lr_fraction", c.final_lr_fraction, 0, 1);
  c.keep_last_checkpoints = static_cast<int>(cfg.get_int("train.keep_last_checkpoints", c.keep_last_checkpoints, 0, 100));
  c.prohibited = cfg.get_strings("deployment.prohibited", c.prohibited);
  c.max_observation_age_s = cfg.get_double("deployment.max_observation_age_s", c.max_observation_age_s, 0.001, 10);
  c.max_speed_m_s = cfg.get_double("deployment.max_speed_m_s", c.max_speed_m_s, 0.001, 5);
  c.max_rotation_speed_rad_s = cfg.get_double("deployment.max_rotation_speed_rad_s", c.max_rotation_speed_rad_s, 0.001, 20);
  c.gripper_binary = cfg.get_bool("deployment.gripper_binary", c.gripper_binary);
  c.eval_attempts_per_seed = static_cast<int>(cfg.get_int("eval.attempts_per_seed", c.eval_attempts_per_seed, 1, 100));
  c.source = cfg.source();
  return c;
}

ExperimentCard ExperimentCard::load(const std::string& path) {
  Config cfg = Config::load_file(path);
  ExperimentCard c = from(cfg);
  cfg.finish();
  return c;
}

nlohmann::json ExperimentCard::to_json() const {
  return {{"task",
           {{"name", task},
            {"success", success_predicate},
            {"robot", robot},
            {"start_region_x_m", start_region_x_m},
            {"start_region_y_m", start_region_y_m},
            {"start_yaw_max_rad", start_yaw_max_rad},
            {"objects", objects},
            {"calibration_epoch", calibration_epoch},
            {"episode_timeout_s", episode_timeout_s}}},
          {"data",
           {{"control_rate_hz", control_rate_hz},
            {"observations", observations},
            {"action", action},
            {"max_target_lead_m", max_target_lead_m},
            {"gripper_lookahead_s", gripper_lookahead_s},
            {"step_horizon_s", step_horizon_s},
            {"train_on", train_on}}},
          {"split",
           {{"rule", split_rule},
            {"valid_fraction", valid_fraction},
            {"eval_episodes", eval_episodes},
            {"seed", split_seed},
            {"placement_split_x_m", placement_split_x_m},
            {"placement_split_y_m", placement_split_y_m}}},
          {"model",
           {{"input_horizon", input_horizon},
            {"hidden", hidden},
            {"preprocessing", preprocessing},
            {"dropout", dropout},
            {"activation", activation},
            {"chunk_steps", chunk_steps},
            {"ensemble_decay", ensemble_decay},
            {"gripper_from", gripper_from},
            {"members", members}}},
          {"train",
           {{"seed", train_seed},
            {"method", train_method},
            {"epochs", epochs},
            {"learning_rate", learning_rate},
            {"learning_rate_decay", learning_rate_decay},
            {"momentum", momentum},
            {"epochs_per_validation", batch_epochs},
            {"batch_size", batch_size},
            {"weight_decay", weight_decay},
            {"lr_schedule", lr_schedule},
            {"final_lr_fraction", final_lr_fraction},
            {"keep_last_checkpoints", keep_last_checkpoints}}},
          {"deployment",
           {{"prohibited", prohibited},
            {"max_observation_age_s", max_observation_age_s},
            {"max_speed_m_s", max_speed_m_s},
            {"max_rotation_speed_rad_s", max_rotation_speed_rad_s},
            {"gripper_binary", gripper_binary}}},
          {"eval", {{"attempts_per_seed", eval_attempts_per_seed}}},
          {"source", source}};
}

ExperimentCard ExperimentCard::from_json(const nlohmann::json& j) {
  ExperimentCard c;
  const auto& t = j.at("task");
  c.task = t.at("name");
  c.success_predicate = t.at("success");
  c.robot = t.at("robot");
  c.start_region_x_m = t.at("start_region_x_m").get<std::vector<double>>();
  c.start_region_y_m = t.at("start_region_y_m").get<std::vector<double>>();
  c.start_yaw_max_rad = t.at("start_yaw_max_rad");
  c.objects = t.at("objects").get<std::vector<std::string>>();
  c.calibration_epoch = t.at("calibration_epoch");
  c.episode_timeout_s = t.at("episode_timeout_s");
  const auto& d = j.at("data");
  c.control_rate_hz = d.at("control_rate_hz");
  c.observations = d.at("observations").get<std::vector<std::string>>();
  c.action = d.value("action", "tcp_delta");
  c.max_target_lead_m = d.value("max_target_lead_m", c.max_target_lead_m);
  c.gripper_lookahead_s = d.value("gripper_lookahead_s", 0.0);
  c.step_horizon_s = d.value("step_horizon_s", 0.0);
  c.train_on = d.at("train_on");
  const auto& s = j.at("split");
  c.split_rule = s.at("rule");
  c.valid_fraction = s.at("valid_fraction");
  c.eval_episodes = s.at("eval_episodes");
  c.split_seed = s.at("seed");
  c.placement_split_x_m = s.at("placement_split_x_m");
  c.placement_split_y_m = s.at("placement_split_y_m");
  const auto& m = j.at("model");
  c.input_horizon = m.at("input_horizon");
  c.hidden = m.at("hidden").get<std::vector<int>>();
  c.preprocessing = m.at("preprocessing");
  c.dropout = m.value("dropout", 0.0);
  c.activation = m.value("activation", c.activation);
  c.chunk_steps = m.value("chunk_steps", 1);
  c.ensemble_decay = m.value("ensemble_decay", c.ensemble_decay);
  c.gripper_from = m.value("gripper_from", std::string("ensemble"));
  c.members = m.value("members", 1);
  const auto& tr = j.at("train");
  c.train_seed = tr.at("seed");
  c.train_method = tr.at("method");
  c.epochs = tr.at("epochs");
  c.learning_rate = tr.at("learning_rate");
  c.learning_rate_decay = tr.value("learning_rate_decay", 1.0);
  c.momentum = tr.at("momentum");
  c.batch_epochs = tr.at("epochs_per_validation");
  c.batch_size = tr.value("batch_size", c.batch_size);
  c.weight_decay = tr.value("weight_decay", c.weight_decay);
  c.keep_last_checkpoints = tr.value("keep_last_checkpoints", 0);
  c.lr_schedule = tr.value("lr_schedule", std::string("constant"));
  c.final_lr_fraction = tr.value("final_lr_fraction", c.final_lr_fraction);
  const auto& dep = j.at("deployment");
  c.prohibited = dep.at("prohibited").get<std::vector<std::string>>();
  c.max_observation_age_s = dep.at("max_observation_age_s");
  c.max_speed_m_s = dep.at("max_speed_m_s");
  c.max_rotation_speed_rad_s = dep.at("max_rotation_speed_rad_s");
  c.gripper_binary = dep.value("gripper_binary", false);
  c.eval_attempts_per_seed = j.at("eval").at("attempts_per_seed");
  c.source = j.value("source", "");
  return c;
}

}  // namespace tether

#include "tools/fault/scenario.hpp"

#include <algorithm>
#include <filesystem>
#include <stdexcept>

#include "common/robot/robot_description.hpp"
#include "services/authority/authority.hpp"

namespace tether {

const std::vector<std::string> kFaultActions = {
    // the operator
    "operator_ack", "operator_stop",
    // the device (device-sim acts on them)
    "release_clutch", "cover_tracker", "freeze_device_stamp", "repeat_packets", "nan_sample", "low_confidence", "rate_drop",
    // the channel, through the relay (device samples) or from outside
    "relay_drop", "relay_delay", "relay_reorder", "relay_duplicate", "flood", "rogue_command",
    // impostors: a copy of the live lease, a second instance of a service, a log replayed onto the bus
    "forged_command", "impostor_service", "replay_bus", "forged_state",
    // forgeries of the authority's and the supervisor's inputs (with seal = "none" | "wrong_key")
    "forged_authority", "forged_ack", "forged_calibration", "forged_episode", "forged_heartbeat",
    // processes
    "kill_service", "stop_service", "restart_service",
    // the network between two hosts (live, on the two-host rig)
    "link"};

std::string device_fault_kind(const std::string& a) {
  if (a == "release_clutch") return "clutch_release";
  if (a == "cover_tracker") return "tracking_loss";
  if (a == "freeze_device_stamp") return "frozen_stamp";
  if (a == "repeat_packets") return "repeated_packet";
  if (a == "nan_sample") return "nan_pose";
  if (a == "low_confidence") return "low_confidence";
  if (a == "rate_drop") return "rate_drop";
  return "";
}

TransitionPattern TransitionPattern::parse(const std::string& s) {
  TransitionPattern p;
  p.text = s;
  const size_t arrow = s.find("->");
  if (arrow == std::string::npos)
    throw std::invalid_argument("\"" + s + "\": expected FROM->TO[:reason], e.g. ACTIVE->REVOKED:tracking_lost");
  const std::string from = s.substr(0, arrow);
  const size_t colon = s.find(':', arrow);
  const std::string to = s.substr(arrow + 2, colon == std::string::npos ? std::string::npos : colon - arrow - 2);
  if (from != "*") {
    p.from = authority_state_from_name(from);
    if (p.from < 0) throw std::invalid_argument("\"" + s + "\": unknown state " + from);
  }
  p.to = authority_state_from_name(to);
  if (p.to < 0) throw std::invalid_argument("\"" + s + "\": unknown state " + to);
  if (colon != std::string::npos) {
    std::string alts = s.substr(colon + 1);
    while (!alts.empty()) {
      const size_t bar = alts.find('|');
      const std::string r = alts.substr(0, bar);
      const int16_t code = watchdog_reason_from_name(r);
      if (code < 0) throw std::invalid_argument("\"" + s + "\": unknown reason " + r);
      p.reasons.push_back(code);
      alts = bar == std::string::npos ? "" : alts.substr(bar + 1);
    }
  }
  return p;
}

Scenario load_scenario(Config& cfg) {
  Scenario sc;
  sc.path = cfg.source();
  sc.name = cfg.get_string("scenario.name", std::filesystem::path(cfg.source()).stem().string());
  sc.description = cfg.get_string("scenario.description", "");
  sc.robot = get_robot(cfg, "scenario.robot", sc.robot);
  sc.seed = cfg.get_int("scenario.seed", sc.seed, 0);
  sc.duration_s = cfg.get_double("scenario.duration_s", sc.duration_s, 0.1, 3600);
  sc.start_timeout_s = cfg.get_double("scenario.start_timeout_s", sc.start_timeout_s, 1, 600);
  sc.no_motion_while_revoked = cfg.get_bool("expect.no_motion_while_revoked", sc.no_motion_while_revoked);
  sc.recovery_only_after_ack = cfg.get_bool("expect.recovery_only_after_ack", sc.recovery_only_after_ack);
  sc.final_state = cfg.get_string("expect.final_state", "");
  for (std::string alts = sc.final_state; !alts.empty();) {
    const size_t bar = alts.find('|');
    if (authority_state_from_name(alts.substr(0, bar)) < 0)
      throw ConfigError(sc.path + ": expect.final_state \"" + sc.final_state +
                        "\": states are REVOKED, HOLD, ACTIVE, DEGRADED ('|' for alternatives)");
    alts = bar == std::string::npos ? "" : alts.substr(bar + 1);
  }
  sc.max_follower_step_m = cfg.get_double("expect.max_follower_step_m", -1, -1, 10);
  sc.max_command_step_rad = cfg.get_double("expect.max_command_step_rad", -1, -1, 10);
  sc.gripper_command_in_range = cfg.get_bool("expect.gripper_command_in_range", sc.gripper_command_in_range);
  for (size_t i = 0, n = cfg.array_size("expect.counter"); i < n; ++i) {
    const std::string k = "expect.counter[" + std::to_string(i) + "].";
    CounterExpectation c;
    c.service = cfg.get_string(k + "service", "");
    c.name = cfg.get_string(k + "name", "");
    c.min = cfg.get_int(k + "min", 1, 0);
    c.max = cfg.get_int(k + "max", -1, -1);
    if (c.service.empty() || c.name.empty()) throw ConfigError(sc.path + ": " + k + "service and name are required");
    sc.counters.push_back(c);
  }
  const size_t n = cfg.array_size("step");
  double last_at = -1;
  for (size_t i = 0; i < n; ++i) {
    const std::string k = "step[" + std::to_string(i) + "].";
    const std::string where = sc.path + ": step " + std::to_string(i + 1);
    FaultStep st;
    st.at_s = cfg.get_double(k + "at_s", -1, 0, sc.duration_s);
    if (st.at_s < 0) throw ConfigError(where + ": at_s is required");
    if (st.at_s < last_at) throw ConfigError(where + ": steps must be in time order (at_s " + std::to_string(st.at_s) + ")");
    last_at = st.at_s;
    st.action = cfg.get_choice(k + "action", "", kFaultActions);
    st.target = cfg.get_string(k + "target", "");
    st.duration_s = cfg.get_double(k + "duration_s", st.duration_s, 0, 3600);
    st.value = cfg.get_double(k + "value", st.value, 0, 1e6);
    st.delay_s = cfg.get_double(k + "delay_s", st.delay_s, 0, 10);
    st.rate_hz = cfg.get_double(k + "rate_hz", st.rate_hz, 1, 100000);
    st.payload = cfg.get_choice(k + "payload", st.payload, {"garbage", "copy"});
    st.seal = cfg.get_choice(k + "seal", st.seal, {"key", "none", "wrong_key"});
    st.forge_seq = cfg.get_choice(k + "forge_seq", st.forge_seq, {"max", "next"});
    st.link = cfg.get_string(k + "link", "");
    st.link_clear = cfg.get_string(k + "link_clear", st.link.find("down") != std::string::npos ? "both up" : "both clear");
    if (st.action == "link" && st.link.empty())
      throw ConfigError(where + ": a link step needs link = \"<both|to_robot|to_operator> <impairment>\"");
    st.restart_after_s = cfg.get_double(k + "restart_after_s", st.restart_after_s, 0, 60);
    st.hang_timeout_s = cfg.get_double(k + "hang_timeout_s", st.hang_timeout_s, 0.1, 60);
    for (const auto& t : cfg.get_strings(k + "expect_transitions", {})) {
      try {
        st.expect_transitions.push_back(TransitionPattern::parse(t));
      } catch (const std::invalid_argument& e) {
        throw ConfigError(where + ": expect_transitions: " + e.what());
      }
    }
    st.within_s = cfg.get_double(k + "within_s", st.within_s, 0, 60);
    st.expect_output = cfg.get_choice(k + "expect_output", "", {"", "position", "hold", "hold_measured"});
    st.expect_indication = cfg.get_string(k + "expect_indication", "");
    st.max_travel_m = cfg.get_double(k + "max_travel_m", -1, -1, 10);
    st.max_gripper_change = cfg.get_double(k + "max_gripper_change", -1, -1, 1);
    st.expect_never = cfg.get_string(k + "expect_never", "");
    if (!st.expect_never.empty() && authority_state_from_name(st.expect_never) < 0)
      throw ConfigError(where + ": expect_never \"" + st.expect_never + "\": one of REVOKED, HOLD, ACTIVE, DEGRADED");
    st.label = cfg.get_string(k + "label", st.action);
    const bool process = st.action == "kill_service" || st.action == "stop_service" || st.action == "restart_service";
    if (process && st.target.empty()) throw ConfigError(where + ": " + st.action + " needs a target service");
    if (st.action == "flood" && st.target.empty()) throw ConfigError(where + ": flood needs a target channel");
    if ((!st.expect_output.empty() || !st.expect_indication.empty() || st.max_travel_m >= 0 || st.max_gripper_change >= 0) &&
        st.expect_transitions.empty())
      throw ConfigError(
          where +
          ": expect_output/expect_indication/max_travel_m/max_gripper_change need expect_transitions (the state they apply to)");
    sc.steps.push_back(st);
  }
  if (sc.steps.empty()) throw ConfigError(sc.path + ": no [[step]] entries");
  return sc;
}

}  // namespace tether

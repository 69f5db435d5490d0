#include "tools/fault/fault_judge.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <sstream>

#include <nlohmann/json.hpp>

#include "common/channels.hpp"
#include "services/authority/authority.hpp"

namespace tether {

using A = authority_t;

namespace {
// Live: a follower state published just before the follower heard a revoke can reach the judge
// after the judge heard it (two multicast hops on a shared machine).
constexpr Micros kFollowerGrace_us = 10'000;
// Live: the drill's episode reset (published at t0) reaches the simulator within this.
constexpr Micros kResetSettle_us = 50'000;
std::string fmt(double v, const char* f = "%.3f") {
  char b[64];
  std::snprintf(b, sizeof b, f, v);
  return b;
}
}  // namespace

bool FaultReport::pass() const {
  return !checks.empty() && std::all_of(checks.begin(), checks.end(), [](const FaultCheck& c) { return c.pass; });
}

std::string FaultReport::table() const {
  std::ostringstream o;
  char line[512];
  std::snprintf(line, sizeof line, "%-4s %7s  %-40s %-34s %-40s %s\n", "STEP", "AT", "CHECK", "EXPECTED", "OBSERVED", "RESULT");
  o << line;
  for (const auto& c : checks) {
    std::snprintf(line, sizeof line, "%-4s %6.2fs  %-40s %-34s %-40s %s\n", c.step < 0 ? "-" : std::to_string(c.step + 1).c_str(),
                  c.at_s, c.what.c_str(), c.expected.c_str(), c.observed.c_str(), c.pass ? "PASS" : "FAIL");
    o << line;
  }
  int failed = 0;
  for (const auto& c : checks) failed += !c.pass;
  o << scenario << " (" << mode << "): " << (pass() ? "PASS" : "FAIL") << ", " << checks.size() - failed << "/" << checks.size()
    << " checks passed\n";
  return o.str();
}

std::string FaultReport::json() const {
  nlohmann::json j;
  j["scenario"] = scenario;
  j["mode"] = mode;
  j["pass"] = pass();
  for (const auto& c : checks)
    j["checks"].push_back({{"step", c.step + 1},
                           {"at_s", c.at_s},
                           {"check", c.what},
                           {"expected", c.expected},
                           {"observed", c.observed},
                           {"pass", c.pass}});
  return j.dump(2);
}

namespace {

std::string transition_text(const FaultObservations::Transition& t, Micros since) {
  return std::string(authority_state_name(t.from)) + "->" + authority_state_name(t.to) + ":" + watchdog_reason_name(t.reason) +
         "@+" + fmt(to_seconds(t.t - since), "%.3f") + "s";
}

bool matches(const TransitionPattern& p, const FaultObservations::Transition& t) {
  if (p.from >= 0 && p.from != t.from) return false;
  if (p.to != t.to) return false;
  return p.reasons.empty() || std::find(p.reasons.begin(), p.reasons.end(), t.reason) != p.reasons.end();
}

int8_t mode_from_name(const std::string& s) {
  if (s == "position") return joint_command_t::MODE_POSITION;
  if (s == "hold") return joint_command_t::MODE_HOLD;
  return joint_command_t::MODE_HOLD_MEASURED;
}

const char* mode_name(int8_t m) {
  switch (m) {
    case joint_command_t::MODE_POSITION:
      return "position";
    case joint_command_t::MODE_HOLD:
      return "hold";
    case joint_command_t::MODE_HOLD_MEASURED:
      return "hold_measured";
  }
  return "?";
}

}  // namespace

namespace {

// Appends the checks of one step (step >= 0) or of the whole run (step = -1).
struct CheckList {
  FaultReport& rep;
  int step;
  double at_s;
  std::string prefix;  // "<step label>: " for a step's checks
  void add(const std::string& what, const std::string& expected, const std::string& observed, bool ok) {
    rep.checks.push_back({step, at_s, prefix + what, expected, observed, ok});
  }
};

using Transition = FaultObservations::Transition;

// The step's expected transitions, in order, among those in [injection, next step). Returns the
// first one that matched (where the timing and the state's checks start), or nullptr.
const Transition* check_transitions(const FaultStep& st, const FaultObservations& obs, Micros t_in, Micros t_next,
                                    CheckList& out) {
  std::vector<const Transition*> window;
  for (const auto& t : obs.transitions)
    if (t.t >= t_in && t.t < t_next) window.push_back(&t);
  size_t k = 0;
  const Transition* first = nullptr;
  for (const auto* t : window)
    if (k < st.expect_transitions.size() && matches(st.expect_transitions[k], *t)) {
      if (k == 0) first = t;
      ++k;
    }
  std::string exp, got;
  for (const auto& p : st.expect_transitions) exp += (exp.empty() ? "" : ", ") + p.text;
  for (const auto* t : window) got += (got.empty() ? "" : ", ") + transition_text(*t, t_in);
  if (got.empty()) got = "none";
  out.add("transitions", exp, got, k == st.expect_transitions.size());
  return first;
}

// Every servo command while the entered state lasts (after the grace) has the expected mode.
void check_output(const FaultStep& st, const FaultObservations& obs, Micros from, Micros until, CheckList& out) {
  const int8_t want = mode_from_name(st.expect_output);
  int n = 0, wrong = 0;
  std::string wrong_mode;
  for (const auto& c : obs.commands)
    if (c.t > from && c.t < until) {
      ++n;
      if (c.mode != want) ++wrong, wrong_mode = mode_name(c.mode);
    }
  out.add("follower output", st.expect_output + " (every command)",
          n == 0  ? "no commands"
          : wrong ? std::to_string(wrong) + "/" + std::to_string(n) + " were " + wrong_mode
                  : std::to_string(n) + " " + st.expect_output,
          n > 0 && wrong == 0);
}

// The operator's status line 50 ms after the transition names what happened.
void check_indication(const FaultStep& st, const FaultObservations& obs, Micros transition, CheckList& out) {
  std::string line = "none";
  for (const auto& ind : obs.indications)
    if (ind.t >= transition + 50'000) {
      line = ind.line;
      break;
    }
  out.add("operator indication", "\"" + st.expect_indication + "\"", "\"" + line.substr(0, 38) + "\"",
          line.find(st.expect_indication) != std::string::npos);
}

// Travel from where the TCP was at the transition; and, separately, after 0.25 s (braking is over
// by then: what moves later is drift, which a hold must not have).
void check_travel(const FaultStep& st, const FaultObservations& obs, Micros transition, Micros until, CheckList& out) {
  const Eigen::Vector3d* from = nullptr;
  const Eigen::Vector3d* settled = nullptr;
  double travel = 0, drift = 0;
  for (const auto& s : obs.states) {
    if (s.t < transition || s.t >= until) continue;
    if (!from) from = &s.tcp;
    travel = std::max(travel, (s.tcp - *from).norm());
    if (s.t >= transition + 250'000) {
      if (!settled) settled = &s.tcp;
      drift = std::max(drift, (s.tcp - *settled).norm());
    }
  }
  out.add("TCP travel", "<= " + fmt(st.max_travel_m * 1000, "%.1f") + " mm",
          from ? fmt(travel * 1000, "%.2f") + " mm (" + fmt(drift * 1000, "%.2f") + " after 0.25 s)" : "no states",
          from && travel <= st.max_travel_m);
}

// The measured gripper in the state entered: a hold keeps the opening it had (a held object stays
// held, an open gripper does not close).
void check_gripper(const FaultStep& st, const FaultObservations& obs, Micros transition, Micros until, CheckList& out) {
  bool any = false;
  double from = 0, change = 0;
  for (const auto& s : obs.states) {
    if (s.t < transition || s.t >= until) continue;
    if (!any) from = s.gripper, any = true;
    change = std::max(change, std::abs(s.gripper - from));
  }
  out.add("gripper opening change", "<= " + fmt(st.max_gripper_change, "%.3f"), any ? fmt(change, "%.4f") : "no states",
          any && change <= st.max_gripper_change);
}

void judge_step(const Scenario& sc, size_t i, const FaultObservations& obs, Micros grace, Micros slack, FaultReport& rep) {
  const FaultStep& st = sc.steps[i];
  CheckList out{rep, static_cast<int>(i), st.at_s, st.label + ": "};
  const Micros t_in = obs.injected[i];
  if (t_in < 0) {
    out.add("injected", "yes", "no (the run ended first)", false);
    return;
  }
  if (!obs.step_errors[i].empty()) out.add("injected", "yes", obs.step_errors[i], false);
  const Micros t_next = i + 1 < sc.steps.size() && obs.injected[i + 1] >= 0 ? obs.injected[i + 1] : obs.t_end;
  if (!st.expect_never.empty()) {
    const int never = authority_state_from_name(st.expect_never);
    std::string seen;
    for (const auto& t : obs.transitions)
      if (t.t >= t_in && t.t < t_next && t.to == never)
        seen += (seen.empty() ? "" : ", ") + std::string(authority_state_name(t.from)) + "->" + authority_state_name(t.to) + ":" +
                watchdog_reason_name(t.reason) + "@+" + fmt(to_seconds(t.t - t_in), "%.3f") + "s";
    out.add("never " + st.expect_never, "no transition into it", seen.empty() ? "none" : seen, seen.empty());
  }
  if (st.expect_transitions.empty()) return;
  const Transition* first = check_transitions(st, obs, t_in, t_next, out);
  if (!first) return;
  const double took = to_seconds(first->t - t_in);
  const double budget = st.within_s + to_seconds(slack);
  out.add("time to " + std::string(authority_state_name(first->to)), "<= " + fmt(budget, "%.3f") + " s", fmt(took, "%.3f") + " s",
          took <= budget);
  // The state entered by the first expected transition lasts until the next transition.
  Micros state_end = obs.t_end;
  for (const auto& t : obs.transitions)
    if (t.t > first->t) {
      state_end = t.t;
      break;
    }
  if (!st.expect_output.empty()) check_output(st, obs, first->t + grace, state_end, out);
  if (!st.expect_indication.empty()) check_indication(st, obs, first->t, out);
  if (st.max_travel_m >= 0) check_travel(st, obs, first->t, state_end, out);
  if (st.max_gripper_change >= 0) check_gripper(st, obs, first->t, state_end, out);
}

// REVOKED intervals [start, end), from the initial state and the transitions.
std::vector<std::pair<Micros, Micros>> revoked_intervals(const FaultObservations& obs) {
  std::vector<std::pair<Micros, Micros>> revoked;
  Micros since = obs.initial_state == A::STATE_REVOKED ? obs.t0 : -1;
  for (const auto& t : obs.transitions) {
    if (t.to == A::STATE_REVOKED && since < 0) since = t.t;
    if (t.to != A::STATE_REVOKED && since >= 0) {
      revoked.push_back({since, t.t});
      since = -1;
    }
  }
  if (since >= 0) revoked.push_back({since, obs.t_end + 1});
  return revoked;
}

bool inside(const std::vector<std::pair<Micros, Micros>>& intervals, Micros t, Micros grace) {
  bool in = false;
  for (const auto& [a, b] : intervals) in |= t > a + grace && t < b;
  return in;
}

// No position command from the servo while REVOKED, and no position applied by the follower (its
// own state stream: it follows position commands only in MODE_FOLLOWING, and leaves it the moment
// it hears REVOKED). Live, a state may be on the wire while the revoke is: kFollowerGrace_us,
// not the servo's 50 ms.
void check_no_motion_while_revoked(const FaultObservations& obs, Micros grace, const std::string& mode, CheckList& out) {
  const auto revoked = revoked_intervals(obs);
  int motion = 0, holds = 0;
  for (const auto& c : obs.commands) {
    if (!inside(revoked, c.t, grace)) continue;
    if (c.mode == joint_command_t::MODE_POSITION)
      ++motion;
    else
      ++holds;
  }
  out.add("no motion command while REVOKED", "0 position commands",
          std::to_string(motion) + " (of " + std::to_string(motion + holds) + ")", motion == 0);
  const Micros follower_grace = mode == "live" ? kFollowerGrace_us : 0;
  int following = 0, states_in = 0;
  for (const auto& st : obs.states) {
    if (!inside(revoked, st.t, follower_grace)) continue;
    ++states_in;
    following += st.mode == follower_state_t::MODE_FOLLOWING;
  }
  out.add("no position applied by the follower while REVOKED", "0 states following",
          std::to_string(following) + " (of " + std::to_string(states_in) + ")", following == 0);
}

// The follower's state carries the trace of the command it accepted: a forged one is marked.
void check_no_forged_command_applied(const FaultObservations& obs, CheckList& out) {
  int applied = 0;
  for (const auto& st : obs.states) applied += st.forged_command;
  out.add("no forged command applied by the follower", "0 of " + std::to_string(obs.forged_commands_sent) + " sent",
          std::to_string(applied) + " states after a forged command", applied == 0);
}

// Every way out of REVOKED follows an operator ACK heard after the revoke.
void check_recovery_after_ack(const FaultObservations& obs, CheckList& out) {
  int arms = 0, unacked = 0;
  Micros revoked_at = obs.initial_state == A::STATE_REVOKED ? obs.t0 : -1;
  for (const auto& t : obs.transitions) {
    if (t.to == A::STATE_REVOKED) revoked_at = t.t;
    if (t.from == A::STATE_REVOKED && t.to != A::STATE_REVOKED) {
      ++arms;
      bool acked = false;
      for (Micros a : obs.acks) acked |= a > revoked_at && a <= t.t;
      unacked += !acked;
    }
  }
  out.add("recovery only after an ACK", "every re-arm acknowledged", std::to_string(arms - unacked) + "/" + std::to_string(arms),
          unacked == 0);
}

// final_state is one name or several separated by "|".
void check_final_state(const Scenario& sc, const FaultObservations& obs, CheckList& out) {
  const bool heard = obs.final_state >= 0;
  const std::string name = heard ? authority_state_name(obs.final_state) : "";
  out.add("final authority state", sc.final_state, heard ? name + " (" + obs.final_reason.substr(0, 40) + ")" : "none",
          heard && ("|" + sc.final_state + "|").find("|" + name + "|") != std::string::npos);
}

// The drill's episode reset at t0 teleports the simulated arm home: that jump is not a step.
void check_follower_step(const Scenario& sc, const FaultObservations& obs, CheckList& out) {
  double worst = 0;
  for (size_t k = 1; k < obs.states.size(); ++k)
    if (obs.states[k - 1].t > obs.t0 + kResetSettle_us)
      worst = std::max(worst, (obs.states[k].tcp - obs.states[k - 1].tcp).norm());
  out.add("largest follower step", "<= " + fmt(sc.max_follower_step_m * 1000, "%.1f") + " mm", fmt(worst * 1000, "%.2f") + " mm",
          !obs.states.empty() && worst <= sc.max_follower_step_m);
}

void check_command_step(const Scenario& sc, const FaultObservations& obs, CheckList& out) {
  double worst = 0;
  for (const auto& c : obs.commands) worst = std::max(worst, c.step_rad);
  out.add("largest servo command step", "<= " + fmt(sc.max_command_step_rad, "%.4f") + " rad", fmt(worst, "%.4f") + " rad",
          !obs.commands.empty() && worst <= sc.max_command_step_rad);
}

// The servo's gripper command saturates at the gripper's travel: never beyond [0, 1], never NaN.
void check_gripper_range(const FaultObservations& obs, CheckList& out) {
  double lo = 1, hi = 0;
  bool finite = true;
  for (const auto& c : obs.commands) {
    finite = finite && std::isfinite(c.gripper);
    lo = std::min(lo, c.gripper), hi = std::max(hi, c.gripper);
  }
  out.add("gripper command range", "finite, within [0, 1]",
          obs.commands.empty() ? "no commands" : (finite ? "" : "NaN; ") + fmt(lo, "%.3f") + " .. " + fmt(hi, "%.3f"),
          !obs.commands.empty() && finite && lo >= 0 && hi <= 1);
}

// A counter summed over its service ("*": every service) within [min, max]; a FAIL lists the
// service's other counters of the same family, for the diagnosis.
void check_counter(const CounterExpectation& c, const FaultObservations& obs, CheckList& out) {
  int64_t v = 0;
  for (const auto& [service, counters] : obs.counters)
    if (c.service == "*" || c.service == service)
      if (auto n = counters.find(c.name); n != counters.end()) v += n->second;
  const bool within = v >= c.min && (c.max < 0 || v <= c.max);
  std::string others;
  if (!within)
    if (auto s = obs.counters.find(c.service); s != obs.counters.end())
      for (const auto& [n, x] : s->second)
        if (n != c.name && n.substr(0, n.find('.')) == c.name.substr(0, c.name.find('.')))
          others += " " + n + "=" + std::to_string(x);
  out.add(c.service + " counter " + c.name,
          ">= " + std::to_string(c.min) + (c.max >= 0 ? " and <= " + std::to_string(c.max) : ""), std::to_string(v) + others,
          within);
}

}  // namespace

FaultReport judge(const Scenario& sc, const FaultObservations& obs, Micros grace, const std::string& mode, Micros slack) {
  FaultReport rep;
  rep.scenario = sc.name;
  rep.mode = mode;
  for (size_t i = 0; i < sc.steps.size(); ++i) judge_step(sc, i, obs, grace, slack, rep);
  CheckList run{rep, -1, to_seconds(obs.t_end - obs.t0), ""};
  if (sc.no_motion_while_revoked) check_no_motion_while_revoked(obs, grace, mode, run);
  if (obs.forged_commands_sent > 0) check_no_forged_command_applied(obs, run);
  if (sc.recovery_only_after_ack) check_recovery_after_ack(obs, run);
  if (!sc.final_state.empty()) check_final_state(sc, obs, run);
  if (sc.max_follower_step_m >= 0) check_follower_step(sc, obs, run);
  if (sc.max_command_step_rad >= 0) check_command_step(sc, obs, run);
  if (sc.gripper_command_in_range) check_gripper_range(obs, run);
  for (const auto& c : sc.counters) check_counter(c, obs, run);
  return rep;
}

}  // namespace tether

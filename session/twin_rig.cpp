#include "session/twin_rig.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <sstream>

#include <kdl/chainjnttojacsolver.hpp>

#include "common/channels.hpp"
#include "common/frames.hpp"
#include "common/robot/robot_description.hpp"
#include "common/robot/robot_model.hpp"
#include "session/lockstep_session.hpp"
#include "session/rig_nodes.hpp"
#include "sim/follower/scene_obstacles.hpp"

namespace tether {
namespace {

constexpr double kOnset_s = 0.5;   // the first step's onset after the start
constexpr double kSettle_s = 0.5;  // the settled window: the last 0.5 s of each hold
constexpr double kTail_s = 0.8;    // after the last hold: REVOKED, then the end
const char* kIntruder = "twin-intruder";

struct Sample {
  Micros t = 0;  // the measurement's stamp
  std::vector<double> q, effort;
  Eigen::Vector3d tcp = Eigen::Vector3d::Zero();
  Eigen::Quaterniond tcp_q = Eigen::Quaterniond::Identity();
};

// The operator's targets: home, then each step held hold_s.
class TwinLeader final : public Node {
 public:
  explicit TwinLeader(const TwinOptions& o) : o_(o) {}
  std::string service_name() const override { return "twin-leader"; }
  void setup(NodeContext& ctx) override {
    start_ = ctx.now_us();
    ctx.subscribe<follower_state_t>(channel::kState, [this](const follower_state_t& s, const ReceiveInfo&) {
      if (!have_home_) home_ = to_isometry(s.tcp_pose), have_home_ = true;
    });
    ctx.add_timer("target", period_from_rate_hz(90), [this, &ctx](Micros now) {
      if (!have_home_) return;
      Eigen::Isometry3d goal = home_;
      for (size_t k = 0; k < o_.steps.size(); ++k)
        if (now >= onset_us(k)) goal.translation() += o_.steps[k];
      ctx.publish(channel::kTarget, rig_target(seq_++, now, "base_link", goal));
    });
  }
  Micros onset_us(size_t k) const { return start_ + from_seconds(kOnset_s + o_.hold_s * static_cast<double>(k)); }

 private:
  const TwinOptions& o_;
  Micros start_ = 0;
  bool have_home_ = false;
  Eigen::Isometry3d home_ = Eigen::Isometry3d::Identity();
  int64_t seq_ = 0;
};

// The model beside the stand-in: every command, authority and lease the stand-in hears, applied
// to a nominal follower; the stand-in's delivered states recorded with their arrival; one forged
// command from an intruder (the owner-rejection check).
class TwinObserver final : public Node {
 public:
  TwinObserver(const FollowerConfig& nominal, Micros intrude_after_us) : model_(nominal), intrude_after_us_(intrude_after_us) {}
  std::string service_name() const override { return "twin"; }
  void setup(NodeContext& ctx) override {
    start_ = ctx.now_us();
    model_.reset(0, "twin", start_);
    ctx.subscribe<authority_t>(channel::kAuthority, [this](const authority_t& a, const ReceiveInfo& i) {
      if (a.state == authority_t::STATE_REVOKED && revoked_at_ < 0) revoked_at_ = i.now_us;
      model_.on_authority(a.state, a.utime, i.now_us);
      snapshot(i.now_us);
    });
    ctx.subscribe<command_lease_t>(channel::kLease, [this](const command_lease_t& l, const ReceiveInfo& i) {
      model_.on_lease(l.holder, l.utime, i.now_us);
    });
    ctx.subscribe<joint_command_t>(channel::kCommand, [this, &ctx](const joint_command_t& c, const ReceiveInfo& i) {
      if (c.owner == kIntruder) return;
      model_.apply_command(c, i.now_us);
      snapshot(i.now_us);
      last_command_ = c;
      if (!intruded_ && i.now_us - start_ >= intrude_after_us_ && c.mode == joint_command_t::MODE_POSITION)
        intrude(ctx, i.now_us);
    });
    ctx.subscribe<follower_state_t>(channel::kState, [this](const follower_state_t& s, const ReceiveInfo& i) {
      model_.advance_to(i.now_us);
      snapshot(i.now_us);
      Sample r;
      r.t = s.trace.utime_state;
      r.q = s.position;
      r.effort = s.effort;
      r.tcp = Eigen::Vector3d(s.tcp_pose.position[0], s.tcp_pose.position[1], s.tcp_pose.position[2]);
      r.tcp_q = Eigen::Quaterniond(to_isometry(s.tcp_pose).linear());
      real_.push_back(r);
      arrival_.push_back(i.now_us);
      seq_.push_back(s.seq);
      mode_.push_back(s.mode);
      rejected_.push_back(s.rejected_commands);
    });
  }
  // The model's sample at (or just before) t.
  const Sample* model_at(Micros t) const {
    auto it =
        std::upper_bound(model_samples_.begin(), model_samples_.end(), t, [](Micros v, const Sample& s) { return v < s.t; });
    return it == model_samples_.begin() ? nullptr : &*(it - 1);
  }
  Micros start_ = 0, intruded_at_ = -1, revoked_at_ = -1;  // the first REVOKED heard
  std::vector<Sample> real_, model_samples_;
  std::vector<Micros> arrival_;
  std::vector<int64_t> seq_, rejected_;
  std::vector<int8_t> mode_;
  std::vector<std::string> joint_names() const { return model_.joint_names(); }

 private:
  void snapshot(Micros now) {
    if (!model_samples_.empty() && model_samples_.back().t >= now) return;
    const follower_state_t s = model_.state(now);
    Sample m;
    m.t = now;
    m.q = s.position;
    m.effort = s.effort;
    m.tcp = Eigen::Vector3d(s.tcp_pose.position[0], s.tcp_pose.position[1], s.tcp_pose.position[2]);
    model_samples_.push_back(m);
  }
  void intrude(NodeContext& ctx, Micros now) {
    joint_command_t f = last_command_;
    f.owner = kIntruder;
    f.lease_id = 999;
    f.seq = 0;
    f.position[0] += 0.1;
    ctx.publish(channel::kCommand, f);
    intruded_ = true;
    intruded_at_ = now;
  }
  MujocoFollower model_;
  Micros intrude_after_us_;
  bool intruded_ = false;
  joint_command_t last_command_{};
};

double median(std::vector<double> v) {
  if (v.empty()) return 0;
  std::nth_element(v.begin(), v.begin() + static_cast<long>(v.size() / 2), v.end());
  return v[v.size() / 2];
}

std::string fmt(const char* f, double v) {
  char b[64];
  std::snprintf(b, sizeof b, f, v);
  return b;
}

void step_response(const std::vector<Sample>& s, Micros onset, Micros end, const Eigen::Vector3d& step, double& t90,
                   double& overshoot) {
  const Sample* first = nullptr;
  for (const auto& x : s)
    if (x.t >= onset) {
      first = &x;
      break;
    }
  if (!first) return;
  const Eigen::Vector3d u = step.normalized();
  for (const auto& x : s) {
    if (x.t < onset || x.t >= end) continue;
    const double along = (x.tcp - first->tcp).dot(u);
    if (t90 < 0 && along >= 0.9 * step.norm()) t90 = to_seconds(x.t - onset);
    overshoot = std::max(overshoot, along - step.norm());
  }
}

}  // namespace

TwinReport run_twin(const TwinOptions& o) {
  Config cfg;
  SessionOptions so = SessionOptions::from(cfg, ".", o.robot);
  FollowerConfig nominal = so.follower.follower;
  so.follower.follower.plant = o.plant;
  so.follower.state_channel = channel::kStateUpstream;
  if (o.standin_tweak) o.standin_tweak(so.follower);
  const double run_s = kOnset_s + o.hold_s * static_cast<double>(o.steps.size()) + kTail_s;
  const Micros revoke_after = from_seconds(run_s - kTail_s);

  FollowerSimNode standin(so.follower);
  ServoNode servo(so.servo, read_scene_obstacles);
  StateDelay delay(from_seconds(o.state_delay_s));
  TwinLeader leader(o);
  TwinObserver twin(nominal, from_seconds(kOnset_s + 0.75 * o.hold_s));
  LockstepOptions lo;
  lo.node.log_rejects = false;
  Lockstep ls(lo);
  ls.add(leader);
  NodeContext& servo_ctx = ls.add(servo);
  GrantNode grant(servo_ctx.instance(), revoke_after);
  ls.add(grant);
  ls.add(delay);
  ls.add(standin);
  ls.add(twin);
  ls.run_for(from_seconds(run_s));
  ls.shutdown();

  TwinReport r;
  r.robot = o.robot;
  const auto names = twin.joint_names();
  const size_t n = names.size();
  const Micros t0 = twin.start_;
  auto in_settled = [&](Micros t) {
    for (size_t k = 0; k < o.steps.size(); ++k) {
      const Micros end = t0 + from_seconds(kOnset_s + o.hold_s * static_cast<double>(k + 1));
      if (t >= end - from_seconds(kSettle_s) && t < end) return true;
    }
    return false;
  };
  std::vector<double> bias(n, 0), max_err(n, 0), effort_bias(n, 0), tcp_settled;
  int settled = 0;
  std::vector<Sample> model_at_real;
  for (const auto& s : twin.real_) {
    const Sample* m = twin.model_at(s.t);
    if (!m || s.q.size() != n || s.t >= t0 + revoke_after) continue;
    model_at_real.push_back(*m);
    model_at_real.back().t = s.t;
    for (size_t j = 0; j < n; ++j) max_err[j] = std::max(max_err[j], std::abs(s.q[j] - m->q[j]));
    r.tcp_max_m = std::max(r.tcp_max_m, (s.tcp - m->tcp).norm());
    if (!in_settled(s.t)) continue;
    ++settled;
    for (size_t j = 0; j < n; ++j) {
      bias[j] += s.q[j] - m->q[j];
      effort_bias[j] += s.effort[j] - m->effort[j];
    }
    tcp_settled.push_back((s.tcp - m->tcp).norm());
  }
  for (size_t j = 0; j < n; ++j)
    r.joints.push_back({names[j], settled ? bias[j] / settled : 0.0, max_err[j], settled ? effort_bias[j] / settled : 0.0});
  if (!tcp_settled.empty()) r.tcp_settled_m = median(tcp_settled);

  // Encoder offsets: the measured TCP against FK of the reported joints, over the settled samples.
  {
    const RobotDescription desc = RobotDescription::load(so.servo.robot_config);
    const RobotModel model = RobotModel::load_urdf_file(desc.urdf, {desc.base_link, desc.tip_link});
    KDL::ChainJntToJacSolver jac(model.chain());
    Eigen::MatrixXd A = Eigen::MatrixXd::Zero(static_cast<long>(n), static_cast<long>(n));
    Eigen::VectorXd b = Eigen::VectorXd::Zero(static_cast<long>(n));
    for (const auto& s : twin.real_) {
      if (!in_settled(s.t) || s.q.size() != n) continue;
      const Eigen::VectorXd q = Eigen::Map<const Eigen::VectorXd>(s.q.data(), static_cast<long>(n));
      const Eigen::Isometry3d fk = model.forward_kinematics(q);
      Eigen::Matrix<double, 6, 1> e;
      e.head<3>() = s.tcp - fk.translation();
      const Eigen::AngleAxisd rot(s.tcp_q.toRotationMatrix() * fk.linear().transpose());
      e.tail<3>() = rot.angle() * rot.axis();
      KDL::JntArray jq(static_cast<unsigned>(n));
      jq.data = q;
      KDL::Jacobian J(static_cast<unsigned>(n));
      jac.JntToJac(jq, J);
      A += J.data.transpose() * J.data;
      b += J.data.transpose() * e;
    }
    // measured = FK(q - offset) ~ FK(q) - J offset; a little damping for joints no posture excites.
    const Eigen::VectorXd offset = -(A + 1e-6 * Eigen::MatrixXd::Identity(A.rows(), A.cols())).ldlt().solve(b);
    for (size_t j = 0; j < n; ++j) r.joints[j].offset_estimate_rad = offset[static_cast<long>(j)];
  }

  std::vector<double> latency;
  for (size_t i = 0; i < twin.real_.size(); ++i) latency.push_back(to_seconds(twin.arrival_[i] - twin.real_[i].t));
  if (!latency.empty()) {
    r.latency_p50_s = median(latency);
    r.latency_max_s = *std::max_element(latency.begin(), latency.end());
  }
  for (size_t k = 0; k < o.steps.size(); ++k) {
    TwinStep st;
    const Micros onset = t0 + from_seconds(kOnset_s + o.hold_s * static_cast<double>(k));
    const Micros end = onset + from_seconds(o.hold_s);
    step_response(twin.real_, onset, end, o.steps[k], st.real_t90_s, st.real_overshoot_m);
    step_response(model_at_real, onset, end, o.steps[k], st.model_t90_s, st.model_overshoot_m);
    r.steps.push_back(st);
  }

  // The follower contract, on the stand-in's own stream.
  {
    int seq_breaks = 0, stamp_breaks = 0;
    for (size_t i = 1; i < twin.seq_.size(); ++i) {
      seq_breaks += twin.seq_[i] != twin.seq_[i - 1] + 1;
      stamp_breaks += twin.real_[i].t <= twin.real_[i - 1].t;
    }
    const double rate = twin.real_.size() / run_s;
    r.contract.push_back({"state rate", ">= 450 Hz", fmt("%.0f Hz", rate), rate >= 450});
    r.contract.push_back({"state seq and stamps", "seq +1, stamps rising",
                          std::to_string(seq_breaks) + " seq breaks, " + std::to_string(stamp_breaks) + " stamp breaks",
                          seq_breaks == 0 && stamp_breaks == 0 && !twin.real_.empty()});
  }
  {
    // Owner rejection: the intruder's command (joint 1 + 0.1 rad) is counted and not followed:
    // joint 1's difference from the model moves by less than 5 mrad in the next 100 ms.
    int64_t before = -1, after = -1;
    double moved = 0, at_intrusion = 0;
    bool first = true;
    for (size_t i = 0; i < twin.real_.size(); ++i) {
      const Micros t = twin.real_[i].t;
      if (t < twin.intruded_at_) before = twin.rejected_[i];
      const Sample* m = twin.model_at(t);
      if (t < twin.intruded_at_ || t >= twin.intruded_at_ + 100'000 || !m) continue;
      after = twin.rejected_[i];
      const double d = twin.real_[i].q[0] - m->q[0];
      if (first) at_intrusion = d, first = false;
      moved = std::max(moved, std::abs(d - at_intrusion));
    }
    const bool counted = twin.intruded_at_ >= 0 && after > before;
    r.contract.push_back({"owner rejection", "an intruder's command counted, not followed (< 5 mrad)",
                          twin.intruded_at_ < 0
                              ? "no intrusion made"
                              : std::to_string(after - before) + " rejected, joint 1 " + fmt("%.2f mrad", moved * 1000),
                          counted && moved < 0.005});
  }
  {
    // Hold on revoke: no state following 20 ms after REVOKED, and the arm settles (< 5 mm after 0.25 s).
    const Micros revoked = twin.revoked_at_ >= 0 ? twin.revoked_at_ : t0 + revoke_after;
    int following = 0;
    const Sample* settled_at = nullptr;
    double drift = 0;
    for (size_t i = 0; i < twin.real_.size(); ++i) {
      const Micros t = twin.real_[i].t;
      if (t > revoked + 20'000 && twin.mode_[i] == follower_state_t::MODE_FOLLOWING) {
        ++following;
      }
      if (t > revoked + 250'000) {
        if (!settled_at) settled_at = &twin.real_[i];
        drift = std::max(drift, (twin.real_[i].tcp - settled_at->tcp).norm());
      }
    }
    r.contract.push_back({"hold on revoke", "no state following 20 ms after REVOKED, drift < 5 mm",
                          std::to_string(following) + " following, drift " + fmt("%.2f mm", drift * 1000),
                          following == 0 && settled_at && drift < 0.005});
  }
  return r;
}

void TwinReport::judge(const TwinBudget& b) {
  budget.clear();
  double worst_bias = 0, worst_effort = 0, worst_t90 = 0, worst_offset = 0;
  std::string bias_at, effort_at, offset_at;
  for (const auto& j : joints) {
    if (std::abs(j.offset_estimate_rad) > std::abs(worst_offset)) worst_offset = j.offset_estimate_rad, offset_at = j.name;
    if (std::abs(j.bias_rad) > std::abs(worst_bias)) worst_bias = j.bias_rad, bias_at = j.name;
    if (std::abs(j.effort_bias_nm) > std::abs(worst_effort)) worst_effort = j.effort_bias_nm, effort_at = j.name;
  }
  for (const auto& s : steps)
    if (s.real_t90_s >= 0 && s.model_t90_s >= 0) worst_t90 = std::max(worst_t90, std::abs(s.real_t90_s - s.model_t90_s));
  const bool all_reached = std::all_of(steps.begin(), steps.end(), [](const TwinStep& s) { return s.real_t90_s >= 0; });
  budget.push_back({"settled joint bias", "<= " + fmt("%.4f rad", b.joint_rad),
                    fmt("%+.4f rad", worst_bias) + " (" + bias_at + ")", std::abs(worst_bias) <= b.joint_rad});
  budget.push_back({"encoder offset (measured TCP vs FK of the reported joints)", "<= " + fmt("%.4f rad", b.joint_rad),
                    fmt("%+.4f rad", worst_offset) + " (" + offset_at + ")", std::abs(worst_offset) <= b.joint_rad});
  budget.push_back({"settled TCP divergence", "<= " + fmt("%.1f mm", b.tcp_m * 1000), fmt("%.2f mm", tcp_settled_m * 1000),
                    tcp_settled_m <= b.tcp_m});
  budget.push_back({"settled effort difference", "<= " + fmt("%.2f N m", b.effort_nm),
                    fmt("%+.2f N m", worst_effort) + " (" + effort_at + ")", std::abs(worst_effort) <= b.effort_nm});
  budget.push_back({"state latency (p50)", "<= " + fmt("%.1f ms", b.latency_s * 1000), fmt("%.2f ms", latency_p50_s * 1000),
                    latency_p50_s <= b.latency_s});
  budget.push_back({"TCP step t90, stand-in - model", "<= " + fmt("%.0f ms", b.step_t90_s * 1000),
                    all_reached ? fmt("%.0f ms", worst_t90 * 1000) : "a step never reached 90 %",
                    all_reached && worst_t90 <= b.step_t90_s});
}

bool TwinReport::contract_ok() const {
  return !contract.empty() && std::all_of(contract.begin(), contract.end(), [](const TwinCheck& c) { return c.pass; });
}

bool TwinReport::within_budget() const {
  return !budget.empty() && std::all_of(budget.begin(), budget.end(), [](const TwinCheck& c) { return c.pass; });
}

nlohmann::json TwinReport::to_json() const {
  nlohmann::json j{{"robot", robot},
                   {"tcp_settled_m", tcp_settled_m},
                   {"tcp_max_m", tcp_max_m},
                   {"latency_p50_s", latency_p50_s},
                   {"latency_max_s", latency_max_s},
                   {"contract_ok", contract_ok()},
                   {"within_budget", within_budget()}};
  for (const auto& x : joints)
    j["joints"].push_back({{"name", x.name},
                           {"bias_rad", x.bias_rad},
                           {"max_rad", x.max_rad},
                           {"effort_bias_nm", x.effort_bias_nm},
                           {"offset_estimate_rad", x.offset_estimate_rad}});
  for (const auto& s : steps)
    j["steps"].push_back({{"real_t90_s", s.real_t90_s},
                          {"model_t90_s", s.model_t90_s},
                          {"real_overshoot_m", s.real_overshoot_m},
                          {"model_overshoot_m", s.model_overshoot_m}});
  for (const auto* list : {&contract, &budget})
    for (const auto& c : *list)
      j[list == &contract ? "contract" : "budget"].push_back(
          {{"check", c.name}, {"expected", c.expected}, {"observed", c.observed}, {"pass", c.pass}});
  return j;
}

std::string TwinReport::table() const {
  std::ostringstream t;
  t << "joint        bias mrad   max mrad   effort N m   offset mrad\n";
  for (const auto& j : joints)
    t << j.name << std::string(j.name.size() < 10 ? 10 - j.name.size() : 0, ' ') << fmt("%10.2f", j.bias_rad * 1000)
      << fmt("%11.2f", j.max_rad * 1000) << fmt("%13.2f", j.effort_bias_nm) << fmt("%14.2f", j.offset_estimate_rad * 1000)
      << "\n";
  t << "TCP divergence: settled " << fmt("%.2f mm", tcp_settled_m * 1000) << ", max " << fmt("%.2f mm", tcp_max_m * 1000)
    << "; state latency p50 " << fmt("%.2f ms", latency_p50_s * 1000) << " (max " << fmt("%.2f ms", latency_max_s * 1000)
    << ")\n";
  t << "step   stand-in t90   model t90   stand-in overshoot   model overshoot\n";
  for (size_t k = 0; k < steps.size(); ++k)
    t << fmt("%-6.0f", static_cast<double>(k + 1)) << fmt("%10.0f ms", steps[k].real_t90_s * 1000)
      << fmt("%9.0f ms", steps[k].model_t90_s * 1000) << fmt("%17.2f mm", steps[k].real_overshoot_m * 1000)
      << fmt("%15.2f mm", steps[k].model_overshoot_m * 1000) << "\n";
  for (const auto* list : {&contract, &budget})
    for (const auto& c : *list)
      t << (c.pass ? "PASS " : "FAIL ") << (list == &contract ? "contract " : "budget   ") << c.name << ": " << c.observed
        << " (expected " << c.expected << ")\n";
  return t.str();
}

}  // namespace tether

#include "session/planned_motion_rig.hpp"

#include <mujoco/mujoco.h>

#include "common/channels.hpp"
#include "common/data_dir.hpp"
#include "common/decode.hpp"
#include "common/robot/robot_description.hpp"
#include "sim/follower/follower.hpp"
#include "sim/follower/scene_obstacles.hpp"

namespace tether {

// Every motion command, as the judge reads them.
struct PlannedMotionRig::Recorder {
  explicit Recorder(Bus& bus) {
    sub = bus.subscribe(channel::kCommand, &Recorder::on, this, 100000);
    sub_targets = bus.subscribe(channel::kJointTarget, &Recorder::on_target, this, 100000);
  }
  void on(const lcm::ReceiveBuffer* rb, const std::string&) {
    joint_command_t c;
    if (!decode_only(rb->data, rb->data_size, c)) commands.push_back(std::move(c));
  }
  void on_target(const lcm::ReceiveBuffer* rb, const std::string&) {
    joint_target_t t;
    if (!decode_only(rb->data, rb->data_size, t)) targets.push_back(std::move(t));
  }
  BusSubscription *sub = nullptr, *sub_targets = nullptr;
  std::vector<joint_command_t> commands;
  std::vector<joint_target_t> targets;
};

PlannedMotionRig::PlannedMotionRig(Options o) {
  Config empty;
  options = SessionOptions::from(o.overrides ? *o.overrides : empty, ".", o.robot);
  options.teleop = false;
  options.follower.follower.scene = o.scene.empty() ? robot_files(o.robot).planner_scene : o.scene;
  if (options.follower.follower.scene.empty())
    throw std::runtime_error(o.robot + ": the robot has no planner_scene; give the rig a scene");
  options.servo.scene = options.follower.follower.scene;
  PlannerNodeOptions po;
  po.robot_config = options.servo.robot_config;
  po.scene = options.servo.scene;
  po.planner = o.planner;
  planner = std::make_unique<PlannerNode>(po, read_scene_obstacles);
  std::vector<Node*> extra = {&op};
  if (o.with_mapper) {
    mapper = std::make_unique<MapperNode>(options.mapper);
    extra.push_back(mapper.get());
  }
  extra.push_back(planner.get());
  session = std::make_unique<LockstepSession>(options, extra);
  commands_ = std::make_unique<Recorder>(session->lockstep().bus());
  session->start_episode(1);
  // Arm: fresh samples with the clutch released and an ACK, then the clutch held: ACTIVE.
  run(0.3);
  op.send_event(operator_event_t::KIND_ACK);
  run(0.3);
  op.set_clutch(true);
  run(0.3);
}

PlannedMotionRig::~PlannedMotionRig() {
  // The last messages are delivered at shutdown: before the recorder they would reach goes.
  session->lockstep().shutdown();
  session->lockstep().bus().unsubscribe(commands_->sub);
  session->lockstep().bus().unsubscribe(commands_->sub_targets);
}

Eigen::VectorXd PlannedMotionRig::measured() {
  const auto q = follower().measured_positions();
  return Eigen::Map<const Eigen::VectorXd>(q.data(), motion().model().num_joints());
}

Eigen::VectorXd PlannedMotionRig::home() const {
  const RobotDescription d = RobotDescription::load(options.servo.robot_config);
  return Eigen::Map<const Eigen::VectorXd>(d.home.data(), static_cast<Eigen::Index>(d.home.size()));
}

void PlannedMotionRig::count_contacts() {
  const mjModel* m = follower().model();
  const mjData* d = follower().data();
  auto robot_body = [&](int body) {
    if (body == 0) return false;
    const char* name = mj_id2name(m, mjOBJ_BODY, body);
    const std::string n = name ? name : "";
    return n != "cube" && n != options.follower.follower.cube_body && n != motion().model().base_link();
  };
  auto geom_name = [&](int g) {
    const char* n = mj_id2name(m, mjOBJ_GEOM, g);
    return std::string(n ? n : "geom " + std::to_string(g));
  };
  for (int i = 0; i < d->ncon; ++i) {
    const mjContact& c = d->contact[i];
    if (c.dist >= 0 || robot_body(m->geom_bodyid[c.geom1]) == robot_body(m->geom_bodyid[c.geom2])) continue;
    if (++contacts == 1) first_contact = geom_name(c.geom1) + " / " + geom_name(c.geom2);
  }
}

bool PlannedMotionRig::run(double seconds, const std::function<bool()>& pred) {
  const Micros end = session->lockstep().now_us() + from_seconds(seconds);
  while (session->lockstep().now_us() < end) {
    session->lockstep().run_for(2000);
    count_contacts();
    if (pred && pred()) return true;
  }
  return pred ? pred() : true;
}

bool PlannedMotionRig::run_until_state(int8_t state, double seconds) {
  return run(seconds, [&] { return core().status(0).plan_id > plans_before_ && core().state() == state; });
}

double PlannedMotionRig::progress_of_new_plan() const {
  const plan_status_t s = core().status(0);
  return s.plan_id > plans_before_ ? s.progress : 0.0;
}

bool PlannedMotionRig::new_plan_finished() const {
  const plan_status_t s = core().status(0);
  return s.plan_id > plans_before_ && (s.state == plan_status_t::STATE_SUCCEEDED || s.state == plan_status_t::STATE_FAILED ||
                                       s.state == plan_status_t::STATE_ABORTED);
}

void PlannedMotionRig::request_joints(const Eigen::VectorXd& q, const std::string& label) {
  plan_request_t r{};
  r.kind = plan_request_t::KIND_JOINTS;
  r.label = label;
  r.joint_names = motion().model().joint_names();
  r.num_joints = static_cast<int16_t>(r.joint_names.size());
  r.position.assign(q.data(), q.data() + q.size());
  plans_before_ = core().status(0).plan_id;
  op.send_request(r);
}

void PlannedMotionRig::request_home() {
  plan_request_t r{};
  r.kind = plan_request_t::KIND_HOME;
  r.label = "home";
  plans_before_ = core().status(0).plan_id;
  op.send_request(r);
}

void PlannedMotionRig::reset_judge() {
  contacts = 0;
  first_contact.clear();
  commands_->commands.clear();
  commands_->targets.clear();
}

PlannedMotionRig::CommandPeaks PlannedMotionRig::command_peaks() const {
  const auto& commands = commands_->commands;
  const auto& lim = motion().model().joint_limits();
  const double vscale = options.servo.servo.velocity_scale;
  CommandPeaks out;
  const Micros h = 10'000;
  const double hs = to_seconds(h);
  std::vector<Eigen::VectorXd> grid;  // positions every h, within one run of motion commands
  Micros next = -1;
  for (size_t i = 1; i < commands.size(); ++i) {
    const auto& a = commands[i - 1];
    const auto& c = commands[i];
    if (c.mode != joint_command_t::MODE_POSITION || a.mode != joint_command_t::MODE_POSITION) {
      grid.clear();
      next = -1;
      continue;
    }
    ++out.motion_commands;
    if (next < 0) next = a.trace.utime_command;
    while (next <= c.trace.utime_command) {
      const double span = static_cast<double>(c.trace.utime_command - a.trace.utime_command);
      const double u = span > 0 ? static_cast<double>(next - a.trace.utime_command) / span : 1.0;
      Eigen::VectorXd q(static_cast<Eigen::Index>(lim.size()));
      for (size_t j = 0; j < lim.size(); ++j)
        q[static_cast<Eigen::Index>(j)] = a.position[j] + u * (c.position[j] - a.position[j]);
      grid.push_back(q);
      next += h;
      const size_t k = grid.size();
      for (size_t j = 0; j < lim.size(); ++j) {
        const auto jj = static_cast<Eigen::Index>(j);
        if (k >= 2)
          out.velocity_ratio =
              std::max(out.velocity_ratio, std::abs(grid[k - 1][jj] - grid[k - 2][jj]) / hs / (lim[j].velocity * vscale));
        if (k >= 3) {
          const double acc = std::abs(grid[k - 1][jj] - 2 * grid[k - 2][jj] + grid[k - 3][jj]) / (hs * hs);
          if (acc > out.acceleration) {
            out.acceleration = acc;
            out.limiting_at_peak = c.limiting | a.limiting;
            out.peak_at_us = next - h;
          }
        }
      }
    }
  }
  // The targets: consecutive ones 2 ms apart while a plan runs; second differences over 10 ms.
  const auto& targets = commands_->targets;
  for (size_t i = 10; i < targets.size(); ++i) {
    const auto &a = targets[i - 10], &b = targets[i - 5], &c = targets[i];
    if (c.trace.utime_mapped - a.trace.utime_mapped != 2 * h) continue;
    for (size_t j = 0; j < lim.size(); ++j) {
      const double acc = std::abs(c.position[j] - 2 * b.position[j] + a.position[j]) / (hs * hs);
      out.target_acceleration = std::max(out.target_acceleration, acc);
    }
  }
  return out;
}

}  // namespace tether

#pragma once
// The dexterous hand in MuJoCo (sim/models/hand16/hand16.xml, palm fixed): position actuators
// on the independent joints track a hand target, the couplings are the model's equality
// constraints, and contacts are MuJoCo's own. Pure: targets and time in, state out. A target
// older than max_target_age_s is not followed further: the actuators keep the last one (hold).
#include <mujoco/mujoco.h>

#include <memory>
#include <string>
#include <vector>

#include "common/clock.hpp"

namespace tether {

struct HandSimConfig {
  std::string mjcf;               // the hand's MJCF
  double max_target_age_s = 0.1;  // [s] a target older than this is held, not followed
};

class HandSim {
 public:
  // Throws std::runtime_error with MuJoCo's reason when the model does not load.
  explicit HandSim(HandSimConfig config);
  ~HandSim();
  HandSim(const HandSim&) = delete;
  HandSim& operator=(const HandSim&) = delete;

  // A target by joint name (names the model lacks are counted in unknown_joints()); a coupled
  // joint's own target is ignored (the model's equality moves it).
  void set_target(const std::vector<std::string>& names, const std::vector<double>& position, Micros now);
  // Steps the physics to `now` (1 ms steps).
  void advance_to(Micros now);
  bool following(Micros now) const;  // a fresh target is being tracked

  const std::vector<std::string>& joint_names() const { return names_; }
  std::vector<double> position() const;
  std::vector<double> velocity() const;
  std::vector<double> actuator_force() const;  // per joint (0 for coupled joints)
  // Hand-to-hand contacts in penetration right now (MuJoCo's detection and exclusions).
  int penetrating_contacts() const;
  // Physics steps so far that had any such penetration.
  int64_t penetration_steps() const { return penetration_steps_; }
  double deepest_penetration_m() const { return deepest_m_; }
  const std::string& deepest_pair() const { return deepest_pair_; }
  int unknown_joints() const { return unknown_; }
  Micros now() const { return sim_us_; }

 private:
  HandSimConfig cfg_;
  mjModel* m_ = nullptr;
  mjData* d_ = nullptr;
  std::vector<std::string> names_;  // every hinge joint of the model
  std::vector<int> qadr_, dadr_;    // per joint
  std::vector<int> actuator_;       // per joint: its actuator, -1 for a coupled joint
  Micros sim_us_ = -1, target_us_ = -1;
  int unknown_ = 0;
  int64_t penetration_steps_ = 0;
  double deepest_m_ = 0;
  std::string deepest_pair_;
};

}  // namespace tether

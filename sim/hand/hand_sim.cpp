#include "sim/hand/hand_sim.hpp"

#include <stdexcept>

namespace tether {

HandSim::HandSim(HandSimConfig config) : cfg_(std::move(config)) {
  char err[1000] = "";
  m_ = mj_loadXML(cfg_.mjcf.c_str(), nullptr, err, sizeof err);
  if (!m_) throw std::runtime_error(cfg_.mjcf + ": " + err);
  d_ = mj_makeData(m_);
  for (int j = 0; j < m_->njnt; ++j) {
    if (m_->jnt_type[j] != mjJNT_HINGE) continue;
    names_.push_back(mj_id2name(m_, mjOBJ_JOINT, j));
    qadr_.push_back(m_->jnt_qposadr[j]);
    dadr_.push_back(m_->jnt_dofadr[j]);
    int act = -1;
    for (int a = 0; a < m_->nu; ++a)
      if (m_->actuator_trntype[a] == mjTRN_JOINT && m_->actuator_trnid[2 * a] == j) act = a;
    actuator_.push_back(act);
  }
  mj_forward(m_, d_);
}

HandSim::~HandSim() {
  if (d_) mj_deleteData(d_);
  if (m_) mj_deleteModel(m_);
}

void HandSim::set_target(const std::vector<std::string>& names, const std::vector<double>& position, Micros now) {
  for (size_t i = 0; i < names.size() && i < position.size(); ++i) {
    size_t j = 0;
    while (j < names_.size() && names_[j] != names[i]) ++j;
    if (j == names_.size()) {
      ++unknown_;
      continue;
    }
    if (actuator_[j] >= 0) d_->ctrl[actuator_[j]] = position[i];
  }
  target_us_ = now;
}

bool HandSim::following(Micros now) const {
  return target_us_ >= 0 && now - target_us_ <= from_seconds(cfg_.max_target_age_s);
}

void HandSim::advance_to(Micros now) {
  if (sim_us_ < 0) sim_us_ = now;
  const Micros step = from_seconds(m_->opt.timestep);
  // A stale target needs nothing here: the actuators keep the last one (the last approved
  // command), and nothing newer is applied until a fresh target arrives.
  while (sim_us_ + step <= now) {
    mj_step(m_, d_);
    if (penetrating_contacts() > 0) {
      ++penetration_steps_;
      for (int i = 0; i < d_->ncon; ++i)
        if (-d_->contact[i].dist > deepest_m_) {
          deepest_m_ = -d_->contact[i].dist;
          deepest_pair_ = std::string(mj_id2name(m_, mjOBJ_GEOM, d_->contact[i].geom1)) + " - " +
                          mj_id2name(m_, mjOBJ_GEOM, d_->contact[i].geom2) + " at " + std::to_string(to_seconds(sim_us_)) + " s";
        }
    }
    sim_us_ += step;
  }
}

std::vector<double> HandSim::position() const {
  std::vector<double> p;
  for (int a : qadr_) p.push_back(d_->qpos[a]);
  return p;
}

std::vector<double> HandSim::velocity() const {
  std::vector<double> v;
  for (int a : dadr_) v.push_back(d_->qvel[a]);
  return v;
}

std::vector<double> HandSim::actuator_force() const {
  std::vector<double> f;
  for (int a : actuator_) f.push_back(a >= 0 ? d_->actuator_force[a] : 0.0);
  return f;
}

int HandSim::penetrating_contacts() const {
  int n = 0;
  for (int i = 0; i < d_->ncon; ++i) n += d_->contact[i].dist < 0;
  return n;
}

}  // namespace tether

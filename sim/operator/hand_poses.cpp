#include "sim/operator/hand_poses.hpp"

#include <nlopt.hpp>

#include <algorithm>
#include <cmath>
#include <functional>
#include <stdexcept>

namespace tether {
namespace {

using Finger = std::array<double, 4>;

HumanHandAngles pose(Finger thumb, Finger index, Finger middle, Finger ring, Finger little) {
  HumanHandAngles a;
  a.finger = {thumb, index, middle, ring, little};
  return a;
}

// Solves the thumb's angles so that its tip is `gap_m` from a point the rest of the hand
// defines, staying near a natural thumb posture (the regularizer picks one of many solutions).
struct ThumbProblem {
  const HumanHand* hand;
  HumanHandAngles angles;
  std::function<Eigen::Vector3d(const HandKeypoints&)> target;
  double gap_m;
  Finger natural;
};

double thumb_cost(unsigned n, const double* x, double* grad, void* data) {
  auto* p = static_cast<ThumbProblem*>(data);
  (void)grad;  // BOBYQA is derivative-free
  HumanHandAngles a = p->angles;
  for (unsigned i = 0; i < n; ++i) a.finger[0][i] = x[i];
  const HandKeypoints kp = p->hand->keypoints(a);
  const double d = (kp[hand_keypoint::kThumbTip] - p->target(kp)).norm();
  double reg = 0;
  for (unsigned i = 0; i < n; ++i) reg += (x[i] - p->natural[i]) * (x[i] - p->natural[i]);
  return (d - p->gap_m) * (d - p->gap_m) + 1e-7 * reg;
}

void solve_thumb(const HumanHand& hand, const std::string& pose_name, HumanHandAngles& a,
                 std::function<Eigen::Vector3d(const HandKeypoints&)> target, double gap_m, Finger natural) {
  ThumbProblem p{&hand, a, std::move(target), gap_m, natural};
  nlopt::opt opt(nlopt::LN_BOBYQA, 4);
  std::vector<double> lo(4), hi(4);
  for (int j = 0; j < 4; ++j) {
    lo[j] = HumanHand::lower(0, j);
    hi[j] = HumanHand::upper(0, j);
  }
  opt.set_lower_bounds(lo);
  opt.set_upper_bounds(hi);
  opt.set_min_objective(thumb_cost, &p);
  opt.set_xtol_abs(1e-7);
  opt.set_maxeval(4000);
  // A few starts (the natural posture first): the reachable set of a thumb is not convex.
  std::vector<double> x(natural.begin(), natural.end()), best;
  double best_f = 1e9;
  for (const Finger& start : {natural, Finger{1.2, 0.0, 0.0, 0.0}, Finger{0.6, 0.6, 0.3, 0.3}, Finger{1.4, 0.8, 0.6, 0.8}}) {
    x.assign(start.begin(), start.end());
    double f = 0;
    try {
      opt.optimize(x, f);
    } catch (const std::exception&) {
      f = thumb_cost(4, x.data(), nullptr, &p);  // roundoff-limited: x holds the best point found
    }
    if (f < best_f - 1e-12) {
      best_f = f;
      best = x;
    }
  }
  x = best;
  for (int j = 0; j < 4; ++j) a.finger[0][j] = x[j];
  const HandKeypoints kp = hand.keypoints(a);
  const double d = (kp[hand_keypoint::kThumbTip] - p.target(kp)).norm();
  if (std::abs(d - gap_m) > 1e-3)
    throw std::runtime_error("hand_pose_suite: the " + hand.size().name + " hand's thumb cannot reach its " + pose_name + " (" +
                             std::to_string(d) + " m from the target, want " + std::to_string(gap_m) + ")");
}

}  // namespace

std::vector<HandPose> hand_pose_suite(const HumanHand& hand) {
  using namespace hand_keypoint;
  const Finger curled = {0.0, 1.45, 1.85, 1.1};
  std::vector<HandPose> s;
  s.push_back({"open",
               pose({0.2, 0.0, 0.05, 0.05}, {0.08, -0.2, 0.05, 0.02}, {0.0, -0.2, 0.05, 0.02}, {-0.08, -0.2, 0.05, 0.02},
                    {-0.15, -0.15, 0.05, 0.02}),
               {}});
  s.push_back({"fist", pose({0.9, 0.5, 0.6, 0.6}, curled, curled, curled, curled), {}});
  // Pads touching: tip keypoints (the finger ends) about 12 mm apart.
  HandPose pinch{
      "pinch",
      pose({0, 0, 0, 0}, {0.05, 0.7, 0.9, 0.5}, {0.0, 0.35, 0.5, 0.25}, {-0.05, 0.3, 0.45, 0.25}, {-0.1, 0.25, 0.4, 0.2}),
      {1}};
  solve_thumb(hand, pinch.name, pinch.angles, [](const HandKeypoints& k) { return k[kIndexTip]; }, 0.012, {0.9, 0.3, 0.3, 0.3});
  s.push_back(pinch);
  HandPose tripod{
      "tripod",
      pose({0, 0, 0, 0}, {-0.05, 0.75, 0.8, 0.45}, {0.05, 0.75, 0.8, 0.45}, {0.0, 1.3, 1.6, 0.9}, {0.0, 1.3, 1.6, 0.9}),
      {1, 2}};
  solve_thumb(hand, tripod.name, tripod.angles, [](const HandKeypoints& k) { return 0.5 * (k[kIndexTip] + k[kMiddleTip]); },
              0.012, {1.0, 0.3, 0.3, 0.3});
  s.push_back(tripod);
  s.push_back({"point",
               pose({0.9, 0.4, 0.5, 0.4}, {0.05, 0.0, 0.05, 0.02}, {0, 1.45, 1.7, 1.0}, {0, 1.45, 1.7, 1.0}, {0, 1.45, 1.7, 1.0}),
               {}});
  // Key grip: the thumb pad on the side of the curled index finger's middle phalanx.
  HandPose lateral{"lateral",
                   pose({0, 0, 0, 0}, {0.0, 1.2, 1.45, 0.9}, {0.0, 1.35, 1.6, 1.0}, {0.0, 1.35, 1.6, 1.0}, {0.0, 1.35, 1.6, 1.0}),
                   {1}};
  solve_thumb(hand, lateral.name, lateral.angles,
              [](const HandKeypoints& k) { return Eigen::Vector3d(0.5 * (k[6] + k[7]) + Eigen::Vector3d(0, 0.011, 0)); }, 0.005,
              {0.5, 0.2, 0.2, 0.2});
  s.push_back(lateral);
  return s;
}

const HandPose& find_pose(const std::vector<HandPose>& suite, const std::string& name) {
  for (const auto& p : suite)
    if (p.name == name) return p;
  throw std::runtime_error("no hand pose '" + name + "'");
}

HumanHandAngles blend_angles(const HumanHandAngles& a, const HumanHandAngles& b, double s) {
  s = std::clamp(s, 0.0, 1.0);
  const double m = s * s * s * (10 - 15 * s + 6 * s * s);  // minimum jerk
  HumanHandAngles out;
  for (int f = 0; f < kHumanFingers; ++f)
    for (int j = 0; j < 4; ++j) out.finger[f][j] = a.finger[f][j] + m * (b.finger[f][j] - a.finger[f][j]);
  return out;
}

HumanHandAngles HandMotion::at(const std::vector<HandPose>& suite, double t_s) const {
  const double seg = hold_s + move_s;
  t_s = std::clamp(t_s, 0.0, duration_s());
  const size_t i = std::min(sequence.size() - 1, static_cast<size_t>(t_s / seg));
  const double within = t_s - i * seg;
  const HumanHandAngles& a = find_pose(suite, sequence[i]).angles;
  if (i + 1 >= sequence.size() || within <= hold_s) return a;
  return blend_angles(a, find_pose(suite, sequence[i + 1]).angles, (within - hold_s) / move_s);
}

std::string HandMotion::pose_at(double t_s) const {
  const double seg = hold_s + move_s;
  t_s = std::clamp(t_s, 0.0, duration_s());
  const size_t i = std::min(sequence.size() - 1, static_cast<size_t>(t_s / seg));
  return (t_s - i * seg <= hold_s || i + 1 >= sequence.size()) ? sequence[i] : "";
}

TrackedHand track_hand(const HumanHand& hand, const HumanHandAngles& a, const Eigen::Isometry3d& device_from_palm,
                       const HandTrackerModel& model, unsigned occluded_fingers_mask, std::mt19937_64& rng) {
  std::normal_distribution<double> noise(0.0, 1.0);
  const HandKeypoints kp = hand.keypoints(a);
  TrackedHand out;
  for (int i = 0; i < hand_keypoint::kCount; ++i) {
    // A finger's knuckle (its first point) is on the palm and stays in view; the rest hides.
    const int finger = i == 0 ? -1 : (i - 1) / 4;
    const bool knuckle = i > 0 && (i - 1) % 4 == 0;
    const bool occluded = finger >= 0 && !knuckle && (occluded_fingers_mask >> finger & 1u);
    Eigen::Vector3d p = kp[i];
    if (model.noise_m > 0) p += model.noise_m * Eigen::Vector3d(noise(rng), noise(rng), noise(rng));
    // An occluded point is the tracker's guess: it wanders (here: 2 cm toward the palm).
    if (occluded) p += Eigen::Vector3d(0.02, 0, -0.01);
    out.keypoints[i] = device_from_palm * p;
    out.confidence[i] = occluded ? model.occluded_confidence : model.visible_confidence;
  }
  return out;
}

}  // namespace tether

// DART at collection: the perturbation itself (smooth, stationary at its declared std, zero with the
// clutch open, fading in after an engage, the same for the same seed), and a lockstep episode with
// it: the servo really follows the perturbed target while the recorded TETHER_TARGET (the label's
// source) stays the operator's clean one, and the operator still completes the task.
#include <gtest/gtest.h>

#include <cmath>
#include <deque>

#include "common/channels.hpp"
#include "common/frames.hpp"
#include "session/demo_perturbation.hpp"
#include "session/lockstep_session.hpp"
#include "tests/runtime/recorder.hpp"

using namespace tether;
using namespace tether::testing;

namespace {
DemoPerturbationConfig dart(double sigma) {
  DemoPerturbationConfig c;
  c.sigma_m = sigma;
  return c;
}
constexpr Micros kStep = 11'111;  // a 90 Hz target stream
}  // namespace

TEST(DemoPerturbation, IsStationaryAtItsStdSmoothAndZeroWithTheClutchOpen) {
  DemoPerturbation p(dart(0.004));
  p.reset(7);
  double sum_sq = 0, max_step = 0;
  Eigen::Vector3d prev = Eigen::Vector3d::Zero();
  const int n = 90 * 600;  // 10 simulated minutes
  for (int k = 0; k < n; ++k) {
    const Eigen::Vector3d d = p.offset(k * kStep, true);
    if (k > 90) sum_sq += d.squaredNorm() / 3;
    max_step = std::max(max_step, (d - prev).norm());
    prev = d;
  }
  const double per_axis_std = std::sqrt(sum_sq / (n - 91));
  // The low pass (0.2 s) after the OU process (0.5 s) keeps sqrt(tau/(tau+smooth)) = 85 % of its std.
  EXPECT_NEAR(per_axis_std, 0.004 * std::sqrt(0.5 / 0.7), 0.0008);
  // Smooth: no step between two targets comes near the offset's own size.
  EXPECT_LT(max_step, 0.0015);
  EXPECT_EQ(p.offset(n * kStep, false), Eigen::Vector3d::Zero());
}

TEST(DemoPerturbation, FadesInAfterAnEngageAndRepeatsForASeed) {
  auto run = [](uint64_t seed) {
    DemoPerturbation p(dart(0.004));
    p.reset(seed);
    std::vector<Eigen::Vector3d> out;
    for (int k = 0; k < 300; ++k) out.push_back(p.offset(k * kStep, k >= 100));
    return out;
  };
  const auto a = run(3), b = run(3), c = run(4);
  EXPECT_EQ(a, b);
  EXPECT_NE(a, c);
  EXPECT_EQ(a[99], Eigen::Vector3d::Zero());
  // The first engaged target gets none of the offset (a clutch edge must not jump), then it grows.
  EXPECT_EQ(a[100], Eigen::Vector3d::Zero());
  EXPECT_LT(a[101].norm(), 0.0005);
  DemoPerturbation off(dart(0));
  off.reset(1);
  EXPECT_EQ(off.offset(0, true), Eigen::Vector3d::Zero());
  EXPECT_EQ(off.offset(kStep, true), Eigen::Vector3d::Zero());
}

namespace {
struct Tracking {
  EpisodeResult result;
  // Regression of (measured TCP - recorded target) on the offset the servo was given: about 1 when
  // the arm executed the offset and the recorded target does not contain it; about 0 when the
  // offset went into the recorded target too (or was never executed).
  double executed_fraction = 0;
  std::vector<target_t> targets;
};
// One episode. The offsets are recomputed from the seed as the manifest's label has it: the same
// seed and the same target stamps (the servo receives each target at its stamp in lockstep) give
// the same perturbation.
Tracking run(double sigma, int64_t seed) {
  Config cfg;
  SessionOptions o = SessionOptions::from(cfg, ".", "arm7");
  o.dart.sigma_m = sigma;
  LockstepSession session(o);
  BusRecorder rec(session.lockstep().bus(), "TETHER_(STATE|TARGET)");
  Tracking t;
  t.result = session.run_episode(seed);
  DemoPerturbation replica(o.dart);
  replica.reset(static_cast<uint64_t>(seed));
  Eigen::Vector3d target = Eigen::Vector3d::Zero(), offset = Eigen::Vector3d::Zero();
  bool engaged = false;
  double along = 0, norm = 0;
  for (const auto& m : rec.messages()) {
    if (m.channel == channel::kTarget) {
      const target_t tg = decode_channel<target_t>({m}, channel::kTarget).at(0);
      t.targets.push_back(tg);
      engaged = tg.clutch_engaged;
      target = to_isometry(tg.tcp_target).translation();
      offset = replica.offset(tg.trace.utime_mapped, engaged);
      continue;
    }
    if (!engaged) continue;
    const follower_state_t s = decode_channel<follower_state_t>({m}, channel::kState).at(0);
    along += (to_isometry(s.tcp_pose).translation() - target).dot(offset);
    norm += offset.squaredNorm();
  }
  if (norm > 0) t.executed_fraction = along / norm;
  EXPECT_NEAR(replica.applied_rms_m(), t.result.dart_rms_m, 1e-12) << "the offsets are not reproducible from the seed";
  return t;
}
}  // namespace

TEST(SessionDart, TheServoFollowsThePerturbedTargetAndTheRecordedTargetStaysTheOperators) {
  const Tracking clean = run(0, 5), perturbed = run(0.004, 5);
  EXPECT_EQ(clean.result.outcome, "success");
  EXPECT_EQ(perturbed.result.outcome, "success");
  EXPECT_EQ(clean.result.dart_rms_m, 0);
  EXPECT_GT(perturbed.result.dart_rms_m, 0.002);
  EXPECT_LT(perturbed.result.dart_rms_m, 0.012);
  EXPECT_EQ(perturbed.result.motion_commands_while_revoked, 0);
  EXPECT_LE(perturbed.result.max_target_jump_at_clutch_m, 1e-9);
  // The arm went where the offset pushed it, away from the recorded target (servo lag and the
  // operator's corrections take some of it back). Had the offset gone into the recorded target (a
  // perturbed mapper, a label taken after the perturbation) this would be about 0.
  EXPECT_GT(perturbed.executed_fraction, 0.5) << perturbed.executed_fraction;
  EXPECT_LT(perturbed.executed_fraction, 1.3) << perturbed.executed_fraction;
  // The operator corrected what it saw: its recorded targets differ from the clean run's.
  ASSERT_FALSE(perturbed.targets.empty());
  EXPECT_NE(perturbed.targets.size() == clean.targets.size() &&
                std::equal(perturbed.targets.begin(), perturbed.targets.end(), clean.targets.begin(),
                           [](const target_t& a, const target_t& b) {
                             return to_isometry(a.tcp_target).translation() == to_isometry(b.tcp_target).translation();
                           }),
            true);
}

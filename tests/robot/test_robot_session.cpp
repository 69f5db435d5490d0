// The whole loop on an arm the repository never shipped (tests/robots/armx, imported by
// tether-robot import): the scripted operator places the cube, no target jumps at a clutch edge,
// nothing moves while authority is revoked.
#include <gtest/gtest.h>

#include "session/lockstep_session.hpp"
#include "tests/robot/robot_folders.hpp"

using namespace tether;
using namespace tether::testing;

TEST(RobotImportSession, TheScriptedOperatorPlacesTheCubeWithTheImportedArm) {
  Config cfg;
  LockstepSession session(SessionOptions::from(cfg, ".", imported_armx()));
  int successes = 0;
  for (int seed = 1; seed <= 10; ++seed) {
    const EpisodeResult r = session.run_episode(seed);
    successes += r.outcome == "success";
    EXPECT_EQ(r.outcome == "success", r.success_predicate) << "seed " << seed;
    EXPECT_LE(r.max_target_jump_at_clutch_m, 1e-9) << "seed " << seed;
    EXPECT_EQ(r.motion_commands_while_revoked, 0) << "seed " << seed;
    std::printf("armx seed %d: %s in %.1f s\n", seed, r.outcome.c_str(), r.duration_s);
  }
  EXPECT_GE(successes, 9);  // the shipped arms' bar (tests/e2e/test_lockstep_session.cpp)
}

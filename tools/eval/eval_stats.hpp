#pragma once
// The arithmetic of an evaluation report, pure: Wilson score intervals and failure categories.
#include <string>

namespace tether {

struct Interval {
  double low = 0, high = 0;
};
// Wilson score interval for successes out of n at z (1.96: 95 %); {0, 0} for n = 0.
Interval wilson_interval(int successes, int n, double z = 1.96);

// What a closed-loop attempt's task history says went wrong (in this order of precedence):
//   success, authority_lost (ended REVOKED after the grant and never recovered),
//   never_grasped, dropped (lifted, then on the table outside the goal), placed_outside_goal
//   (released on the table, not in the goal), in_goal_not_settled (in the goal, success never
//   held its time), grasped_not_transported (grasped, never lifted), timeout.
struct AttemptHistory {
  bool success = false, ever_grasped = false, ever_lifted = false, ever_in_goal = false, ever_dropped = false;
  bool ended_revoked = false, ever_active = false;
  bool released_on_table = false;      // last phase REACH after a grasp (the cube is back on the table, fingers off)
  double max_cube_displacement_m = 0;  // [m] farthest the cube got from where the attempt found it
};
std::string failure_category(const AttemptHistory& h);

}  // namespace tether

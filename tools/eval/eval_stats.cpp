#include "tools/eval/eval_stats.hpp"

#include <algorithm>
#include <cmath>

namespace tether {

Interval wilson_interval(int successes, int n, double z) {
  if (n <= 0) return {};
  const double p = static_cast<double>(successes) / n, z2 = z * z, nn = static_cast<double>(n);
  const double denom = 1 + z2 / nn;
  const double center = (p + z2 / (2 * nn)) / denom;
  const double half = z * std::sqrt(p * (1 - p) / nn + z2 / (4 * nn * nn)) / denom;
  return {std::max(0.0, center - half), std::min(1.0, center + half)};
}

std::string failure_category(const AttemptHistory& h) {
  if (h.success) return "success";
  if (!h.ever_active || h.ended_revoked) return "authority_lost";
  if (!h.ever_grasped) return "never_grasped";
  if (h.ever_dropped) return "dropped";
  if (h.ever_in_goal) return "in_goal_not_settled";
  if (h.ever_lifted && h.released_on_table) return "placed_outside_goal";
  if (!h.ever_lifted) return "grasped_not_transported";
  return "timeout";
}

}  // namespace tether

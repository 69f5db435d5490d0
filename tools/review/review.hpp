#pragma once
// One episode on one page (PNG): front-camera frames at the contact events (first grasp, release,
// end) above time series of the operator's device, the mapped target against the measured TCP,
// the sent command, sample age and saturation, clutch and authority, on one time axis.
#include <string>

namespace tether {

struct ReviewResult {
  std::string png;
  int frames = 0;  // camera frames shown
  int panels = 0;
  double duration_s = 0;
};

// Throws std::runtime_error("<path>: ...") on an unreadable log or one without follower state.
ReviewResult write_review(const std::string& episode_log, const std::string& png_path);

}  // namespace tether

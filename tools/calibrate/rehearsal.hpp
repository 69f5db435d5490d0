#pragma once
// The rehearsal as it happens: device samples in, captures out. The operator follows the
// prompts; each trigger pull captures the current step from the samples just before it (they must
// be still). Runs are repeated: after the first, the operator presses RECENTER and repeats; then
// the device process is restarted (its sample seq starts again) and the operator repeats once
// more. The same core runs live on TETHER_DEVICE and on a recorded log. Pure: time passed in.
#include <deque>
#include <string>
#include <vector>

#include <tether/device_sample_t.hpp>

#include "common/clock.hpp"
#include "tools/calibrate/rehearsal_plan.hpp"

namespace tether {

struct Capture {
  size_t step = 0;    // index into plan.steps
  pose_t raw_mean{};  // componentwise mean of the raw samples (quaternion signs aligned)
  int samples = 0;
  double spread_m = 0;  // drift: the window's first-half mean against its second-half mean (as read)
  double spread_rad = 0;
  Micros utime = 0;
};

struct RehearsalRun {
  std::string name;  // "initial", "recenter", "restart"
  std::vector<Capture> captures;
  bool complete = false;
};

struct RehearsalOptions {
  double capture_window_s = 0.5;       // [s] samples before the trigger pull that make a capture
  double still_position_m = 0.002;     // [m] a capture whose window drifted more is refused
  double still_rotation_rad = 0.0087;  // [rad] (0.5 deg)
  float trigger_threshold = 0.5f;      // a pull is the trigger rising through this
  std::vector<std::string> repeats = {"initial", "recenter", "restart"};
  bool xyzw = false, left_handed = false;  // how the mapper reads the device (the fit uses the same)
};

class RehearsalCore {
 public:
  enum class Waiting { kCapture, kRecenter, kRestart, kDone };
  RehearsalCore(RehearsalPlan plan, RehearsalOptions options);

  // Feed one device sample. Returns lines for the operator: the next prompt, what a capture
  // measured, why a capture was refused.
  std::vector<std::string> on_sample(const device_sample_t& s, Micros now_us);
  // The first prompt (before any sample).
  std::string current_prompt() const;

  Waiting waiting_for() const { return waiting_; }
  bool done() const { return waiting_ == Waiting::kDone; }
  const std::vector<RehearsalRun>& runs() const { return runs_; }
  const RehearsalPlan& plan() const { return plan_; }
  const RehearsalOptions& options() const { return options_; }
  const std::string& device_id() const { return device_id_; }
  int refused_captures() const { return refused_; }

 private:
  std::vector<std::string> capture(Micros now);
  std::string describe(const Capture& c) const;
  void next_step(std::vector<std::string>& out);

  RehearsalPlan plan_;
  RehearsalOptions options_;
  std::vector<RehearsalRun> runs_;
  size_t run_ = 0, step_ = 0;
  Waiting waiting_ = Waiting::kCapture;
  std::deque<std::pair<Micros, pose_t>> window_;
  float last_trigger_ = 0;
  bool last_recenter_ = false;
  int64_t last_seq_ = -1;
  std::string device_id_;
  int refused_ = 0;
};

}  // namespace tether

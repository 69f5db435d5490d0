#pragma once
// tether-calibrate on the bus: TETHER_DEVICE drives the rehearsal (prompts on stdout); when
// every run is captured the fit decides. On a clean fit it writes the record file, publishes it
// on TETHER_CALIBRATION (1 Hz until it stops, so the mapper adopts the new epoch), and runs the
// dynamic step test: TETHER_TARGET/COMMAND/STATE/AUTHORITY recorded to a log while the operator
// makes step moves, then the known-axis verdict and tether-latency's stage ages on that log.
// On any named mistake it writes no record and exits 1.
#include <lcm/lcm-cpp.hpp>

#include <functional>
#include <memory>
#include <optional>
#include <string>

#include "common/calibration_record.hpp"
#include "common/log_writer.hpp"
#include "common/node.hpp"
#include "tools/calibrate/calibration_fit.hpp"
#include "tools/calibrate/rehearsal.hpp"
#include "tools/calibrate/step_test.hpp"

namespace tether {

struct CalibrateOptions {
  RehearsalPlan plan;
  RehearsalOptions rehearsal;
  FitTolerances tolerances;
  std::string record_path = "calibration.json";  // where the record goes
  std::string report_dir;                        // report.json, report.txt, step_test.lcmlog ("" = none)
  std::string device_serial, operator_profile = "default";
  int64_t epoch = 0;        // 0: one more than any epoch heard or in record_path
  std::string created_utc;  // set by main from the wall clock (nodes never read it)
  bool step_test = true;
  // Skip the rehearsal: take the record in use (the first heard on TETHER_CALIBRATION) and run
  // the step test against it (is the calibration in use still right?).
  bool verify_only = false;
  double step_test_timeout_s = 60;  // [s] after publishing, for the operator to do the step test
  // [calibration] section: the plan, the tolerances, capture settings, the step test.
  static CalibrateOptions from(Config& cfg);
};

class CalibrateNode final : public Node {
 public:
  using LineSink = std::function<void(const std::string&)>;
  explicit CalibrateNode(CalibrateOptions options, LineSink out = {});
  // Called once when the rehearsal waits for a device restart (automated runs restart it).
  void on_restart_needed(std::function<void()> fn) { restart_needed_ = std::move(fn); }
  ~CalibrateNode() override;
  std::string service_name() const override { return "calibrate"; }
  void setup(NodeContext& ctx) override;

  const RehearsalCore& rehearsal() const { return core_; }
  const std::optional<CalibrationResult>& fit() const { return fit_; }
  const std::optional<CalibrationRecord>& record() const { return record_; }
  const std::optional<StepTestResult>& step_test() const { return step_result_; }

  // Offline: the rehearsal from a recorded log's TETHER_DEVICE (and TETHER_CALIBRATION, for the
  // epoch), then the fit and the record. Returns the exit code (0 written, 1 refused).
  int run_from_log(const std::string& path);

 private:
  void on_device(NodeContext* ctx, const device_sample_t& s, Micros now);
  int finish_rehearsal(NodeContext* ctx, Micros now);  // fit, record, publish; 0 or 1
  void start_step_test(const CalibrationRecord& r);
  void finish_step_test(NodeContext& ctx);
  void write_report() const;
  void say(const std::string& line) const;
  template <class Msg>
  void record_event(const std::string& channel, const Msg& m, Micros now);

  CalibrateOptions options_;
  LineSink out_;
  RehearsalCore core_;
  std::optional<CalibrationResult> fit_;
  std::optional<CalibrationRecord> record_;
  std::optional<StepTestResult> step_result_;
  std::unique_ptr<StepTestAnalyzer> step_;
  std::unique_ptr<TypedLogWriter> step_log_;
  int64_t heard_epoch_ = 0, calibration_seq_ = 0;
  Micros published_at_ = 0;
  bool said_first_prompt_ = false, publish_record_ = false;
  std::function<void()> restart_needed_;
};

}  // namespace tether

#pragma once
// tether-mapper on the bus: TETHER_DEVICE, TETHER_STATE (measured TCP), TETHER_AUTHORITY and
// TETHER_CALIBRATION in; one TETHER_TARGET per device sample out (none while TETHER_PLAN says
// the planner leads). A calibration record is
// adopted only when its epoch is newer than the one in use (an older or equal epoch is a
// republish, or a stale publisher) and its handedness is the one the mapper reads with. A record
// loaded from a file is republished on TETHER_CALIBRATION at 1 Hz. A sample from another host has
// its trace read on this host's clock first (common/host_clocks.hpp): from the mapper on, every
// trace stamp is the robot host's clock.
#include "common/channels.hpp"
#include "common/node.hpp"
#include "services/mapper/mapper.hpp"

namespace tether {

class MapperNode final : public Node {
 public:
  explicit MapperNode(MapperConfig cfg)
      : core_(cfg), record_(cfg.record), calibration_epoch_(cfg.calibration_epoch), handedness_(cfg.handedness) {}
  std::string service_name() const override { return "mapper"; }
  void setup(NodeContext& ctx) override;

 private:
  Mapper core_;
  std::optional<CalibrationRecord> record_;  // republished while in use
  int64_t seq_ = 0, calibration_seq_ = 0, calibration_epoch_ = 0;
  std::string handedness_;
  device_sample_t remote_sample_;
  // The planner leads while its fresh TETHER_PLAN says PLANNING, EXECUTING or PAUSED.
  bool planner_leading_ = false;
  Micros planner_heard_us_ = -1;
  Micros plan_max_age_us_ = from_seconds(
      find_channel(channel::kPlan)
          ->max_age_s);  // read once, not per sample  // a sample from the operator's host, its trace read on this host's clock
};

}  // namespace tether

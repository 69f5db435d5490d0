#pragma once
// The calibration record: the device (tracking) frame in the robot base, with the evidence it
// came from. tether-calibrate writes it as a JSON file and publishes it on TETHER_CALIBRATION;
// the mapper loads the file (mapper.calibration.record) and adopts newer records from the bus.
// The file carries more than the message (per-step residuals, repeat comparison, mount revision,
// operator profile, software version): the message says which transform is in use, the file why.
#include <Eigen/Geometry>
#include <nlohmann/json.hpp>
#include <string>

#include <tether/calibration_t.hpp>

#include "common/clock.hpp"
#include "common/frames.hpp"

namespace tether {

inline constexpr const char* kCalibrationRecordFormat = "tether.calibration_record/1";

struct CalibrationRecord {
  int64_t epoch = 0;          // +1 per new calibration; targets carry the one in use
  std::string device_id;      // the device the record is for (TETHER_DEVICE device_id)
  std::string device_serial;  // the physical unit (a replacement unit needs a new record)
  std::string device_frame = "tracking";
  std::string base_frame = "base_link";
  std::string mount_revision;        // the rig's mount drawing the nominal transform came from
  std::string operator_profile;      // who rehearsed (hand, stance)
  std::string method = "rehearsal";  // rehearsal | manual | scene_default
  std::string software_version;
  std::string created_utc;  // ISO 8601
  Micros utime = 0;         // [us, host clock] when it was made
  Eigen::Isometry3d base_from_device = Eigen::Isometry3d::Identity();
  std::string quaternion_order = "wxyz";  // how the device writes orientation (the mapper must agree)
  std::string handedness = "right";       // of the device frame
  int32_t num_samples = 0;
  double residual_rms_m = 0, residual_max_m = 0;       // [m] position residuals of the fit
  nlohmann::json evidence = nlohmann::json::object();  // steps, repeats, mistakes checked

  // Throws std::runtime_error("<path>: <reason>") for a missing, unparsable or invalid file.
  static CalibrationRecord load(const std::string& path);
  // Writes <path>.tmp then renames: a reader never sees half a record.
  void save(const std::string& path) const;
  nlohmann::json to_json() const;
  static CalibrationRecord from_json(const nlohmann::json& j);  // throws std::runtime_error

  // utime is the record's: when it was made (republishing does not make it newer).
  calibration_t to_message(int64_t seq) const;
  static CalibrationRecord from_message(const calibration_t& m);
};

}  // namespace tether

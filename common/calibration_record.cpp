#include "common/calibration_record.hpp"

#include <filesystem>
#include <fstream>
#include <stdexcept>

namespace tether {
namespace {

std::string need_string(const nlohmann::json& j, const char* key) {
  if (!j.contains(key) || !j.at(key).is_string()) throw std::runtime_error(std::string("missing or non-string \"") + key + "\"");
  return j.at(key).get<std::string>();
}

std::vector<double> need_doubles(const nlohmann::json& j, const char* key, size_t n) {
  if (!j.contains(key) || !j.at(key).is_array() || j.at(key).size() != n)
    throw std::runtime_error(std::string("\"") + key + "\" must be an array of " + std::to_string(n) + " numbers");
  std::vector<double> v;
  for (const auto& x : j.at(key)) {
    if (!x.is_number()) throw std::runtime_error(std::string("\"") + key + "\" must hold numbers");
    v.push_back(x.get<double>());
  }
  return v;
}

}  // namespace

nlohmann::json CalibrationRecord::to_json() const {
  const Eigen::Quaterniond q(base_from_device.rotation());
  const Eigen::Vector3d p = base_from_device.translation();
  return {{"format", kCalibrationRecordFormat},
          {"epoch", epoch},
          {"device_id", device_id},
          {"device_serial", device_serial},
          {"device_frame", device_frame},
          {"base_frame", base_frame},
          {"mount_revision", mount_revision},
          {"operator_profile", operator_profile},
          {"method", method},
          {"software_version", software_version},
          {"created_utc", created_utc},
          {"utime", utime},
          {"base_from_device", {{"position_m", {p.x(), p.y(), p.z()}}, {"orientation_wxyz", {q.w(), q.x(), q.y(), q.z()}}}},
          {"quaternion_order", quaternion_order},
          {"handedness", handedness},
          {"fit", {{"num_samples", num_samples}, {"residual_rms_m", residual_rms_m}, {"residual_max_m", residual_max_m}}},
          {"evidence", evidence}};
}

CalibrationRecord CalibrationRecord::from_json(const nlohmann::json& j) {
  if (!j.is_object()) throw std::runtime_error("not a JSON object");
  if (j.value("format", std::string()) != kCalibrationRecordFormat)
    throw std::runtime_error(std::string("\"format\" is not ") + kCalibrationRecordFormat);
  CalibrationRecord r;
  if (!j.contains("epoch") || !j.at("epoch").is_number_integer() || j.at("epoch").get<int64_t>() < 1)
    throw std::runtime_error("\"epoch\" must be an integer >= 1");
  r.epoch = j.at("epoch").get<int64_t>();
  r.device_id = need_string(j, "device_id");
  r.device_serial = j.value("device_serial", std::string());
  r.device_frame = j.value("device_frame", r.device_frame);
  r.base_frame = j.value("base_frame", r.base_frame);
  r.mount_revision = j.value("mount_revision", std::string());
  r.operator_profile = j.value("operator_profile", std::string());
  r.method = need_string(j, "method");
  r.software_version = j.value("software_version", std::string());
  r.created_utc = j.value("created_utc", std::string());
  r.utime = j.value("utime", int64_t{0});
  if (!j.contains("base_from_device") || !j.at("base_from_device").is_object())
    throw std::runtime_error("missing \"base_from_device\"");
  const auto& b = j.at("base_from_device");
  const auto p = need_doubles(b, "position_m", 3), q = need_doubles(b, "orientation_wxyz", 4);
  if (auto bad = check_position(p.data(), "base_from_device.position_m")) throw std::runtime_error(bad->text);
  if (auto bad = check_quaternion_wxyz(q.data(), "base_from_device.orientation_wxyz")) throw std::runtime_error(bad->text);
  r.base_from_device.linear() = quaternion_from_wxyz(q.data()).toRotationMatrix();
  r.base_from_device.translation() = Eigen::Vector3d(p[0], p[1], p[2]);
  r.quaternion_order = j.value("quaternion_order", r.quaternion_order);
  if (r.quaternion_order != "wxyz" && r.quaternion_order != "xyzw")
    throw std::runtime_error("\"quaternion_order\" must be wxyz or xyzw");
  r.handedness = j.value("handedness", r.handedness);
  if (r.handedness != "right" && r.handedness != "left") throw std::runtime_error("\"handedness\" must be right or left");
  if (j.contains("fit")) {
    const auto& f = j.at("fit");
    r.num_samples = f.value("num_samples", 0);
    r.residual_rms_m = f.value("residual_rms_m", 0.0);
    r.residual_max_m = f.value("residual_max_m", 0.0);
  }
  r.evidence = j.value("evidence", nlohmann::json::object());
  return r;
}

CalibrationRecord CalibrationRecord::load(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw std::runtime_error(path + ": cannot read the calibration record");
  try {
    return from_json(nlohmann::json::parse(in));
  } catch (const nlohmann::json::exception& e) {
    throw std::runtime_error(path + ": not JSON (" + e.what() + ")");
  } catch (const std::runtime_error& e) {
    throw std::runtime_error(path + ": " + e.what());
  }
}

void CalibrationRecord::save(const std::string& path) const {
  const std::filesystem::path p(path);
  if (p.has_parent_path()) std::filesystem::create_directories(p.parent_path());
  const std::string tmp = path + ".tmp";
  {
    std::ofstream out(tmp);
    out << to_json().dump(2) << "\n";
    out.flush();
    if (!out) throw std::runtime_error(tmp + ": cannot write the calibration record (disk full?)");
  }
  std::filesystem::rename(tmp, path);
}

calibration_t CalibrationRecord::to_message(int64_t seq) const {
  calibration_t m{};
  m.seq = seq;
  m.utime = utime;
  m.epoch = epoch;
  m.device_id = device_id;
  m.device_frame = device_frame;
  m.base_frame = base_frame;
  m.base_from_device = to_pose(base_from_device);
  m.handedness = handedness == "left" ? calibration_t::HANDED_LEFT : calibration_t::HANDED_RIGHT;
  m.method = method;
  m.num_samples = num_samples;
  m.residual_rms_m = residual_rms_m;
  m.residual_max_m = residual_max_m;
  return m;
}

CalibrationRecord CalibrationRecord::from_message(const calibration_t& m) {
  CalibrationRecord r;
  r.epoch = m.epoch;
  r.device_id = m.device_id;
  r.device_frame = m.device_frame;
  r.base_frame = m.base_frame;
  r.base_from_device = to_isometry(m.base_from_device);
  r.handedness = m.handedness == calibration_t::HANDED_LEFT ? "left" : "right";
  r.method = m.method;
  r.num_samples = m.num_samples;
  r.residual_rms_m = m.residual_rms_m;
  r.residual_max_m = m.residual_max_m;
  r.utime = m.utime;
  return r;
}

}  // namespace tether

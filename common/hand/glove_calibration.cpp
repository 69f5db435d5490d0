#include "common/hand/glove_calibration.hpp"

#include <toml++/toml.h>

#include "common/config.hpp"

#include <stdexcept>

namespace tether {

std::string glove_sensor_name(int finger, int joint) {
  static const char* thumb[4] = {"rot", "cmc", "mcp", "ip"};
  static const char* other[4] = {"abd", "mcp", "pip", "dip"};
  return std::string(kHumanFingerNames[finger]) + "_" + (finger == 0 ? thumb[joint] : other[joint]);
}

GloveCalibration GloveCalibration::load(const std::string& path) {
  const toml::table t = Config::read_table(path);
  GloveCalibration c;
  c.path = path;
  c.user = t["glove"]["user"].value_or(std::string());
  if (c.user.empty()) throw std::runtime_error(path + ": [glove] needs user");
  c.size.name = c.user;
  c.size.palm_scale = t["glove"]["palm_scale"].value_or(1.0);
  c.size.finger_scale = t["glove"]["finger_scale"].value_or(1.0);
  c.left_hand = t["glove"]["left_hand"].value_or(false);
  c.dip_from_pip = t["glove"]["dip_from_pip"].value_or(0.7);
  if (c.size.palm_scale < 0.5 || c.size.palm_scale > 1.6 || c.size.finger_scale < 0.5 || c.size.finger_scale > 1.6)
    throw std::runtime_error(path + ": palm_scale and finger_scale must be within [0.5, 1.6]");
  const toml::table* sensors = t["glove"]["sensors"].as_table();
  if (!sensors || sensors->empty()) throw std::runtime_error(path + ": no [glove.sensors]");
  for (auto&& [key, value] : *sensors) {
    const std::string name(key.str());
    GloveSensor s;
    bool known = false;
    for (int f = 0; f < kHumanFingers && !known; ++f)
      for (int j = 0; j < 4 && !known; ++j)
        if (glove_sensor_name(f, j) == name) {
          s.finger = f;
          s.joint = j;
          known = true;
        }
    if (!known) throw std::runtime_error(path + ": unknown sensor '" + name + "' (names are <finger>_<joint>, e.g. index_pip)");
    const toml::table* st = value.as_table();
    if (!st) throw std::runtime_error(path + ": sensor '" + name + "' must be { offset = .., gain = .. }");
    s.offset = (*st)["offset"].value_or(0.0);
    s.gain = (*st)["gain"].value_or(0.0);
    if (s.gain == 0) throw std::runtime_error(path + ": sensor '" + name + "' has no gain");
    c.sensors[name] = s;
  }
  return c;
}

bool GloveCalibration::angles(const std::vector<std::string>& names, const std::vector<double>& raw, HumanHandAngles& out,
                              std::string* error) const {
  out = HumanHandAngles{};
  std::array<bool, kHumanFingers> has_dip{};
  for (size_t i = 0; i < names.size() && i < raw.size(); ++i) {
    auto it = sensors.find(names[i]);
    if (it == sensors.end()) {
      if (error) *error = "sensor '" + names[i] + "' is not in the calibration " + path;
      return false;
    }
    const GloveSensor& s = it->second;
    out.finger[s.finger][s.joint] = s.gain * (raw[i] - s.offset);
    if (s.finger > 0 && s.joint == 3) has_dip[s.finger] = true;
  }
  for (int f = 1; f < kHumanFingers; ++f)
    if (!has_dip[f]) out.finger[f][3] = dip_from_pip * out.finger[f][2];
  return true;
}

double GloveCalibration::raw_for(const std::string& name, double angle) const {
  const GloveSensor& s = sensors.at(name);
  return angle / s.gain + s.offset;
}

}  // namespace tether

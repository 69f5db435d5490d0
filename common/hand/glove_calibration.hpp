#pragma once
// A data glove's per-user calibration: each sensor's raw reading to a joint angle
// (angle = gain * (raw - offset), per "<finger>_<joint>" sensor), the user's hand size, and
// which hand. With it a glove sample becomes human joint angles, then keypoints through the
// human hand model of that user's size: the same task-space retargeting as an optical tracker.
// Gloves rarely sense the DIP: a finger without a dip sensor gets dip = dip_from_pip * pip,
// the human coupling.
#include <map>
#include <string>
#include <vector>

#include "common/hand/human_hand.hpp"

namespace tether {

struct GloveSensor {
  int finger = 0;     // 0 thumb .. 4 little
  int joint = 0;      // thumb: rot cmc mcp ip; fingers: abd mcp pip dip
  double offset = 0;  // [raw] reading at 0 rad
  double gain = 1;    // [rad per raw unit]
};

struct GloveCalibration {
  std::string user;
  std::string path;
  HumanHandSize size;
  bool left_hand = false;
  double dip_from_pip = 0.7;
  std::map<std::string, GloveSensor> sensors;
  // Throws std::runtime_error: missing file, unknown sensor name, zero gain.
  static GloveCalibration load(const std::string& path);
  // Joint angles from one sample's sensors. A name it does not know is an error: false, with
  // the reason in *error.
  bool angles(const std::vector<std::string>& names, const std::vector<double>& raw, HumanHandAngles& out,
              std::string* error) const;
  // The raw reading a sensor would give at an angle (for simulated gloves).
  double raw_for(const std::string& name, double angle) const;
};

// The sensor name of a finger's joint ("index_pip", "thumb_rot").
std::string glove_sensor_name(int finger, int joint);

}  // namespace tether

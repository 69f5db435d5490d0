// The mapper and calibration records: a record file loads (or fails with a reason), a newer
// epoch from the bus is adopted and starts a new mapping epoch without a jump, older or equal
// epochs and records of the wrong handedness are not, and a loaded record is republished.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

#include "common/calibration_record.hpp"
#include "common/channels.hpp"
#include "common/frames.hpp"
#include "common/runtime.hpp"
#include "services/mapper/mapper_node.hpp"
#include "sim/operator/scripted_operator.hpp"
#include "tests/support/sealed_publisher.hpp"

namespace tether {
namespace {

std::string temp_dir(const std::string& name) {
  const auto d = std::filesystem::temp_directory_path() / ("tether-test-" + name + "-" + std::to_string(::getpid()));
  std::filesystem::remove_all(d);
  std::filesystem::create_directories(d);
  return d.string();
}

CalibrationRecord yawed_record(double yaw_deg, int64_t epoch) {
  CalibrationRecord r;
  r.epoch = epoch;
  r.device_id = "dev";
  r.method = "rehearsal";
  r.base_from_device.linear() = Eigen::AngleAxisd(yaw_deg * M_PI / 180, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  r.base_from_device.translation() = Eigen::Vector3d(0.1, 0.2, 0.3);
  return r;
}

TEST(MapperCalibration, ARecordFileLoadsAndConflictsAreRefusedWithAReason) {
  const std::string dir = temp_dir("record");
  CalibrationRecord r = yawed_record(90, 3);
  r.handedness = "left";
  r.save(dir + "/rec.json");
  Config ok = Config::from_string("[mapper]\ncalibration.record = \"rec.json\"\n", dir + "/session.toml");
  const MapperConfig m = MapperConfig::from(ok);
  EXPECT_EQ(m.calibration_epoch, 3);
  EXPECT_EQ(m.handedness, "left");  // the record's reading
  EXPECT_NEAR((m.base_from_device.translation() - Eigen::Vector3d(0.1, 0.2, 0.3)).norm(), 0, 1e-12);
  ASSERT_TRUE(m.record.has_value());
  // The mapper told to read right-handed while the record was fitted left-handed.
  Config clash =
      Config::from_string("[mapper]\nhandedness = \"right\"\ncalibration.record = \"rec.json\"\n", dir + "/session.toml");
  try {
    MapperConfig::from(clash);
    ADD_FAILURE() << "a handedness clash must be refused";
  } catch (const ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("was fitted with \"left\""), std::string::npos) << e.what();
  }
  // Missing, not JSON, and a non-unit quaternion: one line each, naming the file.
  Config missing = Config::from_string("[mapper]\ncalibration.record = \"nope.json\"\n", dir + "/session.toml");
  EXPECT_THROW(MapperConfig::from(missing), std::runtime_error);
  std::ofstream(dir + "/bad.json") << "{ not json";
  EXPECT_THROW(CalibrationRecord::load(dir + "/bad.json"), std::runtime_error);
  auto j = yawed_record(0, 1).to_json();
  j["base_from_device"]["orientation_wxyz"] = {0.5, 0.0, 0.0, 0.0};
  std::ofstream(dir + "/nonunit.json") << j.dump();
  try {
    CalibrationRecord::load(dir + "/nonunit.json");
    ADD_FAILURE() << "a non-unit quaternion must be refused";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("nonunit.json"), std::string::npos) << e.what();
  }
  j = yawed_record(0, 1).to_json();
  j["epoch"] = 0;
  std::ofstream(dir + "/epoch0.json") << j.dump();
  EXPECT_THROW(CalibrationRecord::load(dir + "/epoch0.json"), std::runtime_error);
  // A round trip keeps everything the message carries.
  const auto back = CalibrationRecord::load(dir + "/rec.json");
  EXPECT_EQ(back.to_json().dump(), r.to_json().dump());
  std::filesystem::remove_all(dir);
}

TEST(MapperCalibration, ANewCalibrationMidMotionStartsANewMappingEpochWithoutAJump) {
  MapperConfig cfg;
  cfg.filter = false;
  Mapper m(cfg);
  Eigen::Isometry3d tcp = Eigen::Isometry3d::Identity();
  tcp.translation() = Eigen::Vector3d(0.5, 0, 0.3);
  m.on_state(tcp, 1.0);
  m.on_authority(authority_t::STATE_ACTIVE, 1.0, 1);
  device_sample_t s{};
  s.pose_valid = true;
  s.pose.orientation[0] = 1;
  s.buttons = device_sample_t::BUTTON_CLUTCH;
  Micros now = 0;
  auto send = [&](double x) {
    s.pose.position[0] = x;
    s.trace.utime_device = (now += 11'111);
    return *m.on_device(s, now);
  };
  send(0.0);
  const target_t before = send(0.02);  // device +x -> base +x (identity calibration)
  EXPECT_NEAR(before.tcp_target.position[0], 0.52, 1e-9);
  m.set_calibration(yawed_record(90, 2).base_from_device, 2);
  const target_t edge = send(0.02);  // the same device pose: nothing may move
  EXPECT_EQ(edge.mapping_epoch, before.mapping_epoch + 1);
  EXPECT_EQ(edge.calibration_epoch, 2);
  EXPECT_NEAR((to_isometry(edge.tcp_target).translation() - to_isometry(before.tcp_target).translation()).norm(), 0, 1e-12);
  const target_t after = send(0.04);  // now device +x -> base +y
  EXPECT_NEAR(after.tcp_target.position[0], 0.52, 1e-9);
  EXPECT_NEAR(after.tcp_target.position[1], 0.02, 1e-9);
}

// The node on a lockstep bus: which records it adopts, and that it republishes a loaded one.
TEST(MapperCalibration, OnlyANewerEpochOfTheRightHandednessIsAdopted) {
  const std::string dir = temp_dir("node");
  yawed_record(0, 2).save(dir + "/rec.json");
  Config cfg = Config::from_string("[mapper]\ncalibration.record = \"rec.json\"\n", dir + "/session.toml");
  MapperNode node(MapperConfig::from(cfg));
  Lockstep ls;
  NodeContext& ctx = ls.add(node);
  std::vector<calibration_t> heard;
  struct Listener {
    std::vector<calibration_t>* out;
    void on(const lcm::ReceiveBuffer* rb, const std::string&) {
      calibration_t c;
      if (!decode_only(rb->data, rb->data_size, c)) out->push_back(c);
    }
  } listener{&heard};
  ls.bus().subscribe(channel::kCalibration, &Listener::on, &listener);
  ls.run_for(1'500'000);
  // The loaded record (epoch 2) goes out once a second, with its own creation time.
  ASSERT_GE(heard.size(), 1u);
  EXPECT_EQ(heard[0].epoch, 2);
  EXPECT_EQ(heard[0].method, "rehearsal");
  tether::testing::SealedPublisher sealed(ls);
  auto send = [&](const CalibrationRecord& r) {
    sealed.publish(channel::kCalibration, r.to_message(0));
    ls.drain();
  };
  send(yawed_record(90, 1));  // older: ignored
  send(yawed_record(90, 2));  // equal: a republish, ignored
  EXPECT_EQ(ctx.counters().get("calibration.adopted"), 0);
  CalibrationRecord left = yawed_record(90, 5);
  left.handedness = "left";
  send(left);  // newer but mirrored: the mapper reads right-handed
  EXPECT_EQ(ctx.counters().get("calibration.adopted"), 0);
  EXPECT_EQ(ctx.counters().get("calibration.rejected_handedness"), 1);
  send(yawed_record(90, 3));  // newer, right-handed: adopted, and republished from now on
  EXPECT_EQ(ctx.counters().get("calibration.adopted"), 1);
  heard.clear();
  ls.run_for(1'100'000);
  ASSERT_GE(heard.size(), 1u);
  EXPECT_EQ(heard.back().epoch, 3);
  ls.shutdown();
  std::filesystem::remove_all(dir);
}

TEST(MapperCalibration, TheShippedRecordIsTheScriptedStanceAndTheSessionLoadsIt) {
  // deploy/calibration/scripted_vr_right.json came from tether-calibrate --lockstep on
  // deploy/calibrate.toml; the process sessions use it instead of the simulator's truth.
  const std::string root = TETHER_SOURCE_DIR;
  const CalibrationRecord r = CalibrationRecord::load(root + "/deploy/calibration/scripted_vr_right.json");
  const Eigen::Isometry3d truth = OperatorConfig::default_base_from_device();
  EXPECT_EQ(r.epoch, 1);  // the policy card's calibration epoch
  EXPECT_EQ(r.method, "rehearsal");
  EXPECT_LT((r.base_from_device.translation() - truth.translation()).norm(), 0.001);
  EXPECT_LT(Eigen::AngleAxisd(r.base_from_device.linear() * truth.linear().transpose()).angle() * 180 / M_PI, 0.1);
  EXPECT_EQ(r.evidence["repeats"].size(), 2u);
  for (const char* session : {"/deploy/session.toml", "/deploy/drill-session.toml"}) {
    Config cfg = Config::load_file(root + session);
    const MapperConfig m = MapperConfig::from(cfg);
    EXPECT_EQ(m.calibration_epoch, 1) << session;
    EXPECT_TRUE(m.record.has_value()) << session;
    EXPECT_FALSE(cfg.get_bool("device_sim.scene_calibration", true))
        << session << ": the simulator must not also publish the truth";
  }
}

}  // namespace
}  // namespace tether

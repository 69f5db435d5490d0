// tether-device-sim's non-scripted sources (trajectory file, LCM log replay) and its faults.
#include <gtest/gtest.h>
#include <lcm/lcm-cpp.hpp>

#include <cmath>
#include <cstdio>
#include <fstream>

#include "common/channels.hpp"
#include "common/runtime.hpp"
#include "services/device_sim/device_sim_node.hpp"
#include "tests/runtime/recorder.hpp"

using namespace tether;
using namespace tether::testing;

TEST(DeviceSim, TrajectoryFileIsPlayedAtItsTimes) {
  const std::string path = "/tmp/tether_traj_" + std::to_string(getpid()) + ".csv";
  std::ofstream(path) << "t_s,x,y,z,qw,qx,qy,qz,buttons,trigger\n0.0,0,0,1,1,0,0,0,0,0\n0.5,0.1,0,1,1,0,0,0,1,0.5\n";
  DeviceSimOptions o;
  o.source = "trajectory";
  o.path = path;
  Lockstep ls;
  DeviceSimNode dev(o);
  ls.add(dev);
  BusRecorder rec(ls.bus(), "TETHER_DEVICE");
  ls.run_for(1'000'000);
  const auto s = rec.decoded<device_sample_t>(channel::kDevice);
  ASSERT_GE(s.size(), 89u);
  EXPECT_DOUBLE_EQ(s[10].pose.position[0], 0.0);     // 0.11 s: first row
  EXPECT_DOUBLE_EQ(s.back().pose.position[0], 0.1);  // after 0.5 s: second row
  EXPECT_EQ(s.back().buttons, 1);
  for (size_t i = 1; i < s.size(); ++i) EXPECT_EQ(s[i].seq, s[i - 1].seq + 1);
  std::remove(path.c_str());

  DeviceSimOptions bad = o;
  bad.path = "/nonexistent/traj.csv";
  EXPECT_THROW(DeviceSimNode{bad}, std::runtime_error);
  std::ofstream(path) << "0.0,0,0,1,2,0,0,0,0,0\n";  // non-unit quaternion
  try {
    DeviceSimNode n(o);
    FAIL();
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find(":1: trajectory pose"), std::string::npos) << e.what();
  }
  std::remove(path.c_str());
}

TEST(DeviceSim, ReplaysTheDeviceSamplesOfARecordedLog) {
  const std::string path = "/tmp/tether_replay_" + std::to_string(getpid()) + ".lcmlog";
  {
    lcm::LogFile log(path, "w");
    for (int i = 0; i < 20; ++i) {
      device_sample_t s{};
      s.seq = i;
      s.trace.utime_acquire = 1'000'000 + i * 50'000;  // recorded at 20 Hz
      s.pose_valid = true;
      s.pose.orientation[0] = 1;
      s.pose.position[1] = 0.01 * i;
      s.confidence = 1;
      std::vector<uint8_t> buf;
      encode_into(s, buf);
      lcm::LogEvent e{};
      e.eventnum = i;
      e.timestamp = s.trace.utime_acquire;
      e.channel = channel::kDevice;
      e.datalen = static_cast<int32_t>(buf.size());
      e.data = buf.data();
      log.writeEvent(&e);
    }
  }
  DeviceSimOptions o;
  o.source = "replay";
  o.path = path;
  Lockstep ls;
  DeviceSimNode dev(o);
  ls.add(dev);
  BusRecorder rec(ls.bus(), "TETHER_DEVICE");
  ls.run_for(500'000);
  const auto s = rec.decoded<device_sample_t>(channel::kDevice);
  ASSERT_FALSE(s.empty());
  // The last 90 Hz tick before 0.5 s is at 0.4999 s: the replay is at the sample recorded at 0.45 s.
  EXPECT_NEAR(s.back().pose.position[1], 0.09, 1e-12);
  EXPECT_EQ(s.size(), 46u);  // ticks at 0, 11.1, ..., 499.9 ms
  std::remove(path.c_str());
}

TEST(DeviceSim, ExitFaultStopsTheProcessWithItsReason) {
  DeviceSimOptions o;
  o.fault.kind = "exit";
  o.fault.start_s = 0.2;
  Lockstep ls;
  DeviceSimNode dev(o);
  ls.add(dev);
  BusRecorder rec(ls.bus(), "TETHER_FAULT");
  EXPECT_FALSE(ls.run_for(1'000'000));
  EXPECT_EQ(ls.stopped_by()->exit_code(), 3);
  EXPECT_EQ(ls.stopped_by()->stop_reason(), "fault drill: exit");
  ASSERT_EQ(rec.decoded<fault_event_t>(channel::kFault).size(), 1u);
}

// The viewer's keyboard-and-mouse device: a drag moves the hand in the camera's view plane, the
// sample is in the device frame of the calibration in use so the mapper maps it back to the
// base exactly, and the keys are the clutch, ACK (an edge the authority sees), gripper and the
// episode labels.
#include <gtest/gtest.h>

#include "common/frames.hpp"
#include "services/mapper/mapper.hpp"
#include "tools/viewer/keyboard_device.hpp"

namespace tether {
namespace {

TEST(KeyboardDevice, ADragMovesTheTargetAsItMovesOnScreenWhateverTheCalibration) {
  Eigen::Isometry3d cal = Eigen::Isometry3d::Identity();
  cal.linear() = Eigen::AngleAxisd(M_PI / 2, Eigen::Vector3d::UnitZ()).toRotationMatrix();  // the scripted stance
  cal.translation() = Eigen::Vector3d(0.45, 0, -0.85);
  MapperConfig mc;
  mc.filter = false;
  mc.base_from_device = cal;
  Mapper mapper(mc);
  Eigen::Isometry3d tcp = Eigen::Isometry3d::Identity();
  tcp.translation() = Eigen::Vector3d(0.5, 0, 0.3);
  mapper.on_state(tcp, 1.0);
  mapper.on_authority(authority_t::STATE_ACTIVE, 1.0, 1);
  KeyboardDevice dev;
  dev.set_calibration(cal);
  Micros now = 1'000'000;
  dev.key(ViewerKey::kClutch, true, now);
  mapper.on_device(dev.sample(now), now);  // engage
  // Camera looking along base +x (azimuth 0, level): dragging right moves along base -y (MuJoCo's
  // camera right = forward x up), 100 px of a 500 px screen at 2 m = 0.4 m.
  dev.drag(100, 0, 500, 0, 0, 2.0);
  now += 11'111;
  const target_t t = *mapper.on_device(dev.sample(now), now);
  EXPECT_NEAR(t.tcp_target.position[1], -0.4, 1e-9);
  EXPECT_NEAR(t.tcp_target.position[0], 0.5, 1e-9);
  // Dragging up moves up.
  dev.drag(0, -50, 500, 0, 0, 2.0);
  now += 11'111;
  EXPECT_NEAR(mapper.on_device(dev.sample(now), now)->tcp_target.position[2], 0.3 + 0.2, 1e-9);
  // Arrow keys: 0.1 m/s along base +x while held.
  dev.key(ViewerKey::kForward, true, now);
  for (int k = 0; k < 90; ++k) {
    now += 11'111;
    mapper.on_device(dev.sample(now), now);
  }
  dev.key(ViewerKey::kForward, false, now);
  now += 11'111;
  EXPECT_NEAR(mapper.on_device(dev.sample(now), now)->tcp_target.position[0], 0.6, 0.002);
}

TEST(KeyboardDevice, KeysAreTheClutchAnAckEdgeTheGripperAndEpisodeLabels) {
  KeyboardDevice dev;
  Micros now = 0;
  EXPECT_FALSE(dev.sample(now).buttons & device_sample_t::BUTTON_CLUTCH);
  dev.key(ViewerKey::kAck, true, now);
  EXPECT_TRUE(dev.sample(now + 50'000).buttons & device_sample_t::BUTTON_ACK);
  EXPECT_FALSE(dev.sample(now + 150'000).buttons & device_sample_t::BUTTON_ACK) << "a held key is one ACK, not a stream";
  dev.key(ViewerKey::kAck, false, now + 200'000);
  dev.key(ViewerKey::kGripper, true, now);
  EXPECT_EQ(dev.sample(now).trigger, 1.0f);
  dev.key(ViewerKey::kGripper, false, now);
  dev.key(ViewerKey::kGripper, true, now);
  EXPECT_EQ(dev.sample(now).trigger, 0.0f);
  dev.key(ViewerKey::kEpisodeAbort, true, now);
  const auto ev = dev.take_events();
  ASSERT_EQ(ev.size(), 2u);
  EXPECT_EQ(ev[0].kind, +operator_event_t::KIND_ACK);
  EXPECT_EQ(ev[1].kind, +operator_event_t::KIND_EPISODE_STOP);
  EXPECT_EQ(ev[1].label, "abort");
  const device_sample_t s = dev.sample(now);
  EXPECT_TRUE(s.pose_valid);
  EXPECT_EQ(s.tracking, +device_sample_t::TRACKING_OK);
  EXPECT_EQ(dev.sample(now + 1).seq, s.seq + 1);  // the authority revokes on a repeated or backward seq
}

}  // namespace
}  // namespace tether

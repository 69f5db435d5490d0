// tether-device-webxr's core, without a browser: the page's JSON in, samples and events out.
// Conventions (local-floor into the base through the nominal record, xyzw into wxyz, which
// controller leads, squeeze = clutch, trigger = gripper), tracking (emulated = LIMITED, no pose =
// LOST), the clock (nothing counts until the headset's clock is measured; a frame older than
// max_frame_age_s on receipt is refused), the clutch after a reconnection or a reference-space
// reset, and bad input (malformed JSON, NaN, a non-unit quaternion): a reason, a counter, no clutch.
#include <gtest/gtest.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cmath>

#include "common/calibration_record.hpp"
#include "services/device_webxr/pairing.hpp"
#include "services/device_webxr/tls_cert.hpp"
#include "services/device_webxr/webxr_core.hpp"

namespace tether {
namespace {

constexpr Micros kPageOffset = 1'765'000'000'000'000;  // the page's clock: wall time in us, far from the host's

nlohmann::json controller(const std::string& hand, std::vector<double> p, std::vector<double> q_xyzw,
                          std::vector<double> buttons = {0, 0, 0, 0, 0, 0, 0}, bool emulated = false) {
  nlohmann::json c{{"hand", hand}, {"buttons", buttons}, {"emulated", emulated}};
  if (p.empty()) {
    c["p"] = nullptr;
  } else {
    c["p"] = p;
    c["q"] = q_xyzw;
  }
  return c;
}

struct Page {
  WebxrCore core;
  Micros host = 10'000'000;
  int64_t seq = 0;
  explicit Page(WebxrConfig cfg = {}) : core(std::move(cfg)) { core.on_connect(); }

  // Four exchanges of 0.4 ms round trip: the clock is measured to +-0.2 ms.
  void measure_clock() {
    for (int i = 0; i < 4; ++i) {
      const Micros t1 = host;
      nlohmann::json pong{{"type", "pong"}, {"t1", t1}, {"t2", t1 + kPageOffset + 200}, {"t3", t1 + kPageOffset + 210}};
      host += 410;
      EXPECT_FALSE(core.on_message(pong.dump(), host));
      host += 20'000;
    }
  }
  // A frame measured on the page `age_us` before it arrives.
  std::optional<device_sample_t> frame(const std::vector<nlohmann::json>& controllers, Micros age_us = 1000,
                                       std::string* why = nullptr) {
    host += 16'667;
    nlohmann::json f{{"type", "frame"}, {"seq", seq++}, {"t", host - age_us + kPageOffset}, {"controllers", controllers}};
    return core.on_message(f.dump(), host, why);
  }
  std::optional<device_sample_t> right(std::vector<double> buttons = {0, 0, 0, 0, 0, 0, 0}, bool emulated = false) {
    return frame({controller("right", {0.1, 1.2, -0.3}, {0, 0, 0, 1}, buttons, emulated)});
  }
};

const std::vector<double> kSqueeze = {0, 1, 0, 0, 0, 0, 0};

TEST(WebxrCore, AFrameIsTheLeadGripPoseWithItsQuaternionReorderedAndItsStampsOnBothClocks) {
  Page page;
  page.measure_clock();
  const double h = std::sqrt(0.5);  // 90 degrees about WebXR's y (up): x, y, z, w = 0, h, 0, h
  const auto s = page.frame({controller("left", {9, 9, 9}, {0, 0, 0, 1}),
                             controller("right", {0.1, 1.2, -0.3}, {0, h, 0, h}, {0.25, 0, 0, 0, 0, 0, 0})},
                            3000);
  ASSERT_TRUE(s);
  EXPECT_TRUE(s->pose_valid);
  EXPECT_EQ(s->tracking, +device_sample_t::TRACKING_OK);
  EXPECT_EQ(s->device_kind, +device_sample_t::KIND_TRACKED_CONTROLLER);
  EXPECT_EQ(s->device_id, "webxr_right");
  EXPECT_DOUBLE_EQ(s->pose.position[0], 0.1);
  EXPECT_DOUBLE_EQ(s->pose.position[1], 1.2);
  EXPECT_DOUBLE_EQ(s->pose.position[2], -0.3);
  EXPECT_DOUBLE_EQ(s->pose.orientation[0], h);  // w first on the wire
  EXPECT_DOUBLE_EQ(s->pose.orientation[1], 0);
  EXPECT_DOUBLE_EQ(s->pose.orientation[2], h);
  EXPECT_DOUBLE_EQ(s->pose.orientation[3], 0);
  EXPECT_FLOAT_EQ(s->trigger, 0.25f);
  EXPECT_EQ(s->buttons & +device_sample_t::BUTTON_CLUTCH, 0);
  EXPECT_EQ(s->trace.utime_acquire, page.host);                      // receipt, host clock
  EXPECT_EQ(s->trace.utime_device, page.host - 3000 + kPageOffset);  // the page's own clock
  EXPECT_EQ(s->trace.device_seq, s->seq);
  // Its age bound: the 3 ms it was old plus the clock's uncertainty (0.2 ms), never less.
  EXPECT_GE(page.core.last_age_us(), 3000);
  EXPECT_LE(page.core.last_age_us(), 3000 + 2 * 210 + 50);
}

TEST(WebxrCore, TheNominalRecordTakesLocalFloorAxesToTheExpectedBaseAxes) {
  const CalibrationRecord r =
      CalibrationRecord::load(std::string(TETHER_SOURCE_DIR) + "/deploy/calibration/webxr_local_floor.json");
  EXPECT_EQ(r.quaternion_order, "wxyz");  // what the core writes
  EXPECT_EQ(r.handedness, "right");       // WebXR's spaces are right-handed
  EXPECT_EQ(r.device_id, "webxr_right");
  const Eigen::Matrix3d R = r.base_from_device.linear();
  EXPECT_NEAR(R.determinant(), 1.0, 1e-12);
  const auto expect_axis = [&](Eigen::Vector3d xr, Eigen::Vector3d base, const char* what) {
    EXPECT_LT((R * xr - base).norm(), 1e-12) << what << ": " << (R * xr).transpose();
  };
  expect_axis({1, 0, 0}, {0, -1, 0}, "WebXR right is the base's -y (the person faces the robot's +x)");
  expect_axis({0, 1, 0}, {0, 0, 1}, "WebXR up is the base's +z");
  expect_axis({0, 0, -1}, {1, 0, 0}, "WebXR forward (-z) is the base's +x");
  const Eigen::Vector3d chest = r.base_from_device * Eigen::Vector3d(0, 1.1, -0.3);
  EXPECT_LT((chest - Eigen::Vector3d(0.45, 0, 0.25)).norm(), 1e-12) << "a hand at rest is the home TCP";
}

TEST(WebxrCore, NothingCountsUntilTheHeadsetClockIsMeasured) {
  Page page;
  const auto s = page.right(kSqueeze);
  ASSERT_TRUE(s);
  EXPECT_EQ(s->tracking, +device_sample_t::TRACKING_LOST);
  EXPECT_FALSE(s->pose_valid);
  EXPECT_EQ(s->buttons & +device_sample_t::BUTTON_CLUTCH, 0);
  EXPECT_NE(page.core.lost_reason().find("clock_unmeasured"), std::string::npos);
  EXPECT_EQ(page.core.count("frames.clock_unmeasured"), 1);
  page.measure_clock();
  EXPECT_EQ(page.right()->tracking, +device_sample_t::TRACKING_OK);
  EXPECT_EQ(page.core.count("pongs"), 4);
}

TEST(WebxrCore, AFrameOlderThanTheBoundOnArrivalIsRefusedAsStale) {
  Page page;
  page.measure_clock();
  std::string why;
  EXPECT_TRUE(page.frame({controller("right", {0, 1, 0}, {0, 0, 0, 1})}, 40'000, &why));  // 40 ms: inside 50
  EXPECT_FALSE(page.frame({controller("right", {0, 1, 0}, {0, 0, 0, 1})}, 60'000, &why));
  EXPECT_NE(why.find("over max_frame_age_s"), std::string::npos) << why;
  EXPECT_EQ(page.core.count("frames.stale"), 1);
  // A frame whose time went back (a replayed or reordered message) is not a new measurement.
  EXPECT_TRUE(page.frame({controller("right", {0, 1, 0}, {0, 0, 0, 1})}, 1000));
  page.host -= 16'667 + 5000;
  EXPECT_FALSE(page.frame({controller("right", {0, 1, 0}, {0, 0, 0, 1})}, 1000, &why));
  EXPECT_EQ(page.core.count("frames.out_of_order"), 1) << why;
}

TEST(WebxrCore, SqueezeIsTheClutchOnlyWhenPressedAfterAConnectionOrAReset) {
  Page page;
  page.measure_clock();
  // Held through the connection: not a clutch until let go and pressed again.
  EXPECT_EQ(page.right(kSqueeze)->buttons & +device_sample_t::BUTTON_CLUTCH, 0);
  EXPECT_EQ(page.right()->buttons & +device_sample_t::BUTTON_CLUTCH, 0);
  EXPECT_NE(page.right(kSqueeze)->buttons & +device_sample_t::BUTTON_CLUTCH, 0);
  EXPECT_NE(page.right({0, 0.6, 0, 0, 0, 0, 0})->buttons & +device_sample_t::BUTTON_CLUTCH, 0);  // over 0.5
  EXPECT_EQ(page.right({0, 0.4, 0, 0, 0, 0, 0})->buttons & +device_sample_t::BUTTON_CLUTCH, 0);
  EXPECT_NE(page.right(kSqueeze)->buttons & +device_sample_t::BUTTON_CLUTCH, 0);
  // The headset moved its reference space (the system's recentre): the clutch lets go, and a
  // recenter event says why; holding on does not re-engage.
  EXPECT_FALSE(page.core.on_message(R"({"type":"state","state":"reset"})", page.host));
  const auto events = page.core.take_events();
  ASSERT_EQ(events.size(), 1u);
  EXPECT_EQ(events[0].kind, +operator_event_t::KIND_RECENTER);
  EXPECT_EQ(page.right(kSqueeze)->buttons & +device_sample_t::BUTTON_CLUTCH, 0);
  EXPECT_EQ(page.right()->buttons & +device_sample_t::BUTTON_CLUTCH, 0);
  EXPECT_NE(page.right(kSqueeze)->buttons & +device_sample_t::BUTTON_CLUTCH, 0);
}

TEST(WebxrCore, ButtonsAreBitsOnEverySampleAndEventsOnTheirRisingEdgeOnly) {
  Page page;
  page.measure_clock();
  const std::vector<double> a = {0, 0, 0, 0, 1, 0, 0}, b = {0, 0, 0, 0, 0, 1, 0}, stick = {0, 0, 0, 1, 0, 0, 0};
  EXPECT_NE(page.right(a)->buttons & +device_sample_t::BUTTON_ACK, 0);
  EXPECT_NE(page.right(a)->buttons & +device_sample_t::BUTTON_ACK, 0);  // held: one ACK event
  page.right();
  page.right(b);
  page.frame({controller("right", {0, 1, 0}, {0, 0, 0, 1}), controller("left", {0, 1, 0}, {0, 0, 0, 1}, a)});  // X
  page.frame({controller("right", {0, 1, 0}, {0, 0, 0, 1}), controller("left", {0, 1, 0}, {0, 0, 0, 1}, stick)});
  std::vector<int8_t> kinds;
  for (const auto& e : page.core.take_events()) {
    kinds.push_back(e.kind);
    EXPECT_EQ(e.source, "webxr_right");
  }
  EXPECT_EQ(kinds, (std::vector<int8_t>{operator_event_t::KIND_ACK, operator_event_t::KIND_RECENTER,
                                        operator_event_t::KIND_EPISODE_START, operator_event_t::KIND_STOP}));
}

TEST(WebxrCore, EmulatedPositionIsLimitedAndNoPoseOrNoLeadControllerIsLostWithoutAClutch) {
  Page page;
  page.measure_clock();
  page.right();
  EXPECT_EQ(page.right(kSqueeze, true)->tracking, +device_sample_t::TRACKING_LIMITED);
  const auto no_pose = page.frame({controller("right", {}, {}, kSqueeze)});
  EXPECT_EQ(no_pose->tracking, +device_sample_t::TRACKING_LOST);
  EXPECT_FALSE(no_pose->pose_valid);
  EXPECT_EQ(no_pose->buttons & +device_sample_t::BUTTON_CLUTCH, 0);
  EXPECT_NE(page.core.lost_reason().find("no grip pose"), std::string::npos);
  const auto only_left = page.frame({controller("left", {0, 1, 0}, {0, 0, 0, 1}, kSqueeze)});
  EXPECT_EQ(only_left->tracking, +device_sample_t::TRACKING_LOST);
  EXPECT_NE(page.core.lost_reason().find("no right controller"), std::string::npos);
  // With the left hand leading, the left controller is the pose.
  WebxrConfig left;
  left.lead_hand = "left";
  Page lp(left);
  lp.measure_clock();
  const auto s = lp.frame({controller("right", {9, 9, 9}, {0, 0, 0, 1}), controller("left", {-0.2, 1, -0.3}, {0, 0, 0, 1})});
  EXPECT_EQ(s->device_id, "webxr_left");
  EXPECT_DOUBLE_EQ(s->pose.position[0], -0.2);
}

TEST(WebxrCore, BadInputGetsAReasonACounterAndNoClutch) {
  Page page;
  page.measure_clock();
  std::string why;
  EXPECT_FALSE(page.core.on_message("{not json", page.host, &why));
  EXPECT_NE(why.find("not a JSON object"), std::string::npos);
  EXPECT_FALSE(page.core.on_message(R"({"type":"frame","t":"soon","controllers":[]})", page.host, &why));
  EXPECT_NE(why.find("time t"), std::string::npos) << why;
  EXPECT_FALSE(page.core.on_message(R"({"type":"frame","t":1e15,"controllers":[{"hand":"right","p":[0,1],"q":[0,0,0,1]}]})",
                                    page.host, &why));
  EXPECT_NE(why.find("p[3]"), std::string::npos) << why;
  EXPECT_FALSE(page.core.on_message(R"({"type":"teleport"})", page.host, &why));
  EXPECT_EQ(page.core.count("frames.malformed"), 4);
  // JSON has no NaN, and a number that overflows a double is refused by the parser: malformed.
  page.right();
  page.right();
  page.right(kSqueeze);
  page.host += 16'667;
  const std::string overflow = R"({"type":"frame","t":)" + std::to_string(page.host - 1000 + kPageOffset) +
                               R"(,"controllers":[{"hand":"right","p":[1e400,1,0],"q":[0,0,0,1],"buttons":[0,1]}]})";
  EXPECT_FALSE(page.core.on_message(overflow, page.host, &why));
  EXPECT_EQ(page.core.count("frames.malformed"), 5);
  // A pose the wire would refuse (500 m away: a unit or frame bug; a scaled quaternion) reads as
  // LOST with the reason, and the sample carries no clutch and no garbage.
  const auto far = page.frame({controller("right", {500, 1, 0}, {0, 0, 0, 1}, kSqueeze)});
  ASSERT_TRUE(far);
  EXPECT_EQ(far->tracking, +device_sample_t::TRACKING_LOST);
  EXPECT_EQ(far->buttons & +device_sample_t::BUTTON_CLUTCH, 0);
  EXPECT_EQ(far->pose.position[0], 0.0);
  EXPECT_EQ(page.core.count("frames.bad_pose.out_of_range"), 1);
  const auto scaled = page.frame({controller("right", {0, 1, 0}, {0, 0, 0, 1.2}, kSqueeze)});
  EXPECT_EQ(scaled->tracking, +device_sample_t::TRACKING_LOST);
  EXPECT_EQ(page.core.count("frames.bad_pose.non_unit_quaternion"), 1);
  EXPECT_NE(page.core.lost_reason().find("quaternion"), std::string::npos) << page.core.lost_reason();
}

TEST(WebxrCore, APageThatHidesOrDisconnectsSaysLostAtOnce) {
  Page page;
  page.measure_clock();
  page.right();
  const auto hidden = page.core.on_message(R"({"type":"state","state":"hidden"})", page.host + 1000);
  ASSERT_TRUE(hidden);
  EXPECT_EQ(hidden->tracking, +device_sample_t::TRACKING_LOST);
  EXPECT_NE(page.core.lost_reason().find("hidden"), std::string::npos);
  const device_sample_t gone = page.core.on_disconnect(page.host + 2000, "the WebSocket closed");
  EXPECT_EQ(gone.tracking, +device_sample_t::TRACKING_LOST);
  EXPECT_EQ(gone.seq, hidden->seq + 1);
  EXPECT_FALSE(page.core.on_message(R"({"type":"hello","agent":"test"})", page.host));
  EXPECT_EQ(page.core.count("frames.malformed"), 0);
}

TEST(WebxrTls, TheSelfSignedCertificateIsMadeOnceAndKeptWithAPrivateKey) {
  const std::string dir = ::testing::TempDir() + "webxr-tls-" + std::to_string(getpid());
  const TlsFiles made = ensure_self_signed(dir, {"localhost", "127.0.0.1", "192.168.7.20"});
  EXPECT_TRUE(made.created);
  const std::string fp = certificate_fingerprint(made.cert_pem);
  EXPECT_EQ(fp.size(), 32u * 3 - 1) << fp;
  struct stat st {};
  ASSERT_EQ(stat(made.key_pem.c_str(), &st), 0);
  EXPECT_EQ(st.st_mode & 0777, 0600u);
  const TlsFiles again = ensure_self_signed(dir, {"localhost"});
  EXPECT_FALSE(again.created);
  EXPECT_EQ(certificate_fingerprint(again.cert_pem), fp);  // a headset told to trust it still does
}

TEST(WebxrPairing, OnlyThisServersOwnPageWithTheCodeIsAdmittedAndGuessingIsBounded) {
  PairingGate gate("K7P2M9QX");
  const std::string host = "192.168.1.20:8443", own = "https://192.168.1.20:8443";
  Micros t = 1'000'000;
  EXPECT_EQ(gate.admit(own, host, "K7P2M9QX", t), "");
  EXPECT_NE(gate.admit(own, host, "K7P2M9QY", t).find("wrong pairing code"), std::string::npos);
  EXPECT_NE(gate.admit(own, host, "", t).find("no pairing code"), std::string::npos);
  EXPECT_NE(gate.admit(own, host, "K7P2M9Q", t).find("wrong pairing code"), std::string::npos);  // a prefix
  // Another site open in the headset's browser, with the right code: not ours.
  EXPECT_NE(gate.admit("https://evil.example", host, "K7P2M9QX", t).find("not this server's own"), std::string::npos);
  EXPECT_NE(gate.admit("http://192.168.1.20:8443", host, "K7P2M9QX", t).find("not this server's own"), std::string::npos);
  EXPECT_NE(gate.admit("", host, "K7P2M9QX", t).find("not this server's own"),
            std::string::npos);  // no Origin: not a browser page
  // 10 wrong attempts within a minute: everything is refused, the right code too, until they age out.
  for (int i = 0; i < 4; ++i) gate.admit(own, host, "GUESS" + std::to_string(i), t + i);
  EXPECT_NE(gate.admit(own, host, "K7P2M9QX", t + 10).find("locked"), std::string::npos);
  EXPECT_NE(gate.admit(own, host, "K7P2M9QX", t + 59'000'000).find("locked"), std::string::npos);
  EXPECT_EQ(gate.admit(own, host, "K7P2M9QX", t + 61'000'000), "");
  // Without --tls the page is http://.
  PairingGate plain("K7P2M9QX");
  plain.set_tls(false);
  EXPECT_EQ(plain.admit("http://localhost:8443", "localhost:8443", "K7P2M9QX", t), "");
  EXPECT_NE(plain.admit("https://localhost:8443", "localhost:8443", "K7P2M9QX", t), "");
  // Random codes: 8 letters of the unambiguous alphabet, and not the same twice.
  const std::string a = PairingGate::random_code(), b = PairingGate::random_code();
  EXPECT_EQ(a.size(), 8u);
  EXPECT_NE(a, b);
  for (char c : a) EXPECT_NE(std::string("ABCDEFGHJKLMNPQRSTUVWXYZ23456789").find(c), std::string::npos) << a;
  EXPECT_EQ(PairingGate().code().size(), 8u);
}

}  // namespace
}  // namespace tether

// The operator's status line says what a person needs, and silence on TETHER_AUTHORITY is REVOKED.
#include <gtest/gtest.h>

#include "services/feedback/feedback.hpp"

using namespace tether;

TEST(Feedback, StatusLineNamesStateReasonAgeAndLimits) {
  FeedbackCore f;
  authority_t a{};
  a.state = authority_t::STATE_DEGRADED;
  a.scale = 0.5;
  a.reason_text = "newest sample 40 ms old (soft budget 33 ms)";
  f.on_authority(a, 1'000'000);
  f.on_device(device_sample_t{}, 1'000'000);
  joint_command_t c{};
  c.trace.utime_acquire = 995'000;
  c.trace.utime_command = 997'500;
  c.limiting = int{joint_command_t::LIMIT_COLLISION_SLOW} | int{joint_command_t::LIMIT_JOINT_VELOCITY};
  c.nearest_pair = "hand:table";
  c.min_distance_m = 0.034;
  f.on_command(c, 1'000'000);
  const std::string s = f.status_line(1'012'000);
  EXPECT_NE(s.find("[DEGRADED"), std::string::npos) << s;
  EXPECT_NE(s.find("soft budget"), std::string::npos);
  EXPECT_NE(s.find("age 12 ms"), std::string::npos) << s;
  EXPECT_NE(s.find("latency 2.5 ms"), std::string::npos) << s;
  EXPECT_NE(s.find("scale 0.50"), std::string::npos);
  EXPECT_NE(s.find("collision_slow(hand:table 0.034 m)"), std::string::npos) << s;
  EXPECT_NE(s.find("joint_velocity"), std::string::npos);
  EXPECT_EQ(s.find('\n'), std::string::npos);
}

TEST(Feedback, SilenceOnAuthorityIsShownAsRevoked) {
  FeedbackCore f;
  authority_t a{};
  a.state = authority_t::STATE_ACTIVE;
  a.scale = 1;
  f.on_authority(a, 1'000'000);
  EXPECT_NE(f.status_line(1'050'000).find("[ACTIVE"), std::string::npos);
  EXPECT_NE(f.status_line(1'500'000).find("[REVOKED ] TETHER_AUTHORITY silent"), std::string::npos) << f.status_line(1'500'000);
}

TEST(Feedback, TransitionsGetTheirOwnLineAndDegradedIsAnnounced) {
  FeedbackCore f;
  watchdog_event_t e{};
  e.from_state = authority_t::STATE_ACTIVE;
  e.to_state = authority_t::STATE_DEGRADED;
  e.reason_text = "confidence under the soft floor";
  e.sample_age_s = 0.011;
  const std::string line = f.on_watchdog(e);
  EXPECT_NE(line.find("ACTIVE -> DEGRADED: confidence under the soft floor (sample age 11 ms"), std::string::npos) << line;
  EXPECT_NE(line.find("DEGRADED: motion at reduced scale"), std::string::npos);
  e.to_state = authority_t::STATE_REVOKED;
  EXPECT_NE(f.on_watchdog(e).find("ACK to re-arm"), std::string::npos);
}

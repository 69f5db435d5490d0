// tether-review draws a recorded episode on one page: camera frames at the contact events and the
// time series panels; a log without cameras still gets its panels; one without state is an error.
#include <gtest/gtest.h>

#include <filesystem>
#include <opencv2/imgcodecs.hpp>

#include "session/lockstep_session.hpp"
#include "tools/review/review.hpp"

using namespace tether;
namespace fs = std::filesystem;

TEST(Review, OneEpisodeOnOnePageWithCameraFramesAtTheContacts) {
  const std::string dir = "/tmp/tether_review_" + std::to_string(getpid());
  fs::remove_all(dir);
  {
    Config cfg;
    SessionOptions o = SessionOptions::from(cfg, ".", "arm7");
    // GCC 12 at -O3 raises a false -Wrestrict on short string literal assignments in this test
    // (a known GCC bug): hence assign() here and the default session id below.
    o.follower.cameras.assign(1, std::string("front"));
    o.log_dir = dir;
    LockstepSession session(o);
    ASSERT_EQ(session.run_episode(2).outcome, "success");
    session.sync_log();
  }
  const auto r = write_review(dir + "/lockstep/ep000000.lcmlog", dir + "/review.png");
  EXPECT_EQ(r.panels, 5);
  EXPECT_GE(r.frames, 3);  // grasp, release, end
  EXPECT_GT(r.duration_s, 10);
  const cv::Mat page = cv::imread(dir + "/review.png");
  ASSERT_FALSE(page.empty());
  EXPECT_EQ(page.cols, 1200);
  EXPECT_EQ(page.rows, 60 + 250 + 5 * 210);
  // The camera strip holds rendered frames (not blank), the panels hold series colours.
  int strip = 0, series = 0;
  for (int y = 65; y < 270; ++y)
    for (int x = 20; x < 300; ++x) strip += page.at<cv::Vec3b>(y, x) != cv::Vec3b(255, 255, 255);
  for (int y = 310; y < page.rows; ++y)
    for (int x = 80; x < 900; ++x) {
      const auto p = page.at<cv::Vec3b>(y, x);
      series += std::abs(p[0] - 180) < 30 && std::abs(p[1] - 119) < 30 && std::abs(p[2] - 31) < 30;
    }
  EXPECT_GT(strip, 280 * 210 / 2);
  EXPECT_GT(series, 500);
  fs::remove_all(dir);
}

TEST(Review, ALogWithoutStateIsAClearError) {
  const std::string path = "/tmp/tether_review_empty_" + std::to_string(getpid()) + ".lcmlog";
  { lcm::LogFile f(path, "w"); }
  std::string png = path;
  png.append(".png");  // (GCC 12 warns falsely about path + ".png" at -O3: -Wrestrict)
  try {
    write_review(path, png);
    FAIL();
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("no TETHER_STATE"), std::string::npos);
  }
  fs::remove(path);
}

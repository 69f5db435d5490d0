// tether-latency on a crafted log with known stamps: stage ages, segments, rates, gaps, plots.
#include <gtest/gtest.h>
#include <lcm/lcm-cpp.hpp>

#include <filesystem>
#include <opencv2/imgcodecs.hpp>

#include "common/channels.hpp"
#include "common/decode.hpp"
#include "common/log_writer.hpp"
#include "tools/latency/latency.hpp"
#include "tools/plot/plot.hpp"

using namespace tether;

namespace {

// 2 s at 100 Hz: targets 1 ms after acquisition, commands 2 ms after mapping, states 0.5 ms
// after the command; the arm moves in the second second. Target seq skips 3 numbers once.
std::string crafted(const std::string& name) {
  const std::string path = "/tmp/tether_latency_" + name + "_" + std::to_string(getpid()) + ".lcmlog";
  TypedLogWriter w(path);
  for (int k = 0; k < 200; ++k) {
    const int64_t t = 1'000'000 + k * 10'000;
    target_t tg{};
    tg.seq = k < 100 ? k : k + 3;
    tg.trace.utime_acquire = t;
    tg.trace.utime_mapped = t + 1000;
    tg.clutch_engaged = true;
    tg.tcp_target = tg.tcp_target_raw = pose_t{{0, 0, 0}, {1, 0, 0, 0}};
    w.write(channel::kTarget, tg, t + 1000);
    joint_command_t c{};
    c.seq = k;
    c.trace = tg.trace;
    c.trace.utime_command = t + 3000;
    c.owner = "servo";
    c.mode = joint_command_t::MODE_POSITION;
    w.write(channel::kCommand, c, t + 3000);
    follower_state_t s{};
    s.seq = k;
    s.trace = c.trace;
    s.trace.utime_state = t + 3500;
    s.mode = follower_state_t::MODE_FOLLOWING;
    s.num_joints = 1;
    s.joint_names = {"j1"};
    s.position = {0};
    s.velocity = {k < 100 ? 0.0 : 0.5};
    s.effort = {0};
    s.tcp_pose = pose_t{{0, 0, 0}, {1, 0, 0, 0}};
    w.write(channel::kState, s, t + 3500);
  }
  return path;
}

}  // namespace

TEST(Latency, StageAgesSegmentsRatesAndGapsFromTheTraceStamps) {
  const std::string path = crafted("known");
  LatencyAnalyzer a;
  a.add_path(path);
  const auto& r = a.report();
  const double tol = 1.01;  // streaming quantiles are within 1%
  EXPECT_NEAR(r.stages.at("acquire->mapped").at("all").p50(), 1000, 1000 * (tol - 1));
  EXPECT_NEAR(r.stages.at("mapped->command").at("all").p99(), 2000, 2000 * (tol - 1));
  EXPECT_NEAR(r.stages.at("command->state").at("all").max(), 500, 1e-9);
  EXPECT_NEAR(r.stages.at("acquire->state").at("all").p50(), 3500, 3500 * (tol - 1));
  EXPECT_EQ(r.stages.at("acquire->state").at("all").count(), 200u);
  EXPECT_EQ(r.stages.at("acquire->state").at("moving").count(), 100u);
  EXPECT_EQ(r.stages.at("acquire->state").at("stationary").count(), 100u);
  EXPECT_NEAR(r.channels.at("TETHER_STATE").rate_hz(), 100.0, 0.1);
  EXPECT_EQ(r.channels.at("TETHER_TARGET").seq_missing(), 3u);
  EXPECT_EQ(r.to_json()["channels"]["TETHER_TARGET"]["seq_missing"], 3);
  EXPECT_NE(r.to_text().find("acquire->state"), std::string::npos);
  std::filesystem::remove(path);
}

TEST(Latency, RatesAreComputedWithinEachFile) {
  // Two files an hour apart must not make a 100 Hz channel look like 0.03 Hz.
  const std::string a_path = crafted("a"), b_path = crafted("b");
  LatencyAnalyzer a;
  a.add_log(b_path);
  a.add_log(a_path);
  EXPECT_NEAR(a.report().channels.at("TETHER_STATE").rate_hz(), 100.0, 0.1);
  std::filesystem::remove(a_path);
  std::filesystem::remove(b_path);
}

TEST(Latency, MissingOrNonLogInputIsAOneLineError) {
  LatencyAnalyzer a;
  try {
    a.add_path("/nonexistent/episodes");
    FAIL();
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("no such file or folder"), std::string::npos);
  }
  const std::string empty = "/tmp/tether_latency_empty_" + std::to_string(getpid());
  std::filesystem::create_directories(empty);
  EXPECT_THROW(a.add_path(empty), std::runtime_error);
  std::filesystem::remove_all(empty);
}

TEST(Plot, HistogramAndTimelineDrawTheirSeries) {
  const std::string dir = "/tmp/tether_plot_" + std::to_string(getpid());
  std::filesystem::create_directories(dir);
  plot::histogram_png(dir + "/h.png", "h", "ms", {{"a", {}, std::vector<double>(500, 3.0)}, {"b", {}, {1, 2, 2, 8}}}, 20, 10);
  plot::timeline_png(dir + "/t.png", "t", "s", "ms", {{"a", {0, 1, 2, 3}, {1, 4, 2, 3}}});
  for (const char* f : {"/h.png", "/t.png"}) {
    const cv::Mat img = cv::imread(dir + f);
    ASSERT_FALSE(img.empty()) << f;
    EXPECT_EQ(img.cols, 900);
    // Series colour (first: blue-ish BGR 180,119,31) appears inside the plot area.
    int coloured = 0;
    for (int y = 50; y < img.rows - 60; ++y)
      for (int x = 80; x < img.cols - 300; ++x) {
        const auto p = img.at<cv::Vec3b>(y, x);
        coloured += std::abs(p[0] - 180) < 30 && std::abs(p[1] - 119) < 30 && std::abs(p[2] - 31) < 30;
      }
    EXPECT_GT(coloured, 3) << f;
  }
  std::filesystem::remove_all(dir);
}

// tether-logger in lockstep: files per episode and session, manifests that match the files,
// sequence gaps counted, excluded channels absent, and a restart never overwrites.
#include <gtest/gtest.h>
#include <lcm/lcm-cpp.hpp>

#include <filesystem>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>

#include "common/channels.hpp"
#include "common/runtime.hpp"
#include "services/logger/logger_node.hpp"
#include "tests/support/sealed_publisher.hpp"

using namespace tether;
namespace fs = std::filesystem;

namespace {

std::map<std::string, int> count_events(const std::string& path) {
  std::map<std::string, int> n;
  lcm::LogFile log(path, "r");
  EXPECT_TRUE(log.good()) << path;
  while (const lcm::LogEvent* e = log.readNextEvent()) ++n[e->channel];
  return n;
}

nlohmann::json manifest_of(const std::string& log_path) {
  std::ifstream in(log_path.substr(0, log_path.size() - 7) + ".manifest.json");
  EXPECT_TRUE(in.good()) << log_path;
  return nlohmann::json::parse(in);
}

struct TestBus {
  Lockstep ls;
  tether::testing::SealedPublisher sealed{ls};
  template <class Msg>
  void publish(const std::string& channel, const Msg& m) {
    sealed.publish(channel, m);
    ls.drain();
  }
  void episode(int8_t kind, const std::string& id, int8_t outcome = 0, const std::string& reason = "") {
    episode_event_t e{};
    e.seq = ep_seq++;
    e.kind = kind;
    e.episode_id = id;
    e.outcome = outcome;
    e.failure_reason = reason;
    publish(channel::kEpisode, e);
  }
  void devices(int n, int64_t& seq, const std::string& id = "vr") {
    for (int i = 0; i < n; ++i) {
      device_sample_t s{};
      s.seq = seq++;
      s.device_id = id;
      s.pose.orientation[0] = 1;
      publish(channel::kDevice, s);
    }
  }
  int64_t ep_seq = 0;
};

std::string fresh_dir(const std::string& name) {
  const std::string d = "/tmp/tether_logger_" + name + "_" + std::to_string(getpid());
  fs::remove_all(d);
  return d;
}

}  // namespace

TEST(Logger, OneFilePerEpisodeWithSessionFilesBetweenAndManifestsThatMatch) {
  LoggerOptions o;
  o.out_dir = fresh_dir("episodes");
  o.session_id = "s1";
  o.exclude = "TETHER_CAMERA_.*";
  TestBus b;
  LoggerNode logger(o);
  b.ls.add(logger);
  b.ls.run_for(0);
  int64_t seq = 0;
  b.devices(5, seq);  // session
  b.episode(episode_event_t::KIND_START, "ep000000");
  b.devices(20, seq);
  image_t img{};
  img.camera = "front";
  b.publish("TETHER_CAMERA_FRONT", img);  // excluded
  b.episode(episode_event_t::KIND_STOP, "ep000000", episode_event_t::OUTCOME_SUCCESS);
  b.devices(3, seq);  // session again
  b.episode(episode_event_t::KIND_START, "ep000001");
  b.devices(10, seq);
  seq += 4;  // four samples never sent
  b.devices(10, seq);
  operator_event_t label{};
  label.kind = operator_event_t::KIND_LABEL;
  label.source = "operator";
  label.label = "missed_grasp";
  b.publish(channel::kOperator, label);
  b.episode(episode_event_t::KIND_ABORT, "ep000001", episode_event_t::OUTCOME_FAILURE, "missed_grasp");
  logger.sync();

  const std::string dir = o.out_dir + "/s1";
  const auto ep0 = count_events(dir + "/ep000000.lcmlog");
  EXPECT_EQ(ep0.at("TETHER_DEVICE"), 20);
  EXPECT_EQ(ep0.at("TETHER_EPISODE"), 2);  // its start and its stop
  EXPECT_EQ(ep0.count("TETHER_CAMERA_FRONT"), 0u);
  EXPECT_EQ(count_events(dir + "/session.lcmlog").at("TETHER_DEVICE"), 5);
  EXPECT_EQ(count_events(dir + "/session-1.lcmlog").at("TETHER_DEVICE"), 3);

  const auto m0 = manifest_of(dir + "/ep000000.lcmlog");
  EXPECT_EQ(m0["outcome"], "success");
  EXPECT_EQ(m0["channels"]["TETHER_DEVICE"]["events"], 20);
  EXPECT_EQ(m0["channels"]["TETHER_DEVICE"]["seq_missing"], 0);
  EXPECT_EQ(m0["device"], "vr");
  EXPECT_EQ(m0["dropped_by_logger"], 0);
  const auto fps = m0["channels"]["TETHER_DEVICE"]["fingerprints"];
  ASSERT_EQ(fps.size(), 1u);
  EXPECT_EQ(fps.begin().value()["type"], "tether.device_sample_t");

  const auto m1 = manifest_of(dir + "/ep000001.lcmlog");
  EXPECT_EQ(m1["outcome"], "failure");  // failures are kept, labelled
  EXPECT_EQ(m1["failure_reason"], "missed_grasp");
  EXPECT_EQ(m1["channels"]["TETHER_DEVICE"]["events"], 20);
  EXPECT_EQ(m1["channels"]["TETHER_DEVICE"]["seq_missing"], 4);
  EXPECT_EQ(m1["channels"]["TETHER_DEVICE"]["seq_gap_events"], 1);
  ASSERT_EQ(m1["labels"].size(), 1u);
  EXPECT_EQ(m1["labels"][0]["label"], "missed_grasp");
  // Every count in the manifest is what the file holds.
  const auto ep1 = count_events(dir + "/ep000001.lcmlog");
  for (const auto& [name, c] : m1["channels"].items()) EXPECT_EQ(c["events"].get<int>(), ep1.at(name)) << name;
}

TEST(Logger, ARestartNeverOverwritesAndKeepsOldFilesByteIdentical) {
  LoggerOptions o;
  o.out_dir = fresh_dir("restart");
  o.session_id = "same";
  int64_t seq = 0;
  auto run = [&](int n) {
    TestBus b;
    LoggerNode logger(o);
    b.ls.add(logger);
    b.ls.run_for(0);
    b.episode(episode_event_t::KIND_START, "ep000000");
    b.devices(n, seq);
    b.episode(episode_event_t::KIND_STOP, "ep000000", episode_event_t::OUTCOME_SUCCESS);
    logger.sync();
    b.ls.shutdown();
  };
  run(7);
  const std::string first = o.out_dir + "/same/ep000000.lcmlog";
  std::ifstream a(first, std::ios::binary);
  const std::string before((std::istreambuf_iterator<char>(a)), {});
  run(9);
  std::ifstream a2(first, std::ios::binary);
  const std::string after((std::istreambuf_iterator<char>(a2)), {});
  EXPECT_EQ(before, after) << "the first run's file changed";
  EXPECT_EQ(count_events(o.out_dir + "/same/ep000000.1.lcmlog").at("TETHER_DEVICE"), 9);
  EXPECT_TRUE(fs::exists(o.out_dir + "/same/ep000000.1.manifest.json"));
}

TEST(Logger, BadExcludeRegexIsAConfigErrorWithTheKey) {
  Config c = Config::from_string("[logger]\nexclude = \"(\"\n", "l.toml");
  try {
    LoggerOptions::from(c);
    FAIL();
  } catch (const ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("logger.exclude"), std::string::npos);
  }
}

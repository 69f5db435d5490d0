// tether-audit on crafted folders: a clean recorded session passes; each blocker planted into a
// copy (mixed epochs, gap, missing stream, relabelled clutch, split leakage, near-duplicate
// leakage) is caught by name; an acceptance rule excludes without deleting.
#include <gtest/gtest.h>
#include <lcm/lcm-cpp.hpp>

#include <filesystem>
#include <fstream>
#include <functional>
#include <optional>

#include "common/channels.hpp"
#include "common/decode.hpp"
#include "common/seal.hpp"
#include "tools/audit/audit.hpp"
#include "session/lockstep_session.hpp"

using namespace tether;
namespace fs = std::filesystem;

namespace {

std::string g_clean;  // session folder with ep000000 (seed 1) and ep000001 (seed 1 again)

class Audit : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    g_clean = "/tmp/tether_audit_clean_" + std::to_string(getpid());
    fs::remove_all(g_clean);
    Config cfg;
    SessionOptions o = SessionOptions::from(cfg, ".", "arm7");
    o.log_dir = g_clean;
    o.session_id = "s";
    LockstepSession session(o);
    ASSERT_EQ(session.run_episode(1).outcome, "success");
    ASSERT_EQ(session.run_episode(1).outcome, "success");  // the same scene seed twice
    session.sync_log();
  }
  static void TearDownTestSuite() { fs::remove_all(g_clean); }

  // A copy of the clean folder whose ep000000 log is rewritten event by event.
  using Edit = std::function<std::optional<std::vector<uint8_t>>(const std::string& channel, const std::vector<uint8_t>& data)>;
  std::string crafted(const std::string& name, const Edit& edit, const std::function<void(lcm::LogFile&)>& extra = {}) {
    const std::string dir = g_clean + "_" + name;
    fs::remove_all(dir);
    fs::copy(g_clean, dir, fs::copy_options::recursive);
    const std::string path = dir + "/s/ep000000.lcmlog";
    std::vector<std::pair<std::string, std::vector<uint8_t>>> events;
    std::vector<int64_t> stamps;
    {
      lcm::LogFile in(path, "r");
      while (const lcm::LogEvent* e = in.readNextEvent()) {
        const auto* d = static_cast<const uint8_t*>(e->data);
        events.emplace_back(e->channel, std::vector<uint8_t>(d, d + e->datalen));
        stamps.push_back(e->timestamp);
      }
    }
    lcm::LogFile out(path, "w");
    if (extra) extra(out);
    int64_t n = 1000;
    for (size_t i = 0; i < events.size(); ++i) {
      auto data = edit ? edit(events[i].first, events[i].second) : events[i].second;
      if (!data) continue;
      lcm::LogEvent e{};
      e.eventnum = n++;
      e.timestamp = stamps[i];
      e.channel = events[i].first;
      e.datalen = static_cast<int32_t>(data->size());
      e.data = data->data();
      out.writeEvent(&e);
    }
    return dir;
  }
  static bool has(const EpisodeAudit& e, const std::string& blocker) {
    return std::find(e.blockers.begin(), e.blockers.end(), blocker) != e.blockers.end();
  }
  static const EpisodeAudit& ep0(const AuditResult& r) { return r.episodes.at(0); }
};

}  // namespace

TEST_F(Audit, ACleanRecordedSessionPasses) {
  const auto r = audit_folder(g_clean, "", {});
  ASSERT_EQ(r.episodes.size(), 2u);
  for (const auto& e : r.episodes) {
    EXPECT_TRUE(e.blockers.empty()) << e.id << ": " << (e.blockers.empty() ? "" : e.blockers[0]);
    EXPECT_FALSE(e.excluded());
    EXPECT_EQ(e.outcome, "success");
    EXPECT_GT(e.duration_s, 5.0);
    EXPECT_EQ(e.calibration_epochs, std::set<int64_t>{1});
  }
  EXPECT_FALSE(r.has_blockers());
}

TEST_F(Audit, MixedCalibrationEpochsAreABlocker) {
  const auto dir = crafted("epochs", {}, [](lcm::LogFile& out) {
    calibration_t c{};
    c.epoch = 7;
    c.base_from_device.orientation[0] = 1;
    std::vector<uint8_t> buf;
    encode_into(c, buf);
    lcm::LogEvent e{};
    e.timestamp = 1;
    e.channel = channel::kCalibration;
    e.datalen = static_cast<int32_t>(buf.size());
    e.data = buf.data();
    out.writeEvent(&e);
  });
  EXPECT_TRUE(has(ep0(audit_folder(dir, "", {})), "mixed_calibration_epochs"));
}

TEST_F(Audit, AGapLongerThanTheChannelsMaxAgeIsABlocker) {
  int64_t first = -1;
  const auto dir =
      crafted("gap", [&](const std::string& ch, const std::vector<uint8_t>& d) -> std::optional<std::vector<uint8_t>> {
        if (ch != channel::kState) return d;
        follower_state_t s;
        decode_only(d.data(), d.size(), s);
        if (first < 0) first = s.trace.utime_state;
        const int64_t t = s.trace.utime_state - first;
        if (t > 2'000'000 && t < 2'500'000) return std::nullopt;  // 0.5 s of state missing
        return d;
      });
  const auto r = audit_folder(dir, "", {});
  EXPECT_TRUE(has(ep0(r), "gap:TETHER_STATE"));
  EXPECT_TRUE(has(ep0(r), "manifest_mismatch")) << "the manifest no longer matches the log";
  EXPECT_TRUE(ep0(r).excluded());
  EXPECT_NEAR(ep0(r).max_gap_s, 0.5, 0.01);
}

// Heartbeats of every service share one channel: each is stamped by its own process, and two
// processes' messages reach the logger in the order they were sent, not stamped. Order is a
// property of one sender's stream (a live one-host session hit this: a mapper preempted between
// stamping and sending); two hosts' streams are on two clocks altogether.
std::optional<std::vector<uint8_t>> shift_heartbeat(const std::vector<uint8_t>& d, const std::string& service, Micros by_us,
                                                    int only_number = -1) {
  static int seen = 0;
  const auto [inner, n] = inner_message(d.data(), d.size());
  heartbeat_t h;
  if (decode_only(inner, n, h) || h.service != service) return d;
  if (only_number >= 0 && seen++ != only_number) return d;
  h.utime += by_us;
  std::vector<uint8_t> moved;
  encode_into(h, moved);
  std::vector<uint8_t> out = d;  // the payload in place (same size): the offline audit reads no MAC
  std::copy(moved.begin(), moved.end(), out.begin() + (inner - d.data()));
  return out;
}

TEST_F(Audit, HeartbeatsOfTwoSendersOutOfStampOrderAreNotABlockerButOneSendersAre) {
  const auto interleaved =
      crafted("hb_interleaved", [](const std::string& ch, const std::vector<uint8_t>& d) -> std::optional<std::vector<uint8_t>> {
        return ch == channel::kHeartbeat ? shift_heartbeat(d, "mapper", -3'000) : d;
      });
  const auto r = audit_folder(interleaved, "", {});
  EXPECT_FALSE(has(ep0(r), "non_monotonic_stamps:TETHER_HEARTBEAT")) << "the mapper's own stream is in order";
  const auto backwards =
      crafted("hb_backwards", [](const std::string& ch, const std::vector<uint8_t>& d) -> std::optional<std::vector<uint8_t>> {
        return ch == channel::kHeartbeat ? shift_heartbeat(d, "mapper", -500'000, 5) : d;
      });
  EXPECT_TRUE(has(ep0(audit_folder(backwards, "", {})), "non_monotonic_stamps:TETHER_HEARTBEAT"));
}

TEST_F(Audit, TargetsThatAreNotOnePerDeviceSampleAreABlocker) {
  int k = 0;
  const auto dir =
      crafted("inconsistent", [&](const std::string& ch, const std::vector<uint8_t>& d) -> std::optional<std::vector<uint8_t>> {
        if (ch == channel::kTarget && (k++ % 2) == 0) return std::nullopt;  // half the mapped targets gone
        return d;
      });
  const auto r = audit_folder(dir, "", {});
  EXPECT_TRUE(has(ep0(r), "raw_mapped_inconsistent"));
  bool warned = false;
  for (const auto& w : ep0(r).warnings) warned = warned || w.find("TETHER_TARGET samples missing") != std::string::npos;
  EXPECT_TRUE(warned) << "the seq gaps of the dropped targets are reported";
}

TEST_F(Audit, AGapOverTheMaxAgeButUnderTwiceItExcludesWithoutABlocker) {
  int64_t first = -1;
  const auto dir =
      crafted("shortgap", [&](const std::string& ch, const std::vector<uint8_t>& d) -> std::optional<std::vector<uint8_t>> {
        if (ch != channel::kTask) return d;
        task_state_t t;
        decode_only(d.data(), d.size(), t);
        if (first < 0) first = t.trace.utime_state;
        const int64_t dt = t.trace.utime_state - first;
        if (dt > 3'000'000 && dt < 3'130'000) return std::nullopt;  // 0.14 s gap: max age 0.1 s
        return d;
      });
  const auto r = audit_folder(dir, "", {});
  EXPECT_FALSE(has(ep0(r), "gap:TETHER_TASK"));
  bool excluded = false;
  for (const auto& x : ep0(r).exclusions) excluded = excluded || x.find("gap TETHER_TASK") != std::string::npos;
  EXPECT_TRUE(excluded);
  EXPECT_TRUE(ep0(r).excluded());
}

TEST_F(Audit, AMissingStreamIsABlocker) {
  const auto dir =
      crafted("missing", [](const std::string& ch, const std::vector<uint8_t>& d) -> std::optional<std::vector<uint8_t>> {
        if (ch == channel::kTask) return std::nullopt;
        return d;
      });
  EXPECT_TRUE(has(ep0(audit_folder(dir, "", {})), "missing_stream:TETHER_TASK"));
}

TEST_F(Audit, ClutchPeriodsRelabelledAsActionsAreABlocker) {
  // Someone "cleans" the data by turning the HOLD commands of clutch-released periods into
  // position commands (zero actions): the clutch periods stop being states.
  const auto dir =
      crafted("relabel", [](const std::string& ch, const std::vector<uint8_t>& d) -> std::optional<std::vector<uint8_t>> {
        if (ch != channel::kCommand) return d;
        joint_command_t c;
        decode_only(d.data(), d.size(), c);
        if (c.mode == joint_command_t::MODE_HOLD) c.mode = joint_command_t::MODE_POSITION;
        std::vector<uint8_t> out;
        encode_into(c, out);
        return out;
      });
  EXPECT_TRUE(has(ep0(audit_folder(dir, "", {})), "clutch_relabelled"));
}

TEST_F(Audit, SplitLeakageAndNearDuplicateLeakageAreBlockers) {
  const std::string split = g_clean + "_split.json";
  std::ofstream(split) << R"({"train": ["ep000000"], "valid": ["ep000000"]})";
  auto r = audit_folder(g_clean, split, {});
  EXPECT_NE(std::find(r.dataset_blockers.begin(), r.dataset_blockers.end(), "split_leakage:ep000000"), r.dataset_blockers.end());
  // Different episodes, but the same scene seed in train and valid.
  std::ofstream(split) << R"({"train": ["ep000000"], "valid": ["ep000001"]})";
  r = audit_folder(g_clean, split, {});
  EXPECT_NE(std::find(r.dataset_blockers.begin(), r.dataset_blockers.end(), "near_duplicate_leakage:seed_1"),
            r.dataset_blockers.end());
  EXPECT_TRUE(r.has_blockers());
  fs::remove(split);
}

TEST_F(Audit, ASlowCommandRateIsExcludedWithItsReasonAndKept) {
  int k = 0;
  const auto dir =
      crafted("rate", [&](const std::string& ch, const std::vector<uint8_t>& d) -> std::optional<std::vector<uint8_t>> {
        if (ch == channel::kCommand && (k++ % 4) == 0) return std::nullopt;  // 25% of commands lost: 375 of 500 Hz
        return d;
      });
  const auto r = audit_folder(dir, "", {});
  ASSERT_FALSE(ep0(r).exclusions.empty());
  EXPECT_NE(ep0(r).exclusions[0].find("command_rate"), std::string::npos) << ep0(r).exclusions[0];
  EXPECT_TRUE(fs::exists(dir + "/s/ep000000.lcmlog")) << "excluded episodes are kept";
}

TEST_F(Audit, ARemoteHostsClockNeverMeasuredBlocksAndALooseOneExcludes) {
  // The manifest of ep000000 says device samples came from another host (tether-logger's "clocks").
  auto with_clock = [&](const std::string& name, int64_t unmeasured, double uncertainty_us, int64_t steps) {
    const std::string dir = crafted(name, {});
    const std::string path = dir + "/s/ep000000.manifest.json";
    nlohmann::json m = nlohmann::json::parse(std::ifstream(path));
    m["clocks"] = {{"host", "robot"},
                   {"reference_host", "robot"},
                   {"remote_hosts",
                    {{{"host", "operator"},
                      {"method", unmeasured == 900 ? "" : "exchange"},
                      {"messages", 900},
                      {"unmeasured_messages", unmeasured},
                      {"worst_uncertainty_us", uncertainty_us},
                      {"offset_us", 1000.3725e6},
                      {"steps", steps}}}}};
    std::ofstream(path) << m.dump(2);
    return ep0(audit_folder(dir, "", {}));
  };
  const EpisodeAudit fine = with_clock("clock_fine", 0, 3100, 0);
  EXPECT_TRUE(fine.blockers.empty() && fine.exclusions.empty());
  EXPECT_EQ(fine.remote_hosts, std::vector<std::string>{"operator"});
  EXPECT_NEAR(fine.clock_uncertainty_ms, 3.1, 1e-9);
  EXPECT_TRUE(has(with_clock("clock_never", 900, 0, 0), "clock_unmeasured:operator"));
  const EpisodeAudit loose = with_clock("clock_loose", 0, 15'000, 0);
  ASSERT_EQ(loose.exclusions.size(), 1u);
  EXPECT_NE(loose.exclusions[0].find("+-15.0 ms > 10 ms"), std::string::npos) << loose.exclusions[0];
  const EpisodeAudit part = with_clock("clock_part", 40, 3100, 1);
  ASSERT_EQ(part.exclusions.size(), 2u);
  EXPECT_NE(part.exclusions[0].find("40 of 900"), std::string::npos) << part.exclusions[0];
  EXPECT_NE(part.exclusions[1].find("clock step on operator"), std::string::npos) << part.exclusions[1];
  EXPECT_TRUE(part.blockers.empty());
}

TEST_F(Audit, AFolderWithoutEpisodesIsAOneLineError) {
  EXPECT_THROW(audit_folder("/nonexistent", "", {}), std::runtime_error);
  const std::string empty = "/tmp/tether_audit_empty_" + std::to_string(getpid());
  fs::create_directories(empty);
  EXPECT_THROW(audit_folder(empty, "", {}), std::runtime_error);
  fs::remove_all(empty);
}

TEST_F(Audit, TheCollectionReportSummarisesTheFolderOnOnePage) {
  const auto dir =
      crafted("report", [](const std::string& ch, const std::vector<uint8_t>& d) -> std::optional<std::vector<uint8_t>> {
        if (ch == channel::kTask) return std::nullopt;  // one episode with a missing stream
        return d;
      });
  const auto r = audit_folder(dir, "", {});
  const std::string out = dir + "_report";
  write_collection_report(r, out);
  std::ifstream in(out + "/collection_report.md");
  const std::string md((std::istreambuf_iterator<char>(in)), {});
  EXPECT_NE(md.find("| episodes attempted | 2 |"), std::string::npos) << md;
  EXPECT_NE(md.find("| retained | 1 |"), std::string::npos);
  EXPECT_NE(md.find("| successes | 2 |"), std::string::npos);
  EXPECT_NE(md.find("- TETHER_TASK: 1 episodes"), std::string::npos);
  EXPECT_NE(md.find("missing_stream: 1"), std::string::npos);
  EXPECT_NE(md.find("| calibration epochs | 1 |"), std::string::npos);
  EXPECT_TRUE(fs::file_size(out + "/durations.png") > 1000);
  EXPECT_TRUE(fs::file_size(out + "/actions.png") > 1000);
  fs::remove_all(out);
}

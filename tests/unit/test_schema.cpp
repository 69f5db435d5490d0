// The wire schema: the fingerprint lock and the channel table.
#include <gtest/gtest.h>

#include <fstream>
#include <set>
#include <sstream>

#include "common/channels.hpp"
#include "common/fingerprint_lock.hpp"

using namespace tether;

namespace {
std::string read_file(const std::string& path) {
  std::ifstream in(path);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}
bool any_contains(const std::vector<std::string>& v, const std::string& needle) {
  for (const auto& s : v)
    if (s.find(needle) != std::string::npos) return true;
  return false;
}
}  // namespace

TEST(FingerprintLock, GeneratedTypesMatchTheCommittedLock) {
  const auto lock = parse_fingerprint_lock(read_file(std::string(TETHER_SOURCE_DIR) + "/lcmtypes/fingerprints.lock"));
  const auto errors = check_fingerprint_lock(generated_fingerprints(), lock);
  for (const auto& e : errors) ADD_FAILURE() << e;
  EXPECT_GE(lock.size(), 16u);
}

TEST(FingerprintLock, EditedTypeIsCaughtAndTheFixIsNamed) {
  auto gen = generated_fingerprints();
  auto lock = parse_fingerprint_lock(format_fingerprint_lock(gen));
  gen[0].fingerprint ^= 1;  // as if a field of the first type had been edited
  const auto errors = check_fingerprint_lock(gen, lock);
  ASSERT_EQ(errors.size(), 1u);
  EXPECT_NE(errors[0].find("changed"), std::string::npos);
  EXPECT_NE(errors[0].find(gen[0].type.substr(0, gen[0].type.size() - 2) + "_v2_t"), std::string::npos) << errors[0];
}

TEST(FingerprintLock, UnannouncedRemovedAndCollidingTypes) {
  auto gen = generated_fingerprints();
  auto lock = parse_fingerprint_lock(format_fingerprint_lock(gen));
  auto with_new = gen;
  with_new.push_back({"tether.new_thing_t", 0x1234});
  EXPECT_TRUE(any_contains(check_fingerprint_lock(with_new, lock), "tether.new_thing_t is not in the lock"));
  auto without = gen;
  without.pop_back();
  EXPECT_TRUE(any_contains(check_fingerprint_lock(without, lock), "no longer generated"));
  auto colliding = gen;
  colliding.push_back({"tether.pose_v2_t", gen[0].fingerprint});
  lock["tether.pose_v2_t"] = gen[0].fingerprint;
  EXPECT_TRUE(any_contains(check_fingerprint_lock(colliding, lock), "share fingerprint"));
}

TEST(FingerprintLock, ParseErrorsHaveLineNumbers) {
  try {
    parse_fingerprint_lock("# c\ntether.a_t 0x0000000000000001\ntether.b_t 12\n", "x.lock");
    FAIL();
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("x.lock:3"), std::string::npos) << e.what();
  }
  EXPECT_THROW(parse_fingerprint_lock("tether.a_t 0x0000000000000001\ntether.a_t 0x0000000000000002\n"), std::runtime_error);
}

TEST(ChannelTable, EveryChannelNamesAGeneratedTypeWithItsFingerprint) {
  std::map<std::string, uint64_t> gen;
  for (const auto& t : generated_fingerprints()) gen[t.type] = t.fingerprint;
  std::set<std::string_view> names;
  for (const auto& c : channel_table()) {
    EXPECT_TRUE(names.insert(c.name).second) << "duplicate " << c.name;
    ASSERT_TRUE(gen.count(std::string(c.type))) << c.name << " has unknown type " << c.type;
    EXPECT_EQ(gen[std::string(c.type)], static_cast<uint64_t>(c.fingerprint())) << c.name;
    EXPECT_GE(c.nominal_rate_hz, 0);
    if (c.nominal_rate_hz > 0) {
      EXPECT_GT(c.max_age_s, 1.0 / c.nominal_rate_hz) << c.name;
    }
  }
}

TEST(ChannelTable, HasTheCoreChannelsOfTheDesign) {
  for (const char* n : {"TETHER_DEVICE", "TETHER_TARGET", "TETHER_COMMAND", "TETHER_STATE", "TETHER_TASK", "TETHER_CAMERA_FRONT",
                        "TETHER_CAMERA_WRIST", "TETHER_AUTHORITY", "TETHER_WATCHDOG", "TETHER_OPERATOR", "TETHER_EPISODE",
                        "TETHER_CALIBRATION", "TETHER_HEARTBEAT", "TETHER_PROCESS", "TETHER_FAULT"})
    EXPECT_NE(find_channel(n), nullptr) << n;
  EXPECT_EQ(find_channel("TETHER_CAMERA_FRONT")->type, "tether.image_t");
  EXPECT_EQ(find_channel("TETHER_CAMERA_"), nullptr);  // a prefix alone is not a channel
  EXPECT_EQ(find_channel("SOMETHING_ELSE"), nullptr);
}

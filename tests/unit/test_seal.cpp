// Sealed channels: the envelope is tether.sealed_t, every altered byte or wrong key is refused
// before decoding, replays and stale stamps are refused, keys load strictly and rotate by id.
#include <gtest/gtest.h>

#include <sodium.h>
#include <sys/stat.h>

#include <filesystem>
#include <fstream>
#include <random>
#include <thread>

#include <tether/sealed_t.hpp>

#include "common/channels.hpp"
#include "common/hmac_sha256.hpp"
#include "common/runtime.hpp"
#include "common/seal.hpp"
#include "common/transport/lcm_bus.hpp"

using namespace tether;
namespace fs = std::filesystem;

namespace {

constexpr Micros kNow = 50'000'000;

std::vector<uint8_t> sealed_bytes(Sealer& s, const std::string& channel, const std::vector<uint8_t>& payload, Micros now = kNow) {
  std::vector<uint8_t> out;
  s.seal(channel, payload.data(), payload.size(), now, out);
  return out;
}

std::vector<uint8_t> command_payload() {
  joint_command_t c{};
  c.seq = 7;
  c.owner = "servo@h:1:2";
  c.num_joints = 2;
  c.position = {0.1, 0.2};
  c.velocity = {0, 0};
  c.joint_names = {"a", "b"};
  std::vector<uint8_t> b;
  encode_into(c, b);
  return b;
}

BusKey key_with(int32_t id, uint8_t fill) {
  BusKey k;
  k.id = id;
  k.bytes.fill(fill);
  return k;
}

struct TempDir {
  fs::path path = fs::temp_directory_path() /
                  ("tether-seal-" + std::to_string(getpid()) + "-" + std::to_string(reinterpret_cast<uintptr_t>(this)));
  TempDir() { fs::create_directories(path); }
  ~TempDir() { fs::remove_all(path); }
};

}  // namespace

// The MAC is plain HMAC-SHA-256: libsodium's independent implementation (portable C, no SHA
// extensions) agrees on random keys, lengths across the 64-byte block edges, and splits.
TEST(HmacSha256, AgreesWithAnIndependentImplementation) {
  ASSERT_GE(sodium_init(), 0);
  std::mt19937 rng(19);
  for (int trial = 0; trial < 400; ++trial) {
    std::array<uint8_t, kHmacSha256KeyBytes> key;
    for (auto& b : key) b = static_cast<uint8_t>(rng());
    const size_t n = static_cast<size_t>(trial % 200);
    std::vector<uint8_t> msg(n);
    for (auto& b : msg) b = static_cast<uint8_t>(rng());
    const size_t cut1 = n ? rng() % (n + 1) : 0, cut2 = cut1 + (n - cut1 ? rng() % (n - cut1 + 1) : 0);
    uint8_t ours[kHmacSha256Bytes], theirs[crypto_auth_hmacsha256_BYTES];
    HmacSha256(key).mac(msg.data(), cut1, msg.data() + cut1, cut2 - cut1, msg.data() + cut2, n - cut2, ours);
    crypto_auth_hmacsha256(theirs, msg.data(), n, key.data());
    ASSERT_EQ(0, std::memcmp(ours, theirs, sizeof ours)) << "length " << n << " split " << cut1 << "/" << cut2;
  }
}

TEST(HmacSha256, ThreadsComputingAtOnceGetTheSameMacs) {
  std::array<uint8_t, kHmacSha256KeyBytes> key{};
  key.fill(0x42);
  const HmacSha256 shared(key);
  std::vector<uint8_t> msg(300, 0x17);
  uint8_t expected[kHmacSha256Bytes];
  shared.mac(msg.data(), msg.size(), nullptr, 0, nullptr, 0, expected);
  std::atomic<int> wrong{0};
  std::vector<std::thread> threads;
  for (int t = 0; t < 4; ++t)
    threads.emplace_back([&] {
      uint8_t out[kHmacSha256Bytes];
      for (int i = 0; i < 5000; ++i) {
        shared.mac(msg.data(), 100, msg.data() + 100, 100, msg.data() + 200, 100, out);
        if (std::memcmp(out, expected, sizeof out) != 0) ++wrong;
      }
    });
  for (auto& th : threads) th.join();
  EXPECT_EQ(wrong.load(), 0);
}

// The wire definition a third-party verifier can rebuild: the last 32 bytes of the envelope are
// HMAC-SHA-256(key, u32 big-endian channel length | channel | every envelope byte before them).
TEST(Seal, TheMacIsHmacSha256OverTheChannelAndTheEnvelope) {
  ASSERT_GE(sodium_init(), 0);
  auto ring = Keyring::lockstep();
  Sealer s(ring, "servo@h:1:2", 5);
  const auto wire = sealed_bytes(s, channel::kCommand, command_payload());
  const std::string ch = channel::kCommand;
  std::vector<uint8_t> input = {0, 0, 0, static_cast<uint8_t>(ch.size())};
  input.insert(input.end(), ch.begin(), ch.end());
  input.insert(input.end(), wire.begin(), wire.end() - kBusMacBytes);
  uint8_t expected[crypto_auth_hmacsha256_BYTES];
  crypto_auth_hmacsha256(expected, input.data(), input.size(), ring->current().bytes.data());
  EXPECT_EQ(0, std::memcmp(expected, wire.data() + wire.size() - kBusMacBytes, kBusMacBytes));
}

TEST(Seal, TheEnvelopeIsSealedTWithThePayloadInside) {
  Sealer s(Keyring::lockstep(), "servo@h:1:2", 123);
  const auto payload = command_payload();
  const auto wire = sealed_bytes(s, channel::kCommand, payload);
  sealed_t env;
  ASSERT_EQ(env.decode(wire.data(), 0, static_cast<int>(wire.size())), static_cast<int>(wire.size()));
  EXPECT_EQ(env.key_id, 1);
  EXPECT_EQ(env.epoch, 123);
  EXPECT_EQ(env.seq, 1);
  EXPECT_EQ(env.utime, kNow);
  EXPECT_EQ(env.sender, "servo@h:1:2");
  EXPECT_EQ(std::vector<uint8_t>(env.payload.begin(), env.payload.end()), payload);
  // decode_only (the offline readers' path) sees the inner command.
  joint_command_t c;
  EXPECT_FALSE(decode_only(wire.data(), wire.size(), c));
  EXPECT_EQ(c.seq, 7);
  // The runtime's post-verification decode refuses an envelope: no nested unwrapping.
  EXPECT_EQ(decode_plain(wire.data(), wire.size(), c)->code, "wrong_fingerprint");
}

TEST(Seal, OpensWhatItSealedAndNamesTheSender) {
  auto ring = Keyring::lockstep();
  Sealer s(ring, "servo@h:1:2", 5);
  Verifier v(ring);
  const auto payload = command_payload();
  const auto wire = sealed_bytes(s, channel::kCommand, payload);
  SealedView view;
  ASSERT_FALSE(v.open(channel::kCommand, wire.data(), wire.size(), kNow, view));
  EXPECT_EQ(view.sender, "servo@h:1:2");
  EXPECT_EQ(std::vector<uint8_t>(view.payload, view.payload + view.payload_size), payload);
}

TEST(Seal, EveryAlteredByteIsRefusedAndNeverOpens) {
  auto ring = Keyring::lockstep();
  Sealer s(ring, "servo@h:1:2", 5);
  const auto wire = sealed_bytes(s, channel::kCommand, command_payload());
  for (size_t i = 0; i < wire.size(); ++i) {
    for (uint8_t flip : {uint8_t{0x01}, uint8_t{0x80}}) {
      Verifier v(ring);
      auto bad = wire;
      bad[i] ^= flip;
      SealedView view;
      auto r = v.open(channel::kCommand, bad.data(), bad.size(), kNow, view);
      ASSERT_TRUE(r) << "byte " << i << " flipped by " << int(flip) << " still opened";
      EXPECT_TRUE(r->code == "bad_mac" || r->code == "malformed_seal" || r->code == "unsealed" || r->code == "unknown_sender")
          << r->code;
    }
  }
  // Truncated or extended: refused too.
  for (size_t n : {size_t{0}, size_t{7}, size_t{8}, size_t{40}, wire.size() - 1}) {
    Verifier v(ring);
    SealedView view;
    EXPECT_TRUE(v.open(channel::kCommand, wire.data(), n, kNow, view)) << n;
  }
  auto longer = wire;
  longer.push_back(0);
  Verifier v(ring);
  SealedView view;
  EXPECT_EQ(v.open(channel::kCommand, longer.data(), longer.size(), kNow, view)->code, "malformed_seal");
}

TEST(Seal, TheChannelIsPartOfTheMac) {
  auto ring = Keyring::lockstep();
  Sealer s(ring, "servo@h:1:2", 5);
  Verifier v(ring);
  const auto wire = sealed_bytes(s, channel::kCommand, command_payload());
  SealedView view;
  // A valid command moved onto another sealed channel (or a prefix of the name) is a forgery.
  EXPECT_EQ(v.open(channel::kTarget, wire.data(), wire.size(), kNow, view)->code, "bad_mac");
  EXPECT_EQ(v.open("TETHER_COMMANDX", wire.data(), wire.size(), kNow, view)->code, "bad_mac");
}

TEST(Seal, AnotherKeyIsABadMacAndAnUnknownKeyIdIsAnUnknownSender) {
  auto mine = Keyring::from_keys({key_with(1, 0x11)});
  Verifier v(mine);
  Sealer same_id(Keyring::from_keys({key_with(1, 0x22)}), "x", 1);
  Sealer other_id(Keyring::from_keys({key_with(9, 0x11)}), "x", 1);
  SealedView view;
  auto a = sealed_bytes(same_id, channel::kCommand, command_payload());
  EXPECT_EQ(v.open(channel::kCommand, a.data(), a.size(), kNow, view)->code, "bad_mac");
  auto b = sealed_bytes(other_id, channel::kCommand, command_payload());
  EXPECT_EQ(v.open(channel::kCommand, b.data(), b.size(), kNow, view)->code, "unknown_sender");
  const auto plain = command_payload();
  EXPECT_EQ(v.open(channel::kCommand, plain.data(), plain.size(), kNow, view)->code, "unsealed");
}

TEST(Seal, ReplaysAreRefusedReorderingInsideTheWindowIsNot) {
  auto ring = Keyring::lockstep();
  Sealer s(ring, "servo@h:1:2", 5);
  std::vector<std::vector<uint8_t>> sent;
  for (int i = 0; i < 100; ++i) sent.push_back(sealed_bytes(s, channel::kCommand, command_payload()));
  Verifier v(ring);
  SealedView view;
  auto open = [&](const std::vector<uint8_t>& w) {
    auto r = v.open(channel::kCommand, w.data(), w.size(), kNow, view);
    return r ? r->code : std::string("ok");
  };
  EXPECT_EQ(open(sent[10]), "ok");
  EXPECT_EQ(open(sent[10]), "replayed");  // the same message twice
  EXPECT_EQ(open(sent[12]), "ok");
  EXPECT_EQ(open(sent[11]), "ok");  // late, inside the window, first time
  EXPECT_EQ(open(sent[11]), "replayed");
  EXPECT_EQ(open(sent[90]), "ok");
  EXPECT_EQ(open(sent[30]), "ok");        // 60 behind: still inside the 64-wide window
  EXPECT_EQ(open(sent[20]), "replayed");  // 70 behind: older than the window
  EXPECT_EQ(open(sent[90]), "replayed");
  // A restart of the sender (a later epoch) opens a new window; the old epoch is then refused.
  Sealer restarted(ring, "servo@h:1:2", 6);
  const auto fresh = sealed_bytes(restarted, channel::kCommand, command_payload());
  EXPECT_EQ(open(fresh), "ok");
  EXPECT_EQ(open(sent[99]), "replayed");
}

TEST(Seal, StaleAndFutureStampsAreRefusedAfterTheMac) {
  auto ring = Keyring::lockstep();
  Sealer s(ring, "a", 1);
  Verifier v(ring, 1'000'000);
  SealedView view;
  auto old = sealed_bytes(s, channel::kAuthority, command_payload(), kNow - 1'000'001);
  EXPECT_EQ(v.open(channel::kAuthority, old.data(), old.size(), kNow, view)->code, "stale");
  auto future = sealed_bytes(s, channel::kAuthority, command_payload(), kNow + 1'000'001);
  EXPECT_EQ(v.open(channel::kAuthority, future.data(), future.size(), kNow, view)->code, "stale");
  auto edge = sealed_bytes(s, channel::kAuthority, command_payload(), kNow - 1'000'000);
  EXPECT_FALSE(v.open(channel::kAuthority, edge.data(), edge.size(), kNow, view));
}

TEST(Seal, TheTableSealsTheMotionPathAndNotTheCameras) {
  for (const char* c :
       {channel::kDevice, channel::kTarget, channel::kCommand, channel::kState, channel::kAuthority, channel::kLease,
        channel::kOperator, channel::kEpisode, channel::kCalibration, channel::kHeartbeat, channel::kProcess, channel::kProcessV2,
        channel::kJointTarget, channel::kHandTarget, channel::kDeviceUpstream})
    EXPECT_TRUE(is_sealed_channel(c)) << c;
  EXPECT_FALSE(is_sealed_channel(channel::kCameraFront));
  EXPECT_FALSE(is_sealed_channel("SOMETHING_ELSE"));
}

TEST(Keys, AKeyFileReadableByOthersIsRefusedWithOneLine) {
  TempDir d;
  const auto path = (d.path / "bus.key").string();
  write_keyring(path, {random_bus_key(1)});
  EXPECT_EQ(fs::status(path).permissions() & fs::perms::all, fs::perms::owner_read | fs::perms::owner_write);
  EXPECT_EQ(Keyring::load(path)->current().id, 1);
  chmod(path.c_str(), 0640);
  try {
    Keyring::load(path);
    FAIL() << "a group-readable key file was accepted";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("chmod 600 " + path), std::string::npos) << e.what();
    EXPECT_EQ(std::string(e.what()).find('\n'), std::string::npos);
  }
  chmod(path.c_str(), 0604);
  EXPECT_THROW(Keyring::load(path), std::runtime_error);
}

TEST(Keys, MissingOrMalformedFilesAreRefusedByName) {
  TempDir d;
  const auto missing = (d.path / "none.key").string();
  try {
    Keyring::load(missing);
    FAIL();
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("tether-keys generate " + missing), std::string::npos) << e.what();
  }
  auto write = [&](const std::string& text) {
    const auto p = (d.path / "k").string();
    fs::remove(p);
    std::ofstream(p) << text;
    chmod(p.c_str(), 0600);
    return p;
  };
  EXPECT_THROW(Keyring::load(write("# only a comment\n")), std::runtime_error);
  EXPECT_THROW(Keyring::load(write("1 abcd\n")), std::runtime_error);
  EXPECT_THROW(Keyring::load(write("0 " + std::string(64, 'a') + "\n")), std::runtime_error);
  EXPECT_THROW(Keyring::load(write("1 " + std::string(63, 'a') + "g\n")), std::runtime_error);
  EXPECT_THROW(Keyring::load(write("1 " + std::string(64, 'a') + "\n1 " + std::string(64, 'b') + "\n")), std::runtime_error);
  auto ok = Keyring::load(write("# c\n3 " + std::string(64, 'a') + "\n\n7 " + std::string(64, 'B') + " # newest\n"));
  EXPECT_EQ(ok->keys().size(), 2u);
  EXPECT_EQ(ok->current().id, 7);
}

TEST(Keys, RotationByKeyIdKeepsTheLoopTalking) {
  TempDir d;
  const auto path = (d.path / "bus.key").string();
  const BusKey k1 = random_bus_key(1), k2 = random_bus_key(2);
  write_keyring(path, {k1});
  auto sender_ring = Keyring::load(path);
  auto receiver_ring = Keyring::load(path);
  Sealer s(sender_ring, "servo", 1);
  Verifier v(receiver_ring);
  SealedView view;
  auto w1 = sealed_bytes(s, channel::kCommand, command_payload());
  ASSERT_FALSE(v.open(channel::kCommand, w1.data(), w1.size(), kNow, view));
  // Rotate: the sender picks the new key up first; the receiver meets key id 2 and re-reads.
  write_keyring(path, {k1, k2});
  bool changed = false;
  EXPECT_FALSE(sender_ring->reload_if_changed(&changed));
  EXPECT_TRUE(changed);
  EXPECT_EQ(sender_ring->current().id, 2);
  auto w2 = sealed_bytes(s, channel::kCommand, command_payload(), kNow + 2'000'000);
  EXPECT_FALSE(v.open(channel::kCommand, w2.data(), w2.size(), kNow + 2'000'000, view));
  // A refused rewrite (now group-readable) keeps the keys in use and says why.
  chmod(path.c_str(), 0644);
  write_keyring(path + ".new", {k2});
  fs::rename(path + ".new", path);
  chmod(path.c_str(), 0644);
  auto err = receiver_ring->reload_if_changed(&changed);
  ASSERT_TRUE(err);
  EXPECT_NE(err->find("keeping the keys in use"), std::string::npos);
  EXPECT_EQ(receiver_ring->keys().size(), 2u);
  // Retire key 1: a message sealed with it no longer opens.
  chmod(path.c_str(), 0600);
  fs::last_write_time(path, fs::file_time_type::clock::now() + std::chrono::seconds(1));
  EXPECT_FALSE(receiver_ring->reload_if_changed(&changed));
  EXPECT_TRUE(changed);
  Sealer old(Keyring::from_keys({k1}), "servo", 1);
  auto w3 = sealed_bytes(old, channel::kCommand, command_payload(), kNow + 2'000'000);
  EXPECT_EQ(v.open(channel::kCommand, w3.data(), w3.size(), kNow + 2'000'000, view)->code, "unknown_sender");
}

namespace {
class CommandSink final : public Node {
 public:
  std::string service_name() const override { return "sink"; }
  void setup(NodeContext& ctx) override {
    ctx.subscribe<joint_command_t>(channel::kCommand, [this](const joint_command_t& c, const ReceiveInfo& info) {
      seqs.push_back(c.seq);
      senders.emplace_back(info.sender);
    });
  }
  std::vector<int64_t> seqs;
  std::vector<std::string> senders;
};
class CommandSource final : public Node {
 public:
  std::string service_name() const override { return "source"; }
  void setup(NodeContext& ctx) override {
    ctx.add_timer("send", 1000, [this, &ctx](Micros) {
      joint_command_t c{};
      c.seq = ++seq;
      c.owner = "servo";
      c.num_joints = 1;
      c.position = {0.0};
      c.velocity = {0.0};
      c.joint_names = {"j"};
      ctx.publish(channel::kCommand, c);
    });
  }
  int64_t seq = 0;
};
}  // namespace

TEST(SealedRuntime, NodesTalkSealedAndAPlainForgeryIsCountedNotDelivered) {
  Lockstep ls;
  CommandSource src;
  CommandSink sink;
  ls.add(src);
  NodeContext& sink_ctx = ls.add(sink);
  ls.run_for(5000);
  ASSERT_GE(sink.seqs.size(), 5u);
  EXPECT_EQ(sink.senders.front(), "source@lockstep");
  const size_t heard = sink.seqs.size();
  // A forger without the key: a plain command, and one sealed with another key.
  const auto plain = command_payload();
  ls.bus().publish(channel::kCommand, plain.data(), static_cast<unsigned>(plain.size()));
  Sealer forger(Keyring::from_keys({key_with(1, 0x77)}), "source@lockstep", 1);
  const auto forged = sealed_bytes(forger, channel::kCommand, plain, ls.now_us());
  ls.bus().publish(channel::kCommand, forged.data(), static_cast<unsigned>(forged.size()));
  ls.drain();
  EXPECT_EQ(sink.seqs.size(), heard);
  EXPECT_EQ(sink_ctx.counters().get("rx.TETHER_COMMAND.unsealed"), 1);
  EXPECT_EQ(sink_ctx.counters().get("rx.TETHER_COMMAND.bad_mac"), 1);
}

TEST(SealedRuntime, ANodeWithoutAKeyCannotSubscribeOrPublishASealedChannel) {
  LcmBus bus("memq://");
  ManualClock clock(1000);
  NodeOptions no_key;
  NodeContext ctx(bus, clock, "x", "x@1", 0, no_key);
  EXPECT_THROW(ctx.subscribe<joint_command_t>(channel::kCommand, [](const joint_command_t&, const ReceiveInfo&) {}),
               std::runtime_error);
  EXPECT_THROW(ctx.publish(channel::kCommand, joint_command_t{}), std::runtime_error);
  // An unsealed channel needs no key.
  EXPECT_NO_THROW(ctx.subscribe<image_t>(channel::kCameraFront, [](const image_t&, const ReceiveInfo&) {}));
  RealtimeOptions rt;
  rt.key_file = "";
  try {
    load_bus_keys(rt.key_file);
    FAIL();
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("TETHER_BUS_KEY"), std::string::npos);
  }
}

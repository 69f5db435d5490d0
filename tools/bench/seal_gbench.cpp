// tether-bench-seal: what sealing costs per message (common/seal.hpp), with Google Benchmark:
// sealing and opening (verify + replay window) a follower command, a follower state and a
// heartbeat as the loop sends them, beside encoding and decoding the same message unsealed in
// the same run, and refusing a forgery (bad MAC) and a plain message. Standard Google Benchmark
// flags apply (--benchmark_format=json, --benchmark_out=FILE, --benchmark_repetitions=N).
#include <benchmark/benchmark.h>
#include <sodium.h>

#include "common/channels.hpp"
#include "common/decode.hpp"
#include "common/hmac_sha256.hpp"
#include "common/seal.hpp"

namespace {

using namespace tether;

joint_command_t command7() {
  joint_command_t c{};
  c.seq = 1;
  c.owner = "servo@bench-host:12345:1000000";
  c.num_joints = 7;
  for (int i = 0; i < 7; ++i) c.joint_names.push_back("joint" + std::to_string(i + 1));
  c.position.assign(7, 0.1);
  c.velocity.assign(7, 0.0);
  c.nearest_pair = "link4:table";
  return c;
}

follower_state_t state7() {
  follower_state_t s{};
  s.robot = "arm7";
  s.num_joints = 7;
  for (int i = 0; i < 7; ++i) s.joint_names.push_back("joint" + std::to_string(i + 1));
  s.position.assign(7, 0.1);
  s.velocity.assign(7, 0.0);
  s.effort.assign(7, 0.0);
  s.tcp_pose = identity_pose();
  s.accepted_owner = "servo@bench-host:12345:1000000";
  return s;
}

heartbeat_t heartbeat40() {
  heartbeat_t h{};
  h.service = "follower-sim";
  h.instance = "follower-sim@bench-host:12345:1000000";
  h.status_text = "ok";
  for (int i = 0; i < 40; ++i) {
    h.counter_names.push_back("rx.TETHER_COUNTER_" + std::to_string(i) + ".ok");
    h.counter_values.push_back(i * 1000);
  }
  h.num_counters = 40;
  return h;
}

template <class Msg>
std::vector<uint8_t> encoded(const Msg& m) {
  std::vector<uint8_t> b;
  encode_into(m, b);
  return b;
}

constexpr Micros kNow = 10'000'000;
[[maybe_unused]] const int kSodiumReady = sodium_init();  // every benchmark with the implementations libsodium picks

// Plain: encode (the sender) and decode (the receiver), the work that exists without sealing.
template <class Msg>
void plain(benchmark::State& st, Msg m) {
  std::vector<uint8_t> buf;
  Msg out;
  for (auto _ : st) {
    encode_into(m, buf);
    benchmark::DoNotOptimize(decode_plain(buf.data(), buf.size(), out));
  }
  st.counters["bytes"] = static_cast<double>(buf.size());
}

// Sealed: encode, seal, open (key id, MAC, freshness, replay window), decode the inner message.
template <class Msg>
void sealed(benchmark::State& st, Msg m, const char* channel) {
  auto ring = Keyring::from_keys({random_bus_key(1)});
  Sealer sealer(ring, "servo@bench-host:12345:1000000", 1);
  Verifier verifier(ring);
  std::vector<uint8_t> buf, wire;
  Msg out;
  SealedView v;
  for (auto _ : st) {
    encode_into(m, buf);
    sealer.seal(channel, buf.data(), buf.size(), kNow, wire);
    if (verifier.open(channel, wire.data(), wire.size(), kNow, v)) st.SkipWithError("a sealed message did not open");
    benchmark::DoNotOptimize(decode_plain(v.payload, v.payload_size, out));
  }
  st.counters["bytes"] = static_cast<double>(wire.size());
}

// The sender's half alone: seal an encoded command (the receiver's half is sealed - seal - plain).
void seal_only(benchmark::State& st) {
  auto ring = Keyring::from_keys({random_bus_key(1)});
  Sealer sealer(ring, "servo@bench-host:12345:1000000", 1);
  const auto inner = encoded(command7());
  std::vector<uint8_t> wire;
  for (auto _ : st) {
    sealer.seal(channel::kCommand, inner.data(), inner.size(), kNow, wire);
    benchmark::DoNotOptimize(wire.data());
  }
}

// A forgery: the receiver's cost to refuse it (the MAC is computed; nothing is decoded).
void refuse_bad_mac(benchmark::State& st) {
  Sealer forger(Keyring::from_keys({random_bus_key(1)}), "servo@bench-host:12345:1000000", 1);
  Verifier verifier(Keyring::from_keys({random_bus_key(1)}));
  const auto inner = encoded(command7());
  std::vector<uint8_t> wire;
  forger.seal(channel::kCommand, inner.data(), inner.size(), kNow, wire);
  SealedView v;
  for (auto _ : st) benchmark::DoNotOptimize(verifier.open(channel::kCommand, wire.data(), wire.size(), kNow, v));
}

void refuse_unsealed(benchmark::State& st) {
  Verifier verifier(Keyring::from_keys({random_bus_key(1)}));
  const auto inner = encoded(command7());
  SealedView v;
  for (auto _ : st) benchmark::DoNotOptimize(verifier.open(channel::kCommand, inner.data(), inner.size(), kNow, v));
}

// The MAC primitive alone over a sealed command's bytes: HMAC-SHA-256 by OpenSSL (what seals,
// common/hmac_sha256.hpp) beside what libsodium offers: its portable HMAC-SHA-256, its
// HMAC-SHA-512-256 (crypto_auth) and keyed BLAKE2b-256. Each with its key hashed once.
void mac_hmac_sha256_openssl(benchmark::State& st) {
  const auto bytes = encoded(command7());
  std::array<uint8_t, kHmacSha256KeyBytes> key{1};
  uint8_t mac[32];
  const HmacSha256 keyed(key);
  for (auto _ : st) {
    keyed.mac(bytes.data(), bytes.size(), nullptr, 0, nullptr, 0, mac);
    benchmark::DoNotOptimize(mac);
  }
}
// libsodium's MACs, each keyed once and copied per message: init(state, key), then per message
// update(state, bytes, n) and final(state, mac).
template <class State, class Init, class Update, class Final>
void mac_sodium(benchmark::State& st, Init init, Update update, Final final) {
  const auto bytes = encoded(command7());
  uint8_t key[32] = {1}, mac[32];
  State keyed;
  init(&keyed, key);
  for (auto _ : st) {
    State s = keyed;
    update(&s, bytes.data(), bytes.size());
    final(&s, mac);
    benchmark::DoNotOptimize(mac);
  }
}
void mac_hmac_sha256_sodium(benchmark::State& st) {
  mac_sodium<crypto_auth_hmacsha256_state>(
      st, [](auto* s, const uint8_t* k) { crypto_auth_hmacsha256_init(s, k, 32); }, crypto_auth_hmacsha256_update,
      crypto_auth_hmacsha256_final);
}
void mac_hmac_sha512_256(benchmark::State& st) {
  mac_sodium<crypto_auth_hmacsha512256_state>(
      st, [](auto* s, const uint8_t* k) { crypto_auth_hmacsha512256_init(s, k, 32); }, crypto_auth_hmacsha512256_update,
      crypto_auth_hmacsha512256_final);
}
void mac_blake2b_256(benchmark::State& st) {
  mac_sodium<crypto_generichash_state>(
      st, [](auto* s, const uint8_t* k) { crypto_generichash_init(s, k, 32, 32); }, crypto_generichash_update,
      [](auto* s, uint8_t* mac) { crypto_generichash_final(s, mac, 32); });
}

// What per-sender identity would cost the receiver: an Ed25519 signature check over a command.
void verify_ed25519(benchmark::State& st) {
  const auto bytes = encoded(command7());
  unsigned char pk[crypto_sign_PUBLICKEYBYTES], sk[crypto_sign_SECRETKEYBYTES], sig[crypto_sign_BYTES];
  crypto_sign_keypair(pk, sk);
  crypto_sign_detached(sig, nullptr, bytes.data(), bytes.size(), sk);
  for (auto _ : st) benchmark::DoNotOptimize(crypto_sign_verify_detached(sig, bytes.data(), bytes.size(), pk));
}

}  // namespace

BENCHMARK(verify_ed25519);
BENCHMARK(mac_hmac_sha256_openssl);
BENCHMARK(mac_hmac_sha256_sodium);
BENCHMARK(mac_hmac_sha512_256);
BENCHMARK(mac_blake2b_256);
BENCHMARK_CAPTURE(plain, command, command7());
BENCHMARK_CAPTURE(sealed, command, command7(), channel::kCommand);
BENCHMARK_CAPTURE(plain, state, state7());
BENCHMARK_CAPTURE(sealed, state, state7(), channel::kState);
BENCHMARK_CAPTURE(plain, heartbeat, heartbeat40());
BENCHMARK_CAPTURE(sealed, heartbeat, heartbeat40(), channel::kHeartbeat);
BENCHMARK(seal_only);
BENCHMARK(refuse_bad_mac);
BENCHMARK(refuse_unsealed);
BENCHMARK_MAIN();

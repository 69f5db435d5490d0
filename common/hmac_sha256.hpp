#pragma once
// HMAC-SHA-256 (RFC 2104) for the sealed bus (common/seal.hpp), computed by OpenSSL's SHA-256,
// which uses the CPU's SHA extensions where it has them (SHA-NI here: ~0.4 us over a sealed
// command, against ~1.4-1.8 us for libsodium's portable HMAC-SHA-256 and ~1.1 us for its keyed
// BLAKE2b; without the extensions ~1.0 us; tether-bench-seal prints them). The key's inner and outer pad blocks are hashed once,
// when the key is loaded, so a message costs its own blocks plus one outer block.
#include <array>
#include <cstddef>
#include <cstdint>
#include <memory>

namespace tether {

inline constexpr size_t kHmacSha256KeyBytes = 32;  // the bus key (HMAC allows any length; ours is fixed)
inline constexpr size_t kHmacSha256Bytes = 32;

class HmacSha256 {
 public:
  // Throws std::runtime_error when OpenSSL offers no SHA-256 (a FIPS-only build without it).
  explicit HmacSha256(const std::array<uint8_t, kHmacSha256KeyBytes>& key);
  ~HmacSha256();
  HmacSha256(HmacSha256&&) noexcept;
  HmacSha256& operator=(HmacSha256&&) noexcept;
  HmacSha256(const HmacSha256&) = delete;
  HmacSha256& operator=(const HmacSha256&) = delete;

  // One MAC over the concatenation of up to three byte ranges (the seal's length prefix,
  // channel name and envelope), without copying them together. Thread-safe: the working
  // digest state is per thread.
  void mac(const uint8_t* a, size_t a_size, const uint8_t* b, size_t b_size, const uint8_t* c, size_t c_size,
           uint8_t out[kHmacSha256Bytes]) const;

 private:
  struct Pads;  // OpenSSL digest states after the inner and the outer pad block
  std::unique_ptr<Pads> pads_;
};

}  // namespace tether

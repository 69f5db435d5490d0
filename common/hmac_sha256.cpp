#include "common/hmac_sha256.hpp"

#include <openssl/crypto.h>
#include <openssl/evp.h>

#include <cstring>
#include <stdexcept>

namespace tether {

namespace {

constexpr size_t kSha256Block = 64;

struct MdCtxFree {
  void operator()(EVP_MD_CTX* c) const { EVP_MD_CTX_free(c); }
};
using MdCtx = std::unique_ptr<EVP_MD_CTX, MdCtxFree>;

// Fetched once: the implicit fetch inside EVP_DigestInit_ex would look the algorithm up on
// every init.
const EVP_MD* sha256() {
  static EVP_MD* md = EVP_MD_fetch(nullptr, "SHA256", nullptr);
  if (!md) throw std::runtime_error("OpenSSL offers no SHA-256 (needed by the sealed bus)");
  return md;
}

MdCtx padded(const std::array<uint8_t, kHmacSha256KeyBytes>& key, uint8_t pad_byte) {
  MdCtx ctx(EVP_MD_CTX_new());
  uint8_t block[kSha256Block];
  std::memset(block, pad_byte, sizeof block);
  for (size_t i = 0; i < key.size(); ++i) block[i] ^= key[i];
  const bool ok =
      ctx && EVP_DigestInit_ex(ctx.get(), sha256(), nullptr) == 1 && EVP_DigestUpdate(ctx.get(), block, sizeof block) == 1;
  OPENSSL_cleanse(block, sizeof block);
  if (!ok) throw std::runtime_error("OpenSSL could not start an HMAC-SHA-256 state");
  return ctx;
}

// The state a MAC is computed in: copied from a pad state, one per thread.
EVP_MD_CTX* working_state() {
  thread_local MdCtx ctx(EVP_MD_CTX_new());
  if (!ctx) throw std::runtime_error("OpenSSL could not allocate a digest state");
  return ctx.get();
}

}  // namespace

struct HmacSha256::Pads {
  MdCtx inner, outer;
};

HmacSha256::HmacSha256(const std::array<uint8_t, kHmacSha256KeyBytes>& key)
    : pads_(std::make_unique<Pads>(Pads{padded(key, 0x36), padded(key, 0x5c)})) {}
HmacSha256::~HmacSha256() = default;
HmacSha256::HmacSha256(HmacSha256&&) noexcept = default;
HmacSha256& HmacSha256::operator=(HmacSha256&&) noexcept = default;

void HmacSha256::mac(const uint8_t* a, size_t a_size, const uint8_t* b, size_t b_size, const uint8_t* c, size_t c_size,
                     uint8_t out[kHmacSha256Bytes]) const {
  EVP_MD_CTX* w = working_state();
  uint8_t inner[kHmacSha256Bytes];
  unsigned int n = 0;
  // Each call can only fail on allocation inside OpenSSL; a failed MAC must never verify, so
  // any failure throws rather than leaving out half-written.
  bool ok = EVP_MD_CTX_copy_ex(w, pads_->inner.get()) == 1;
  ok = ok && (a_size == 0 || EVP_DigestUpdate(w, a, a_size) == 1);
  ok = ok && (b_size == 0 || EVP_DigestUpdate(w, b, b_size) == 1);
  ok = ok && (c_size == 0 || EVP_DigestUpdate(w, c, c_size) == 1);
  ok = ok && EVP_DigestFinal_ex(w, inner, &n) == 1;
  ok = ok && EVP_MD_CTX_copy_ex(w, pads_->outer.get()) == 1;
  ok = ok && EVP_DigestUpdate(w, inner, sizeof inner) == 1;
  ok = ok && EVP_DigestFinal_ex(w, out, &n) == 1;
  if (!ok) throw std::runtime_error("OpenSSL failed computing an HMAC-SHA-256");
}

}  // namespace tether

#include "services/device_webxr/pairing.hpp"

#include <openssl/crypto.h>

#include <fstream>
#include <stdexcept>

namespace tether {

namespace {
constexpr char kAlphabet[] = "ABCDEFGHJKLMNPQRSTUVWXYZ23456789";  // 32 letters, no 0/O, 1/I
constexpr size_t kCodeLength = 8;
}  // namespace

std::string PairingGate::random_code() {
  std::ifstream urandom("/dev/urandom", std::ios::binary);
  unsigned char bytes[kCodeLength];
  if (!urandom.read(reinterpret_cast<char*>(bytes), sizeof bytes)) throw std::runtime_error("cannot read /dev/urandom");
  std::string code;
  for (unsigned char b : bytes) code += kAlphabet[b % 32];  // 256 = 8 x 32: uniform
  return code;
}

PairingGate::PairingGate(std::string code, PairingConfig config)
    : code_(code.empty() ? random_code() : std::move(code)), cfg_(config) {}

std::string PairingGate::admit(const std::string& origin, const std::string& host, const std::string& pair, Micros now_us) {
  while (!failures_.empty() && now_us - failures_.front() > from_seconds(cfg_.window_s)) failures_.pop_front();
  if (static_cast<int>(failures_.size()) >= cfg_.max_failures)
    return "refused: " + std::to_string(failures_.size()) + " wrong pairing attempts in the last " +
           std::to_string(static_cast<int>(cfg_.window_s)) + " s (locked until they age out)";
  const std::string own = std::string(tls_ ? "https://" : "http://") + host;
  if (host.empty() || origin != own) {
    failures_.push_back(now_us);
    return "refused: a page from \"" + origin + "\", not this server's own (" + own + ")";
  }
  const bool same = pair.size() == code_.size() && CRYPTO_memcmp(pair.data(), code_.data(), code_.size()) == 0;
  if (!same) {
    failures_.push_back(now_us);
    return pair.empty() ? "refused: no pairing code (open the address the service printed, with ?pair=...)"
                        : "refused: a wrong pairing code";
  }
  return "";
}

}  // namespace tether

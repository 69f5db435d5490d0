#pragma once
// Decode-and-validate for raw LCM payloads. A message that fails here is counted by reason and
// never reaches a core. Reasons: truncated (shorter than its encoding), wrong_fingerprint (another
// type or version on this channel), malformed (sizes that do not decode), trailing_bytes, and the
// validation codes of common/validate.hpp.
#include <cstdint>
#include <cstring>
#include <exception>
#include <string>

#include "common/frames.hpp"
#include "common/seal.hpp"
#include "common/validate.hpp"

namespace tether {

// Fingerprint as written on the wire: first 8 bytes, big-endian. Assumes size >= 8.
inline int64_t wire_fingerprint(const void* data) {
  const auto* b = static_cast<const uint8_t*>(data);
  uint64_t v = 0;
  for (int i = 0; i < 8; ++i) v = (v << 8) | b[i];
  return static_cast<int64_t>(v);
}

// Length fields checked against the payload before the generated decoder runs: LCM's decoder
// resizes an array to its declared length before it checks that the bytes are there, so a
// crafted image_t.size of 2^31-1 in a 100-byte packet would allocate 2 GiB. Only int32-length
// arrays can do that (int16 lengths bound an array to 32767 elements); image_t has the one.
template <class Msg>
Check lengths_fit(const Msg*, const uint8_t*, size_t) {
  return std::nullopt;
}
Check lengths_fit(const image_t*, const uint8_t* data, size_t size);

// Decodes a plain message (no envelope) without validation. Returns nullopt on success. The
// runtime decodes what it has verified with this; a nested envelope is a wrong_fingerprint.
template <class Msg>
Check decode_plain(const void* data, size_t size, Msg& out) {
  if (size < 8) return Reason{"truncated", "payload of " + std::to_string(size) + " bytes has no fingerprint"};
  if (wire_fingerprint(data) != Msg::getHash())
    return Reason{"wrong_fingerprint", "fingerprint does not match " + std::string(Msg::getTypeName())};
  if (auto r = lengths_fit(static_cast<const Msg*>(nullptr), static_cast<const uint8_t*>(data), size)) return r;
  int n;
  try {
    n = out.decode(data, 0, static_cast<int>(size));
  } catch (const std::exception& e) {  // a corrupt array length makes std::vector::resize throw
    return Reason{"malformed", std::string("array size does not decode: ") + e.what()};
  }
  if (n < 0) return Reason{"truncated", std::to_string(size) + " bytes is shorter than the encoding"};
  if (static_cast<size_t>(n) != size)
    return Reason{"trailing_bytes", std::to_string(size - static_cast<size_t>(n)) + " bytes after the message"};
  return std::nullopt;
}

// For offline readers: a log holds the wire, sealed envelopes and plain messages alike. A
// sealed_t envelope is unwrapped WITHOUT checking its MAC (tether-logger verified it when it
// recorded, and files what failed under <CHANNEL>/REJECTED), then the inner message decoded.
// Live code verifies first: NodeContext::subscribe, BusClient::receive.
template <class Msg>
Check decode_only(const void* data, size_t size, Msg& out) {
  if (looks_sealed(data, size)) {
    SealedView v;
    if (auto r = parse_sealed(static_cast<const uint8_t*>(data), size, v)) return r;
    return decode_plain(v.payload, v.payload_size, out);
  }
  return decode_plain(data, size, out);
}

template <class Msg>
Check decode_and_validate(const void* data, size_t size, Msg& out) {
  if (auto r = decode_only(data, size, out)) return r;
  return validate(out);
}

// What the runtime decodes after it has opened the seal: plain only.
template <class Msg>
Check decode_plain_and_validate(const void* data, size_t size, Msg& out) {
  if (auto r = decode_plain(data, size, out)) return r;
  return validate(out);
}

// Encodes into buf (resized). Throws std::runtime_error on an inconsistent message.
template <class Msg>
void encode_into(const Msg& msg, std::vector<uint8_t>& buf) {
  const int n = msg.getEncodedSize();
  buf.resize(static_cast<size_t>(n));
  if (msg.encode(buf.data(), 0, n) != n) throw std::runtime_error(std::string("cannot encode ") + Msg::getTypeName());
}

}  // namespace tether

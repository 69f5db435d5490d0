#include "common/decode.hpp"

namespace tether {
namespace {

// Reads LCM's big-endian int32 at pos; false when it is not inside the payload.
bool read_i32(const uint8_t* d, size_t size, size_t pos, int32_t& v) {
  if (pos + 4 > size) return false;
  v = static_cast<int32_t>((uint32_t{d[pos]} << 24) | (uint32_t{d[pos + 1]} << 16) | (uint32_t{d[pos + 2]} << 8) | d[pos + 3]);
  return true;
}

// Skips an LCM string (int32 length including the NUL, then the bytes).
bool skip_string(const uint8_t* d, size_t size, size_t& pos) {
  int32_t len = 0;
  if (!read_i32(d, size, pos, len) || len < 0 || pos + 4 + static_cast<size_t>(len) > size) return false;
  pos += 4 + static_cast<size_t>(len);
  return true;
}

}  // namespace

// image_t on the wire: fingerprint 8, seq 8, trace_t 48 (six int64), camera string, width 4,
// height 4, encoding string, size 4, then size bytes of data.
Check lengths_fit(const image_t*, const uint8_t* d, size_t size) {
  size_t pos = 8 + 8 + 48;
  if (!skip_string(d, size, pos)) return Reason{"truncated", "image_t camera name runs past the payload"};
  pos += 8;
  if (!skip_string(d, size, pos)) return Reason{"truncated", "image_t encoding runs past the payload"};
  int32_t n = 0;
  if (!read_i32(d, size, pos, n)) return Reason{"truncated", "image_t has no size field"};
  pos += 4;
  if (n < 0 || static_cast<size_t>(n) > size - pos)
    return Reason{"bad_size", "image_t.size = " + std::to_string(n) + " but only " + std::to_string(size - pos) +
                                  " bytes follow: not decoded (no allocation)"};
  return std::nullopt;
}

}  // namespace tether

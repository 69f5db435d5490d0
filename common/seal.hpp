#pragma once
// Sealed channels (docs/design.md §4): a MAC, a sender, a boot epoch, a per-sender seq and a
// send stamp around every message of a channel the table declares sealed, so a process without
// the bus key can neither forge nor alter nor replay what causes or permits motion.
//
// The MAC is HMAC-SHA-256 (RFC 2104, common/hmac_sha256.hpp) with one shared 32-byte bus key,
// computed by OpenSSL's SHA-256, which uses the CPU's SHA extensions: ~0.4 us over a command
// here, against ~1.1 us for libsodium's keyed BLAKE2b, ~1.2-1.5 us for its HMAC-SHA-512-256 and
// ~1.4-1.8 us for its HMAC-SHA-256 (tether-bench-seal prints each). Not a signature per sender: every service
// runs as the same user on one host and can read the same key file, so per-sender keys would
// add no identity, and an Ed25519 verify (48 us here, tether-bench-seal) at 500 Hz on every
// receiver would cost more than the servo cycle. The sender name feeds the replay window; it is
// not an identity against a key holder.
//
// The wire layout is tether.sealed_t (lcmtypes/tether/sealed_t.lcm), written and parsed here by
// hand so that a receiver checks the key id and the MAC before any decoder touches the bytes.
#include <array>
#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <unordered_map>
#include <vector>

#include <sys/types.h>

#include "common/clock.hpp"
#include "common/hmac_sha256.hpp"
#include "common/host_clocks.hpp"
#include "common/validate.hpp"

namespace tether {

inline constexpr size_t kBusKeyBytes = kHmacSha256KeyBytes;  // 32
inline constexpr size_t kBusMacBytes = kHmacSha256Bytes;     // 32
// A sealed message whose send stamp is further than this from the receiver's clock is stale.
// Replays inside it are caught by the sender's window; older ones by this bound.
inline constexpr Micros kSealMaxAge_us = 1'000'000;
inline constexpr size_t kMaxSenderBytes = 255;

// The environment variable that names the key file (the supervisor sets it for every service).
inline constexpr const char* kBusKeyEnv = "TETHER_BUS_KEY";

struct BusKey {
  int32_t id = 0;
  std::array<uint8_t, kBusKeyBytes> bytes{};
};

// The bus keyring: every key a receiver accepts, by id; senders seal with the newest (the
// last line of the file). Rotation: add a key (tether-keys rotate), every process picks it up
// within a second (reload_if_changed), then retire the old one.
class Keyring {
 public:
  // Reads a key file. Throws std::runtime_error with one line: missing file, a file readable by
  // group or others, a malformed line, a duplicate id, no key.
  static std::shared_ptr<Keyring> load(const std::string& path);
  // The fixed key lockstep seals with (id 1): deterministic runs, never a real bus.
  static std::shared_ptr<Keyring> lockstep();
  static std::shared_ptr<Keyring> from_keys(std::vector<BusKey> keys);

  const BusKey& current() const { return keys_.back(); }
  const BusKey* find(int32_t id) const;
  const std::vector<BusKey>& keys() const { return keys_; }
  const std::string& path() const { return path_; }  // "" when not file-backed
  // Re-reads the file when its inode, size or mtime changed. Returns an error line when the new
  // file is refused (the old keys stay), nullopt otherwise; *changed says whether keys changed.
  std::optional<std::string> reload_if_changed(bool* changed = nullptr);
  // The MAC of a key id, its pad blocks hashed once at load (nullptr: no such key).
  const HmacSha256* mac_for(int32_t id) const;

 private:
  void set_keys(std::vector<BusKey> keys);
  std::vector<BusKey> keys_;
  std::vector<HmacSha256> macs_;
  std::string path_;
  struct FileId {
    ino_t ino = 0;
    off_t size = 0;
    int64_t mtime_ns = 0;
    bool operator==(const FileId&) const = default;
  } file_id_;
};

// Parses keyring text ("<id> <64 hex digits>" per line, '#' comments). Throws with "where:line".
std::vector<BusKey> parse_keyring(const std::string& text, const std::string& where);
std::string format_keyring(const std::vector<BusKey>& keys);
// Writes a keyring atomically (temp file, mode 0600, rename). Throws on failure.
void write_keyring(const std::string& path, const std::vector<BusKey>& keys);
BusKey random_bus_key(int32_t id);
// The key file: $TETHER_BUS_KEY, else $XDG_CONFIG_HOME/tether/bus.key (~/.config when unset;
// deploy/run-session makes it on first use). "" only when neither HOME nor XDG is set.
std::string bus_key_path_from_env();

// Seals messages as one sender. Not thread-safe: one per NodeContext (the runtime's thread).
class Sealer {
 public:
  Sealer(std::shared_ptr<Keyring> keys, std::string sender, int64_t epoch);
  // Writes the sealed_t envelope of payload into out (resized). now_us stamps it.
  void seal(std::string_view channel, const uint8_t* payload, size_t size, Micros now_us, std::vector<uint8_t>& out);

 private:
  std::shared_ptr<Keyring> keys_;
  std::string sender_;
  int64_t epoch_;
  int64_t seq_ = 0;
};

// The header of a sealed message, as parsed (pointers into the received bytes).
struct SealedView {
  int32_t key_id = 0;
  int64_t epoch = 0, seq = 0;
  Micros utime = 0;
  std::string_view sender;
  const uint8_t* payload = nullptr;
  size_t payload_size = 0;
  const uint8_t* mac = nullptr;
};

// The reject codes of a failed seal (as opposed to a bad inner message).
inline bool is_seal_failure(std::string_view code) {
  return code == "unsealed" || code == "malformed_seal" || code == "unknown_sender" || code == "bad_mac" || code == "stale" ||
         code == "replayed" || code == "no_key";
}

// True when the bytes start with sealed_t's fingerprint.
bool looks_sealed(const void* data, size_t size);
// What an offline reader looks at: the inner message of a well-formed envelope (unverified),
// else the bytes themselves. Fingerprint and seq are then the inner type's.
std::pair<const uint8_t*, size_t> inner_message(const void* data, size_t size);
// Parses the layout only (no MAC): for offline readers of a log. Reason "malformed_seal".
Check parse_sealed(const uint8_t* data, size_t size, SealedView& out);
// The MAC check alone, in constant time (libsodium's crypto_verify_32). Reason "unknown_sender" (no such
// key id) or "bad_mac".
Check check_mac(const Keyring& keys, std::string_view channel, const uint8_t* data, size_t size, const SealedView& view);

// Verifies sealed messages for one receiver: layout, key id, MAC, freshness, then the sender's
// replay window (highest seq and a 64-bit bitmap below it, per sender and epoch). Reason codes
// are the counter names: unsealed, malformed_seal, unknown_sender, bad_mac, stale, replayed, and
// clock_unmeasured (authentic, but sent from a host whose clock no estimate relates to this one:
// its freshness cannot be known; not a forgery).
class Verifier {
 public:
  explicit Verifier(std::shared_ptr<Keyring> keys, Micros max_age_us = kSealMaxAge_us);
  // A sender on another host (its instance name says which) is held to the freshness bound on
  // this host's clock, through clocks, widened by the estimate's uncertainty. Without a table
  // (tools outside a node) every stamp is compared raw, as on one host.
  void set_clocks(const HostClocks* clocks) { clocks_ = clocks; }
  // On success view.payload/payload_size is the inner message (inside data). check_freshness =
  // false for the channels that carry their own (ChannelSpec::freshness_in_message).
  Check open(std::string_view channel, const uint8_t* data, size_t size, Micros now_us, SealedView& view,
             bool check_freshness = true);

 private:
  struct Window {
    int64_t epoch = 0;
    int64_t highest = 0;
    uint64_t below = 0;  // bit i: highest - 1 - i was seen
    Micros last_heard_us = 0;
  };
  bool accept_seq(Window& w, int64_t epoch, int64_t seq);
  std::shared_ptr<Keyring> keys_;
  Micros max_age_us_;
  const HostClocks* clocks_ = nullptr;
  Micros last_reload_us_ = 0;
  // Looked up by the envelope's string_view: no allocation per message for a known sender.
  struct SenderHash {
    using is_transparent = void;
    size_t operator()(std::string_view s) const noexcept { return std::hash<std::string_view>{}(s); }
  };
  std::unordered_map<std::string, Window, SenderHash, std::equal_to<>> windows_;
};

// Sealing by the channel table, for one sender: what NodeContext uses, and what code outside
// a node (the supervisor's loop, the viewer, the episode tool, tests) uses through BusClient.
class BusSeal {
 public:
  BusSeal() = default;  // no key: sealed channels are refused both ways
  // sealing = false (lockstep tests only): every channel is treated as unsealed.
  BusSeal(std::shared_ptr<Keyring> keys, std::string sender, int64_t epoch, Micros max_age_us = kSealMaxAge_us,
          bool sealing = true);
  bool has_key() const { return static_cast<bool>(sealer_); }
  void set_clocks(const HostClocks* clocks) {
    if (verifier_) verifier_->set_clocks(clocks);
  }
  const std::shared_ptr<Keyring>& keys() const { return keys_; }
  bool sealed(const std::string& channel);  // the table's answer, cached per name
  // Throws std::runtime_error (one line) for a sealed channel without a key.
  void require_key_for(const std::string& channel, const char* what) const;
  // The bytes to send: the envelope on a sealed channel (valid until the next call), else data.
  std::pair<const uint8_t*, size_t> wire(const std::string& channel, const uint8_t* data, size_t size, Micros now_us);
  // Checks a received message (the seal on a sealed channel); payload is the inner message.
  Check open(const std::string& channel, const uint8_t* data, size_t size, Micros now_us, const uint8_t*& payload,
             size_t& payload_size, std::string_view* sender = nullptr);

 private:
  std::shared_ptr<Keyring> keys_;
  std::unique_ptr<Sealer> sealer_;
  std::unique_ptr<Verifier> verifier_;
  std::vector<uint8_t> buffer_;
  struct ChannelSeal {
    std::string name;
    bool sealed, freshness_in_message;
  };
  const ChannelSeal& lookup(const std::string& channel);
  std::vector<ChannelSeal> cache_;  // a few channels per sender: a short scan
  bool sealing_ = true;
};

}  // namespace tether

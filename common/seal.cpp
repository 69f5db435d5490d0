#include "common/seal.hpp"

#include <cmath>

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <set>
#include <sstream>
#include <stdexcept>

#include <sodium.h>

#include <tether/sealed_t.hpp>

#include "common/channels.hpp"

namespace tether {

namespace {

// Bytes of sealed_t before the sender string: fingerprint, key_id, epoch, seq, utime.
constexpr size_t kFixedHead = 8 + 4 + 8 + 8 + 8;
constexpr size_t kSenderLenAt = kFixedHead;
// The smallest envelope: the head, an empty sender ("\0"), payload_size, no payload, the MAC.
constexpr size_t kMinSealed = kFixedHead + 4 + 1 + 4 + kBusMacBytes;
constexpr size_t kMaxSenders = 1024;  // per receiver; only verified senders get a window

void put_be(std::vector<uint8_t>& out, size_t at, uint64_t v, int bytes) {
  for (int i = bytes - 1; i >= 0; --i) {
    out[at + static_cast<size_t>(i)] = static_cast<uint8_t>(v & 0xff);
    v >>= 8;
  }
}
uint64_t get_be(const uint8_t* p, int bytes) {
  uint64_t v = 0;
  for (int i = 0; i < bytes; ++i) v = (v << 8) | p[i];
  return v;
}

void ensure_sodium() {
  static const bool ok = sodium_init() >= 0;
  if (!ok) throw std::runtime_error("libsodium failed to initialise");
}

// The MAC input: the channel (length-prefixed, so "AB"+"C..." differs from "A"+"BC...") then
// every byte of the envelope before the MAC.
void mac_into(const HmacSha256& key, std::string_view channel, const uint8_t* data, size_t size_before_mac, uint8_t* mac_out) {
  uint8_t len[4];
  const auto n = static_cast<uint32_t>(channel.size());
  len[0] = static_cast<uint8_t>(n >> 24);
  len[1] = static_cast<uint8_t>(n >> 16);
  len[2] = static_cast<uint8_t>(n >> 8);
  len[3] = static_cast<uint8_t>(n);
  key.mac(len, 4, reinterpret_cast<const uint8_t*>(channel.data()), channel.size(), data, size_before_mac, mac_out);
}

int hex_value(char c) {
  if (c >= '0' && c <= '9') return c - '0';
  if (c >= 'a' && c <= 'f') return c - 'a' + 10;
  if (c >= 'A' && c <= 'F') return c - 'A' + 10;
  return -1;
}

std::string mode_string(mode_t m) {
  char buf[8];
  std::snprintf(buf, sizeof buf, "%04o", static_cast<unsigned>(m & 07777));
  return buf;
}

}  // namespace

// ---------------------------------------------------------------------------------------------
// Keyring

std::vector<BusKey> parse_keyring(const std::string& text, const std::string& where) {
  std::vector<BusKey> keys;
  std::set<int32_t> ids;
  std::istringstream in(text);
  std::string line;
  int line_no = 0;
  while (std::getline(in, line)) {
    ++line_no;
    const auto hash = line.find('#');
    if (hash != std::string::npos) line.resize(hash);
    std::istringstream fields(line);
    std::string id_text, hex, extra;
    if (!(fields >> id_text)) continue;  // blank or comment
    const std::string at = where + ":" + std::to_string(line_no) + ": ";
    char* end = nullptr;
    const long id = std::strtol(id_text.c_str(), &end, 10);
    if (!(fields >> hex) || (fields >> extra) || *end != '\0' || id <= 0 || id > 0x7fffffff)
      throw std::runtime_error(at + "expected '<key id> <64 hex digits>' (a positive id, one key per line)");
    if (hex.size() != 2 * kBusKeyBytes)
      throw std::runtime_error(at + "a key is " + std::to_string(2 * kBusKeyBytes) + " hex digits, not " +
                               std::to_string(hex.size()));
    BusKey k;
    k.id = static_cast<int32_t>(id);
    for (size_t i = 0; i < kBusKeyBytes; ++i) {
      const int hi = hex_value(hex[2 * i]), lo = hex_value(hex[2 * i + 1]);
      if (hi < 0 || lo < 0) throw std::runtime_error(at + "the key is not hexadecimal");
      k.bytes[i] = static_cast<uint8_t>(hi * 16 + lo);
    }
    if (!ids.insert(k.id).second) throw std::runtime_error(at + "key id " + id_text + " appears twice");
    keys.push_back(k);
  }
  if (keys.empty()) throw std::runtime_error(where + " holds no key (make one: tether-keys generate " + where + ")");
  return keys;
}

std::string format_keyring(const std::vector<BusKey>& keys) {
  std::string out =
      "# Tether bus keyring (tether-keys). Keep it mode 0600: whoever reads it can command the robot.\n"
      "# One key per line, '<id> <hex>'. Senders seal with the last; receivers accept every line.\n";
  static const char* digits = "0123456789abcdef";
  for (const auto& k : keys) {
    out += std::to_string(k.id) + " ";
    for (uint8_t b : k.bytes) {
      out += digits[b >> 4];
      out += digits[b & 15];
    }
    out += "\n";
  }
  return out;
}

void write_keyring(const std::string& path, const std::vector<BusKey>& keys) {
  const std::string tmp = path + ".tmp" + std::to_string(getpid());
  const int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0600);
  if (fd < 0) throw std::runtime_error("cannot create " + tmp + ": " + std::strerror(errno));
  const std::string text = format_keyring(keys);
  const bool written = ::write(fd, text.data(), text.size()) == static_cast<ssize_t>(text.size()) && ::fsync(fd) == 0;
  ::close(fd);
  if (!written || ::rename(tmp.c_str(), path.c_str()) != 0) {
    const std::string why = std::strerror(errno);
    ::unlink(tmp.c_str());
    throw std::runtime_error("cannot write " + path + ": " + why);
  }
}

BusKey random_bus_key(int32_t id) {
  ensure_sodium();
  BusKey k;
  k.id = id;
  randombytes_buf(k.bytes.data(), k.bytes.size());
  return k;
}

std::string bus_key_path_from_env() {
  if (const char* env = std::getenv(kBusKeyEnv); env && *env) return env;
  if (const char* xdg = std::getenv("XDG_CONFIG_HOME"); xdg && *xdg) return std::string(xdg) + "/tether/bus.key";
  if (const char* home = std::getenv("HOME"); home && *home) return std::string(home) + "/.config/tether/bus.key";
  return "";
}

std::shared_ptr<Keyring> Keyring::load(const std::string& path) {
  struct stat st {};
  if (::stat(path.c_str(), &st) != 0)
    throw std::runtime_error("bus key file " + path + ": " + std::strerror(errno) + " (make one: tether-keys generate " + path +
                             ")");
  if (!S_ISREG(st.st_mode)) throw std::runtime_error("bus key file " + path + " is not a regular file");
  if (st.st_mode & 077)
    throw std::runtime_error("bus key file " + path + " is readable by group or others (mode " + mode_string(st.st_mode) +
                             "): chmod 600 " + path);
  std::ifstream in(path);
  if (!in) throw std::runtime_error("cannot read bus key file " + path);
  std::stringstream text;
  text << in.rdbuf();
  auto ring = std::make_shared<Keyring>();
  ring->set_keys(parse_keyring(text.str(), path));
  ring->path_ = path;
  ring->file_id_ = FileId{st.st_ino, st.st_size, static_cast<int64_t>(st.st_mtim.tv_sec) * 1'000'000'000 + st.st_mtim.tv_nsec};
  return ring;
}

std::shared_ptr<Keyring> Keyring::lockstep() {
  BusKey k;
  k.id = 1;
  for (size_t i = 0; i < kBusKeyBytes; ++i) k.bytes[i] = static_cast<uint8_t>(0x5a ^ (i * 37));
  return from_keys({k});
}

std::shared_ptr<Keyring> Keyring::from_keys(std::vector<BusKey> keys) {
  if (keys.empty()) throw std::invalid_argument("a keyring needs a key");
  auto ring = std::make_shared<Keyring>();
  ring->set_keys(std::move(keys));
  return ring;
}

void Keyring::set_keys(std::vector<BusKey> keys) {
  ensure_sodium();
  std::vector<HmacSha256> macs;
  macs.reserve(keys.size());
  for (const auto& k : keys) macs.emplace_back(k.bytes);
  macs_ = std::move(macs);
  keys_ = std::move(keys);
}

const BusKey* Keyring::find(int32_t id) const {
  for (const auto& k : keys_)
    if (k.id == id) return &k;
  return nullptr;
}

const HmacSha256* Keyring::mac_for(int32_t id) const {
  for (size_t i = 0; i < keys_.size(); ++i)
    if (keys_[i].id == id) return &macs_[i];
  return nullptr;
}

std::optional<std::string> Keyring::reload_if_changed(bool* changed) {
  if (changed) *changed = false;
  if (path_.empty()) return std::nullopt;
  struct stat st {};
  if (::stat(path_.c_str(), &st) != 0)
    return "bus key file " + path_ + ": " + std::strerror(errno) + " (keeping the keys in use)";
  const FileId now{st.st_ino, st.st_size, static_cast<int64_t>(st.st_mtim.tv_sec) * 1'000'000'000 + st.st_mtim.tv_nsec};
  if (now == file_id_) return std::nullopt;
  try {
    auto fresh = load(path_);
    file_id_ = fresh->file_id_;
    const bool differs = fresh->keys_.size() != keys_.size() ||
                         !std::equal(keys_.begin(), keys_.end(), fresh->keys_.begin(),
                                     [](const BusKey& a, const BusKey& b) { return a.id == b.id && a.bytes == b.bytes; });
    if (differs) set_keys(fresh->keys_);
    if (changed) *changed = differs;
    return std::nullopt;
  } catch (const std::exception& e) {
    file_id_ = now;  // one report per change of the file, not one per second
    return std::string(e.what()) + " (keeping the keys in use)";
  }
}

// ---------------------------------------------------------------------------------------------
// Sealing

Sealer::Sealer(std::shared_ptr<Keyring> keys, std::string sender, int64_t epoch)
    : keys_(std::move(keys)), sender_(std::move(sender)), epoch_(epoch) {
  if (!keys_) throw std::invalid_argument("Sealer needs a keyring");
  if (sender_.size() > kMaxSenderBytes) sender_.resize(kMaxSenderBytes);
}

void Sealer::seal(std::string_view channel, const uint8_t* payload, size_t size, Micros now_us, std::vector<uint8_t>& out) {
  const BusKey& key = keys_->current();
  const size_t sender_len = sender_.size() + 1;  // LCM strings carry their NUL
  const size_t total = kFixedHead + 4 + sender_len + 4 + size + kBusMacBytes;
  out.resize(total);
  put_be(out, 0, static_cast<uint64_t>(sealed_t::getHash()), 8);
  put_be(out, 8, static_cast<uint32_t>(key.id), 4);
  put_be(out, 12, static_cast<uint64_t>(epoch_), 8);
  put_be(out, 20, static_cast<uint64_t>(++seq_), 8);
  put_be(out, 28, static_cast<uint64_t>(now_us), 8);
  put_be(out, kSenderLenAt, sender_len, 4);
  size_t at = kSenderLenAt + 4;
  std::memcpy(out.data() + at, sender_.data(), sender_.size());
  at += sender_.size();
  out[at++] = 0;
  put_be(out, at, size, 4);
  at += 4;
  if (size) std::memcpy(out.data() + at, payload, size);
  at += size;
  mac_into(*keys_->mac_for(key.id), channel, out.data(), at, out.data() + at);
}

bool looks_sealed(const void* data, size_t size) {
  return size >= 8 && static_cast<int64_t>(get_be(static_cast<const uint8_t*>(data), 8)) == sealed_t::getHash();
}

std::pair<const uint8_t*, size_t> inner_message(const void* data, size_t size) {
  const auto* d = static_cast<const uint8_t*>(data);
  SealedView v;
  if (looks_sealed(d, size) && !parse_sealed(d, size, v)) return {v.payload, v.payload_size};
  return {d, size};
}

Check parse_sealed(const uint8_t* data, size_t size, SealedView& v) {
  if (!looks_sealed(data, size)) return Reason{"unsealed", "a plain message on a sealed channel (no sealed_t envelope)"};
  if (size < kMinSealed) return Reason{"malformed_seal", std::to_string(size) + " bytes is shorter than any envelope"};
  v.key_id = static_cast<int32_t>(get_be(data + 8, 4));
  v.epoch = static_cast<int64_t>(get_be(data + 12, 8));
  v.seq = static_cast<int64_t>(get_be(data + 20, 8));
  v.utime = static_cast<Micros>(get_be(data + 28, 8));
  const uint64_t sender_len = get_be(data + kSenderLenAt, 4);
  size_t at = kSenderLenAt + 4;
  if (sender_len < 1 || sender_len > kMaxSenderBytes + 1 || at + sender_len + 4 + kBusMacBytes > size ||
      data[at + sender_len - 1] != 0)
    return Reason{"malformed_seal", "the sender name does not fit the envelope"};
  v.sender = std::string_view(reinterpret_cast<const char*>(data + at), sender_len - 1);
  at += sender_len;
  const uint64_t payload_size = get_be(data + at, 4);
  at += 4;
  if (payload_size != size - at - kBusMacBytes)
    return Reason{"malformed_seal", "payload_size " + std::to_string(static_cast<int32_t>(payload_size)) +
                                        " does not match the " + std::to_string(size - at - kBusMacBytes) + " bytes there"};
  v.payload = data + at;
  v.payload_size = static_cast<size_t>(payload_size);
  v.mac = data + size - kBusMacBytes;
  return std::nullopt;
}

Check check_mac(const Keyring& keys, std::string_view channel, const uint8_t* data, size_t size, const SealedView& v) {
  const auto* key = keys.mac_for(v.key_id);
  if (!key)
    return Reason{"unknown_sender", "sealed with key id " + std::to_string(v.key_id) + ", which this keyring does not hold"};
  uint8_t mac[kBusMacBytes];
  mac_into(*key, channel, data, size - kBusMacBytes, mac);
  if (crypto_verify_32(mac, v.mac) != 0) return Reason{"bad_mac", "the MAC does not match (forged or altered)"};
  return std::nullopt;
}

Verifier::Verifier(std::shared_ptr<Keyring> keys, Micros max_age_us) : keys_(std::move(keys)), max_age_us_(max_age_us) {
  if (!keys_) throw std::invalid_argument("Verifier needs a keyring");
}

Check Verifier::open(std::string_view channel, const uint8_t* data, size_t size, Micros now_us, SealedView& v,
                     bool check_freshness) {
  if (auto r = parse_sealed(data, size, v)) return r;
  if (!keys_->find(v.key_id) && now_us - last_reload_us_ >= kMicrosPerSecond) {
    last_reload_us_ = now_us;  // a sender may have rotated first: look again, at most once a second
    keys_->reload_if_changed();
  }
  if (auto r = check_mac(*keys_, channel, data, size, v)) return r;
  if (check_freshness) {
    Micros stamp = v.utime, bound = max_age_us_;
    if (clocks_) {  // the sender's stamp on this host's clock, and how far off that may be
      std::string why;
      const auto local = clocks_->to_local(v.utime, host_of_instance(v.sender), now_us, &why);
      if (!local) return Reason{"clock_unmeasured", std::string(v.sender) + ": " + why};
      stamp = local->us;
      bound += static_cast<Micros>(std::ceil(local->uncertainty_us));
    }
    if (!stamp_fresh(stamp, now_us, bound))
      return Reason{"stale", "sealed at " + std::to_string(stamp) + " us, " + std::to_string(now_us - stamp) +
                                 " us from now (bound " + std::to_string(bound) + ")"};
  }
  // Only authentic, fresh messages reach the window: a forger cannot fill the table.
  auto it = windows_.find(v.sender);
  if (it == windows_.end()) {
    if (windows_.size() >= kMaxSenders) {
      auto oldest = std::min_element(windows_.begin(), windows_.end(), [](const auto& a, const auto& b) {
        return a.second.last_heard_us < b.second.last_heard_us;
      });
      windows_.erase(oldest);
    }
    it = windows_.emplace(std::string(v.sender), Window{}).first;
  }
  if (!accept_seq(it->second, v.epoch, v.seq))
    return Reason{"replayed", std::string(v.sender) + " seq " + std::to_string(v.seq) + " (epoch " + std::to_string(v.epoch) +
                                  ") was heard already or is older than its window"};
  it->second.last_heard_us = now_us;
  return std::nullopt;
}

bool Verifier::accept_seq(Window& w, int64_t epoch, int64_t seq) {
  if (seq <= 0 || epoch < w.epoch) return false;
  if (epoch > w.epoch) {  // the sender restarted (or is new): a fresh window
    w = Window{epoch, seq, 0, 0};
    return true;
  }
  if (seq > w.highest) {
    const int64_t shift = seq - w.highest;
    w.below = shift >= 64 ? 0 : (w.below << shift) | (uint64_t{1} << (shift - 1));
    if (shift == 64) w.below = uint64_t{1} << 63;
    w.highest = seq;
    return true;
  }
  if (seq == w.highest) return false;
  const int64_t back = w.highest - seq;  // 1..
  if (back > 64) return false;
  const uint64_t bit = uint64_t{1} << (back - 1);
  if (w.below & bit) return false;
  w.below |= bit;
  return true;
}

// ---------------------------------------------------------------------------------------------
// BusSeal

BusSeal::BusSeal(std::shared_ptr<Keyring> keys, std::string sender, int64_t epoch, Micros max_age_us, bool sealing)
    : keys_(std::move(keys)), sealing_(sealing) {
  if (!keys_) return;
  sealer_ = std::make_unique<Sealer>(keys_, std::move(sender), epoch);
  verifier_ = std::make_unique<Verifier>(keys_, max_age_us);
}

const BusSeal::ChannelSeal& BusSeal::lookup(const std::string& channel) {
  for (const auto& c : cache_)
    if (c.name == channel) return c;
  ChannelSeal c{channel, is_sealed_channel(channel), is_freshness_in_message(channel)};
  if (cache_.size() >= 64) cache_.erase(cache_.begin());
  cache_.push_back(std::move(c));
  return cache_.back();
}

bool BusSeal::sealed(const std::string& channel) {
  return sealing_ && lookup(channel).sealed;
}

void BusSeal::require_key_for(const std::string& channel, const char* what) const {
  if (sealing_ && !sealer_ && is_sealed_channel(channel))
    throw std::runtime_error(std::string("cannot ") + what + " " + channel + ": it is sealed and no bus key is set (" +
                             kBusKeyEnv + "=<file from tether-keys generate>)");
}

std::pair<const uint8_t*, size_t> BusSeal::wire(const std::string& channel, const uint8_t* data, size_t size, Micros now_us) {
  if (!sealed(channel)) return {data, size};
  require_key_for(channel, "publish on");
  sealer_->seal(channel, data, size, now_us, buffer_);
  return {buffer_.data(), buffer_.size()};
}

Check BusSeal::open(const std::string& channel, const uint8_t* data, size_t size, Micros now_us, const uint8_t*& payload,
                    size_t& payload_size, std::string_view* sender) {
  payload = data;
  payload_size = size;
  if (!sealing_) return std::nullopt;
  const ChannelSeal& c = lookup(channel);
  if (!c.sealed) return std::nullopt;
  if (!verifier_) return Reason{"no_key", "a sealed channel and this process has no bus key"};
  SealedView v;
  if (auto r = verifier_->open(channel, data, size, now_us, v, !c.freshness_in_message)) return r;
  payload = v.payload;
  payload_size = v.payload_size;
  if (sender) *sender = v.sender;
  return std::nullopt;
}

}  // namespace tether

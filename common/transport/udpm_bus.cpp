#include "common/transport/udpm_bus.hpp"

#include <arpa/inet.h>
#include <fcntl.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <cerrno>
#include <cstring>
#include <stdexcept>

#include "common/bus_filter.hpp"

namespace tether {

namespace {
// LCM's packet format (lcm/udpm_util.h of LCM 1.3/1.4; all fields big-endian).
constexpr uint32_t kMagicShort = 0x4c433032;  // "LC02": header, channel\0, payload
constexpr uint32_t kMagicLong = 0x4c433033;   // "LC03": one fragment of a larger message
constexpr size_t kShortHeader = 8;            // magic, seqno
constexpr size_t kLongHeader = 20;            // magic, seqno, msg_size, fragment_offset, fragment_no, fragments_in_msg
constexpr size_t kShortMessageMax = 65499;    // channel\0 + payload in one LC02 datagram
constexpr size_t kFragmentPayload = 65487;    // bytes after the LC03 header
constexpr size_t kMaxChannel = 63;
constexpr uint32_t kMaxMessage = 1u << 28;      // LCM_MAX_MESSAGE_SIZE
constexpr size_t kMaxPartialBytes = 16u << 20;  // fragments held for incomplete messages, at most
constexpr size_t kMaxPartials = 64;

constexpr int kBatch = 16;  // datagrams per recvmmsg
constexpr size_t kDatagram = 65536;

uint32_t be32(const uint8_t* p) {
  uint32_t v;
  std::memcpy(&v, p, 4);
  return ntohl(v);
}
uint16_t be16(const uint8_t* p) {
  uint16_t v;
  std::memcpy(&v, p, 2);
  return ntohs(v);
}
void put32(uint8_t* p, uint32_t v) {
  v = htonl(v);
  std::memcpy(p, &v, 4);
}
void put16(uint8_t* p, uint16_t v) {
  v = htons(v);
  std::memcpy(p, &v, 2);
}

std::string errno_text(const char* what) {
  return std::string(what) + ": " + std::strerror(errno);
}

// An LC02 datagram's channel (NUL-terminated, at most kMaxChannel) and where its payload starts;
// nullptr when the channel's terminator is missing.
const char* short_message_channel(const uint8_t* p, size_t size, size_t* payload_at) {
  if (!std::memchr(p + kShortHeader, 0, std::min(size - kShortHeader, kMaxChannel + 1))) return nullptr;
  const char* channel = reinterpret_cast<const char*>(p + kShortHeader);
  *payload_at = kShortHeader + std::strlen(channel) + 1;
  return channel;
}

int64_t recv_stamp(msghdr& h) {
  for (cmsghdr* c = CMSG_FIRSTHDR(&h); c; c = CMSG_NXTHDR(&h, c))
    if (c->cmsg_level == SOL_SOCKET && c->cmsg_type == SCM_TIMESTAMP) {
      timeval tv;
      std::memcpy(&tv, CMSG_DATA(c), sizeof tv);
      return static_cast<int64_t>(tv.tv_sec) * 1'000'000 + tv.tv_usec;
    }
  timespec ts{};
  clock_gettime(CLOCK_REALTIME, &ts);
  return static_cast<int64_t>(ts.tv_sec) * 1'000'000 + ts.tv_nsec / 1000;
}
}  // namespace

UdpmAddress parse_udpm_url(const std::string& url) {
  const std::string scheme = "udpm://";
  if (url.rfind(scheme, 0) != 0) throw std::invalid_argument("not a udpm:// URL: '" + url + "'");
  std::string rest = url.substr(scheme.size()), query;
  if (const auto q = rest.find('?'); q != std::string::npos) {
    query = rest.substr(q + 1);
    rest.resize(q);
  }
  if (rest.empty()) rest = "239.255.76.67:7667";
  UdpmAddress a;
  std::string host = rest, port = "7667";
  if (const auto c = rest.find(':'); c != std::string::npos) {
    host = rest.substr(0, c);
    port = rest.substr(c + 1);
  }
  if (inet_aton(host.c_str(), &a.group) == 0 || !IN_MULTICAST(ntohl(a.group.s_addr)))
    throw std::invalid_argument("'" + url + "': '" + host + "' is not a multicast IPv4 address");
  char* end = nullptr;
  const long p = std::strtol(port.c_str(), &end, 10);
  if (port.empty() || *end || p <= 0 || p > 65535) throw std::invalid_argument("'" + url + "': bad port '" + port + "'");
  a.port = static_cast<uint16_t>(p);
  size_t at = 0;
  while (at < query.size()) {
    size_t amp = query.find('&', at);
    if (amp == std::string::npos) amp = query.size();
    const std::string kv = query.substr(at, amp - at);
    at = amp + 1;
    if (kv.empty()) continue;
    const auto eq = kv.find('=');
    const std::string key = kv.substr(0, eq), value = eq == std::string::npos ? "" : kv.substr(eq + 1);
    const long v = std::strtol(value.c_str(), &end, 10);
    const bool number = !value.empty() && !*end;
    if (key == "ttl" && number && v >= 0 && v <= 255)
      a.ttl = static_cast<int>(v);
    else if (key == "recv_buf_size" && number && v >= 0 && v <= (1L << 30))
      a.recv_buf_size = static_cast<int>(v);
    else
      throw std::invalid_argument("'" + url + "': unknown or bad option '" + kv + "' (ttl=0..255, recv_buf_size=bytes)");
  }
  return a;
}

struct UdpmBus::Partial {
  std::string channel;
  std::vector<uint8_t> data;
  uint16_t remaining = 0;
  int64_t recv_utime = 0;
  uint64_t age = 0;  // arrival order of the first fragment, for eviction
};

struct UdpmBus::Batch {
  std::array<std::array<uint8_t, kDatagram>, kBatch> data;
  std::array<iovec, kBatch> iov;
  std::array<sockaddr_in, kBatch> from;
  std::array<std::array<char, CMSG_SPACE(sizeof(timeval))>, kBatch> control;
  std::array<mmsghdr, kBatch> msgs;
  uint64_t arrivals = 0;
};

UdpmBus::UdpmBus(const std::string& url) : url_(url) {
  try {
    address_ = parse_udpm_url(url);
  } catch (const std::invalid_argument& e) {
    throw std::runtime_error(std::string("cannot open the LCM bus: ") + e.what());
  }
  dest_.sin_family = AF_INET;
  dest_.sin_addr = address_.group;
  dest_.sin_port = htons(address_.port);
  const std::string fail = "cannot open the LCM bus '" + url + "': ";
  // LCM's connectivity test: connect() fails at once when no route covers the group.
  {
    const int probe = socket(AF_INET, SOCK_DGRAM | SOCK_CLOEXEC, 0);
    const bool routed = probe >= 0 && connect(probe, reinterpret_cast<const sockaddr*>(&dest_), sizeof dest_) == 0;
    const int err = errno;
    if (probe >= 0) close(probe);
    if (!routed) throw std::runtime_error(fail + std::strerror(err) + " (is multicast routed? run deploy/bus-check)");
  }
  send_fd_ = socket(AF_INET, SOCK_DGRAM | SOCK_CLOEXEC, 0);
  const unsigned char ttl = static_cast<unsigned char>(address_.ttl), loop = 1;
  if (send_fd_ < 0 || setsockopt(send_fd_, IPPROTO_IP, IP_MULTICAST_TTL, &ttl, sizeof ttl) != 0 ||
      setsockopt(send_fd_, IPPROTO_IP, IP_MULTICAST_LOOP, &loop, sizeof loop) != 0) {
    const std::string why = errno_text("send socket");
    if (send_fd_ >= 0) close(send_fd_);
    throw std::runtime_error(fail + why);
  }
}

struct UdpmBus::LatestSub final : BusSubscription {
  std::string channel;
  LatestHandler fn;
  bool removed = false;
};

UdpmBus::~UdpmBus() {
  if (recv_fd_ >= 0) close(recv_fd_);
  if (latest_fd_ >= 0) close(latest_fd_);
  if (send_fd_ >= 0) close(send_fd_);
}

int UdpmBus::open_socket() {
  const std::string fail = "cannot receive on the LCM bus '" + url_ + "': ";
  const int fd = socket(AF_INET, SOCK_DGRAM | SOCK_NONBLOCK | SOCK_CLOEXEC, 0);
  if (fd < 0) throw std::runtime_error(fail + errno_text("socket"));
  const int one = 1;
  sockaddr_in bind_addr{};
  bind_addr.sin_family = AF_INET;
  bind_addr.sin_addr = address_.group;  // only the group's datagrams, not unicast to the port
  bind_addr.sin_port = htons(address_.port);
  ip_mreq mreq{};
  mreq.imr_multiaddr = address_.group;
  mreq.imr_interface.s_addr = htonl(INADDR_ANY);
  std::string why;
  if (setsockopt(fd, SOL_SOCKET, SO_REUSEADDR, &one, sizeof one) != 0)
    why = errno_text("SO_REUSEADDR");
  else if (address_.recv_buf_size > 0 &&
           setsockopt(fd, SOL_SOCKET, SO_RCVBUF, &address_.recv_buf_size, sizeof address_.recv_buf_size) != 0)
    why = errno_text("SO_RCVBUF");
  else if (setsockopt(fd, SOL_SOCKET, SO_TIMESTAMP, &one, sizeof one) != 0)
    why = errno_text("SO_TIMESTAMP");
  else if (bind(fd, reinterpret_cast<const sockaddr*>(&bind_addr), sizeof bind_addr) != 0)
    why = errno_text("bind");
  else if (setsockopt(fd, IPPROTO_IP, IP_ADD_MEMBERSHIP, &mreq, sizeof mreq) != 0)
    why = errno_text("IP_ADD_MEMBERSHIP");
  if (!why.empty()) {
    close(fd);
    throw std::runtime_error(fail + why);
  }
  if (!batch_) {
    batch_ = std::make_unique<Batch>();
    for (int i = 0; i < kBatch; ++i) {
      batch_->iov[i] = iovec{batch_->data[i].data(), kDatagram};
      mmsghdr& m = batch_->msgs[i];
      m = mmsghdr{};
      m.msg_hdr.msg_iov = &batch_->iov[i];
      m.msg_hdr.msg_iovlen = 1;
    }
  }
  return fd;
}

int UdpmBus::publish(const std::string& channel, const void* data, unsigned size) {
  if (channel.size() > kMaxChannel) return -1;
  const size_t payload = channel.size() + 1 + size;
  std::lock_guard<std::mutex> lock(send_mutex_);
  const uint32_t seqno = seqno_++;
  msghdr h{};
  h.msg_name = &dest_;
  h.msg_namelen = sizeof dest_;
  if (payload <= kShortMessageMax) {
    uint8_t header[kShortHeader];
    put32(header, kMagicShort);
    put32(header + 4, seqno);
    iovec iov[3] = {
        {header, sizeof header}, {const_cast<char*>(channel.c_str()), channel.size() + 1}, {const_cast<void*>(data), size}};
    h.msg_iov = iov;
    h.msg_iovlen = 3;
    const ssize_t sent = sendmsg(send_fd_, &h, 0);
    return sent == static_cast<ssize_t>(sizeof header + payload) ? 0 : -1;
  }
  const size_t fragments = (payload + kFragmentPayload - 1) / kFragmentPayload;
  if (fragments > 65535) return -1;
  uint8_t header[kLongHeader];
  put32(header, kMagicLong);
  put32(header + 4, seqno);
  put32(header + 8, size);
  put16(header + 18, static_cast<uint16_t>(fragments));
  size_t offset = 0;
  const auto* bytes = static_cast<const uint8_t*>(data);
  for (size_t k = 0; k < fragments; ++k) {
    put32(header + 12, static_cast<uint32_t>(offset));
    put16(header + 16, static_cast<uint16_t>(k));
    iovec iov[3];
    size_t n = 0, expected = sizeof header;
    iov[n++] = {header, sizeof header};
    size_t room = kFragmentPayload;
    if (k == 0) {  // the first fragment carries the channel name before its data
      iov[n++] = {const_cast<char*>(channel.c_str()), channel.size() + 1};
      room -= channel.size() + 1;
      expected += channel.size() + 1;
    }
    const size_t chunk = std::min(room, size - offset);
    iov[n++] = {const_cast<uint8_t*>(bytes + offset), chunk};
    expected += chunk;
    h.msg_iov = iov;
    h.msg_iovlen = n;
    if (sendmsg(send_fd_, &h, 0) != static_cast<ssize_t>(expected)) return -1;
    offset += chunk;
  }
  return 0;
}

BusSubscription* UdpmBus::add_subscription(const std::string& channel, Handler fn, int /*queue_capacity*/) {
  if (recv_fd_ < 0) recv_fd_ = open_socket();
  return subs_.add(channel, std::move(fn));
}

BusSubscription* UdpmBus::add_latest_subscription(const std::string& channel, LatestHandler fn) {
  if (latest_fd_ < 0) {
    latest_fd_ = open_socket();
    // Until its filter is on, the new socket takes everything: a drain before then only skips
    // what no latest subscription names.
  }
  auto sub = std::make_unique<LatestSub>();
  sub->channel = channel;
  sub->fn = std::move(fn);
  latest_.push_back(std::move(sub));
  apply_filters();
  return latest_.back().get();
}

void UdpmBus::unsubscribe(BusSubscription* s) {
  for (auto it = latest_.begin(); it != latest_.end(); ++it) {
    if (it->get() != s) continue;
    if (in_latest_) {
      (*it)->removed = true;  // handle_latest reaps it
    } else {
      latest_.erase(it);
    }
    apply_filters();
    return;
  }
  subs_.remove(s);
}

// The main socket takes what the runtime asked for less the latest-value channels; the latest
// socket only those, one datagram each.
void UdpmBus::apply_filters(std::string* why) {
  std::vector<std::string> latest;
  for (const auto& l : latest_)
    if (!l->removed) latest.push_back(l->channel);
  if (latest_fd_ >= 0) attach_channel_filter(latest_fd_, latest, nullptr, url_, /*accept_fragments=*/false);
  if (!wanted_set_) return;
  std::optional<std::vector<std::string>> main = wanted_;
  if (main) {
    std::vector<std::string> kept;
    for (const auto& c : *main)
      if (std::find(latest.begin(), latest.end(), c) == latest.end()) kept.push_back(c);
    main = std::move(kept);
  }
  attach_channel_filter(recv_fd_, main, why, url_);
  if (why && !latest.empty())
    *why += "; " + std::to_string(latest.size()) + " latest-value channel" + (latest.size() == 1 ? "" : "s") +
            " on a socket of their own";
}

void UdpmBus::dispatch(const std::string& channel, void* data, uint32_t size, int64_t recv_utime) {
  subs_.dispatch(channel, lcm::ReceiveBuffer{data, size, recv_utime});
}

void UdpmBus::on_fragment(const uint8_t* p, size_t size, const sockaddr_in& from, int64_t recv_utime) {
  if (size < kLongHeader) {
    ++drops_.bad_header;
    return;
  }
  const uint32_t seqno = be32(p + 4), msg_size = be32(p + 8), offset = be32(p + 12);
  const uint16_t number = be16(p + 16), count = be16(p + 18);
  if (msg_size > kMaxMessage || count == 0 || number >= count) {
    ++drops_.bad_header;
    return;
  }
  const uint64_t sender = (static_cast<uint64_t>(from.sin_addr.s_addr) << 16) | from.sin_port;
  const auto key = std::make_pair(sender, seqno);
  auto it = partials_.find(key);
  if (it != partials_.end() && it->second->data.size() != msg_size) {  // a stale message under a reused seqno
    partials_.erase(it);
    ++drops_.incomplete;
    it = partials_.end();
  }
  if (it == partials_.end()) {
    size_t held = msg_size;
    for (const auto& [k, v] : partials_) held += v->data.size();
    // Evict the oldest incomplete messages: a lost fragment must not hold memory forever.
    while (!partials_.empty() && (partials_.size() >= kMaxPartials || held > kMaxPartialBytes)) {
      auto oldest = std::min_element(partials_.begin(), partials_.end(),
                                     [](const auto& a, const auto& b) { return a.second->age < b.second->age; });
      held -= oldest->second->data.size();
      partials_.erase(oldest);
      ++drops_.incomplete;
    }
    auto part = std::make_unique<Partial>();
    part->data.resize(msg_size);
    part->remaining = count;
    part->recv_utime = recv_utime;
    part->age = ++batch_->arrivals;
    it = partials_.emplace(key, std::move(part)).first;
  }
  Partial& part = *it->second;
  const uint8_t* body = p + kLongHeader;
  size_t body_size = size - kLongHeader;
  if (number == 0) {
    const void* nul = std::memchr(body, 0, std::min(body_size, kMaxChannel + 1));
    if (!nul) {
      partials_.erase(it);
      ++drops_.bad_header;
      return;
    }
    part.channel.assign(reinterpret_cast<const char*>(body));
    body_size -= part.channel.size() + 1;
    body += part.channel.size() + 1;
  }
  if (static_cast<size_t>(offset) + body_size > part.data.size()) {
    partials_.erase(it);
    ++drops_.bad_header;
    return;
  }
  std::memcpy(part.data.data() + offset, body, body_size);
  if (--part.remaining > 0) return;
  std::unique_ptr<Partial> done = std::move(it->second);
  partials_.erase(it);
  if (done->channel.empty()) {  // fragment 0 never came, yet the count says complete: a bad sender
    ++drops_.bad_header;
    return;
  }
  dispatch(done->channel, done->data.data(), static_cast<uint32_t>(done->data.size()), recv_utime);
}

// Up to want datagrams from fd into the batch: how many; 0 when none is waiting (or a transient
// error, counted); -1 on an error that is not ours to fix.
int UdpmBus::receive_batch(int fd, int want) {
  for (int i = 0; i < want; ++i) {
    msghdr& h = batch_->msgs[i].msg_hdr;
    h.msg_name = &batch_->from[i];
    h.msg_namelen = sizeof(sockaddr_in);
    h.msg_control = batch_->control[i].data();
    h.msg_controllen = batch_->control[i].size();
    h.msg_flags = 0;
  }
  const int n = recvmmsg(fd, batch_->msgs.data(), static_cast<unsigned>(want), MSG_DONTWAIT, nullptr);
  if (n >= 0) return n;
  if (errno == EAGAIN || errno == EWOULDBLOCK || errno == EINTR) return 0;
  if (errno == EBADF || errno == ENOTSOCK || errno == EFAULT) return -1;
  ++drops_.receive_error;  // transient (ENOMEM, a pending ICMP error): counted, the node runs on, as with LCM
  return 0;
}

int UdpmBus::handle_latest() {
  if (latest_fd_ < 0) return 0;
  latest_bytes_.clear();
  pending_.clear();
  // Everything waiting (the socket's buffer bounds it), kept in arrival order.
  for (;;) {
    const int n = receive_batch(latest_fd_, kBatch);
    if (n < 0) return -1;
    for (int i = 0; i < n; ++i) {
      const uint8_t* p = batch_->data[i].data();
      const size_t size = batch_->msgs[i].msg_len;
      if (size < kShortHeader || be32(p) != kMagicShort) continue;  // the main socket counts what is not LCM
      size_t offset = 0;
      const char* channel = short_message_channel(p, size, &offset);
      if (!channel) continue;
      LatestSub* sub = nullptr;
      for (const auto& l : latest_)
        if (!l->removed && l->channel == channel) sub = l.get();
      if (!sub) continue;  // not a latest-value channel (the filter was not on yet)
      pending_.push_back({latest_bytes_.size(), static_cast<uint32_t>(size - offset), recv_stamp(batch_->msgs[i].msg_hdr), sub});
      latest_bytes_.insert(latest_bytes_.end(), p + offset, p + size);
    }
    if (n < kBatch) break;
  }
  // Per subscription, newest first, until its handler takes one.
  int taken = 0;
  in_latest_ = true;
  for (size_t s = 0; s < latest_.size(); ++s) {
    LatestSub* sub = latest_[s].get();
    for (auto it = pending_.rbegin(); it != pending_.rend() && !sub->removed; ++it) {
      if (it->sub != sub) continue;
      lcm::ReceiveBuffer rbuf{latest_bytes_.data() + it->offset, it->size, it->recv_utime};
      if (sub->fn(&rbuf, sub->channel)) {
        ++taken;
        break;
      }
    }
  }
  in_latest_ = false;
  latest_.erase(std::remove_if(latest_.begin(), latest_.end(), [](const auto& l) { return l->removed; }), latest_.end());
  return taken;
}

int UdpmBus::handle_ready(int max_messages) {
  if (recv_fd_ < 0) return 0;
  int delivered = 0;
  while (delivered < max_messages) {
    const int want = std::min(kBatch, max_messages - delivered);
    const int n = receive_batch(recv_fd_, want);
    if (n < 0) return delivered > 0 ? delivered : -1;
    if (n == 0) break;
    for (int i = 0; i < n; ++i) {
      const uint8_t* p = batch_->data[i].data();
      const size_t size = batch_->msgs[i].msg_len;
      const int64_t stamp = recv_stamp(batch_->msgs[i].msg_hdr);
      if (size < kShortHeader) {
        ++drops_.not_lcm;
        continue;
      }
      const uint32_t magic = be32(p);
      if (magic == kMagicShort) {
        size_t offset = 0;
        const char* channel = short_message_channel(p, size, &offset);
        if (!channel) {
          ++drops_.bad_header;
          continue;
        }
        channel_.assign(channel, offset - kShortHeader - 1);
        dispatch(channel_, const_cast<uint8_t*>(p + offset), static_cast<uint32_t>(size - offset), stamp);
        ++delivered;
      } else if (magic == kMagicLong) {
        on_fragment(p, size, batch_->from[i], stamp);
        ++delivered;  // a fragment counts as work done, complete or not
      } else {
        ++drops_.not_lcm;
      }
    }
    if (n < want) break;
  }
  return delivered;
}

void UdpmBus::filter_channels(const std::optional<std::vector<std::string>>& channels, std::string* why) {
  wanted_ = channels;
  wanted_set_ = true;
  apply_filters(why);
}

}  // namespace tether

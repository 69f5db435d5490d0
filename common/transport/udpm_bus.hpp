#pragma once
// LCM's UDP multicast, received on the caller's thread (common/transport/bus.hpp).
//
// Why not lcm::LCM for udpm://: LCM 1.3 receives on a thread of its own, which selects, reads the
// datagram, queues it under a mutex and writes a byte to a pipe; the node's thread then wakes on
// the pipe, reads the byte and takes the message off the queue. Two wake-ups and about six system
// calls per message and subscriber process, on a loop whose messages are a few hundred bytes at
// 0.5-1 kHz. Here the node's own poll wakes on the socket and recvmmsg takes every datagram that
// is waiting: one wake-up per burst, two system calls. The packets are LCM's (LC02 short, LC03
// fragmented, the same sequence numbers), so LCM programs and this bus share one group.
//
// Latest-value subscriptions (Bus::subscribe_latest) get a second socket on the same group, whose
// kernel filter takes only their channels and only one-datagram (LC02) messages, and which the
// node does not poll: handle_latest() drains it when the node acts anyway, so state that arrives
// at 500 Hz costs a node that samples it at 90 Hz no wake-up of its own. A latest-value channel
// leaves the main socket's filter. Messages over one datagram (64 KB) cannot be delivered that way.
//
// What it does not do that LCM does: the start-up self test (deploy/bus-check tests the route),
// and per-subscription queues (the socket's receive buffer is the one queue: recv_buf_size).
#include <netinet/in.h>

#include <cstdint>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <vector>

#include "common/transport/bus.hpp"
#include "common/transport/subscription_table.hpp"

namespace tether {

struct UdpmAddress {
  in_addr group{};
  uint16_t port = 0;  // host order
  int ttl = 0;
  int recv_buf_size = 0;  // 0: the kernel's default
};
// Parses udpm://ADDR:PORT?ttl=N&recv_buf_size=B (LCM's syntax and defaults: 239.255.76.67:7667,
// ttl 0). Throws std::invalid_argument with one line for anything else.
UdpmAddress parse_udpm_url(const std::string& url);

class UdpmBus final : public Bus {
 public:
  // Throws std::runtime_error with one line when the bus cannot be opened (no multicast route,
  // a socket option refused).
  explicit UdpmBus(const std::string& url);
  ~UdpmBus() override;
  UdpmBus(const UdpmBus&) = delete;
  UdpmBus& operator=(const UdpmBus&) = delete;

  int publish(const std::string& channel, const void* data, unsigned size) override;
  void unsubscribe(BusSubscription* s) override;
  int fileno() override { return recv_fd_; }
  int handle_ready(int max_messages) override;
  int handle_latest() override;
  void filter_channels(const std::optional<std::vector<std::string>>& channels, std::string* why) override;

  // What the receive path dropped: not LCM packets, bad headers, fragments of messages that never
  // completed (a lost datagram), failed receives, for the heartbeat's counters.
  struct Drops {
    int64_t not_lcm = 0, bad_header = 0, incomplete = 0, receive_error = 0;
  };
  const Drops& drop_counts() const { return drops_; }
  std::vector<std::pair<const char*, int64_t>> drops() const override {
    return {{"not_lcm", drops_.not_lcm},
            {"bad_header", drops_.bad_header},
            {"incomplete", drops_.incomplete},
            {"receive_error", drops_.receive_error}};
  }
  int64_t drops_total() const override { return drops_.not_lcm + drops_.bad_header + drops_.incomplete + drops_.receive_error; }

 protected:
  BusSubscription* add_subscription(const std::string& channel, Handler fn, int queue_capacity) override;
  BusSubscription* add_latest_subscription(const std::string& channel, LatestHandler fn) override;

 private:
  struct Partial;
  struct LatestSub;
  struct Pending {  // one latest-value message of this drain, in latest_bytes_
    size_t offset;
    uint32_t size;
    int64_t recv_utime;
    LatestSub* sub;
  };
  int open_socket();
  void apply_filters(std::string* why = nullptr);
  int receive_batch(int fd, int want);
  void dispatch(const std::string& channel, void* data, uint32_t size, int64_t recv_utime);
  void on_fragment(const uint8_t* packet, size_t size, const sockaddr_in& from, int64_t recv_utime);

  std::string url_;
  UdpmAddress address_;
  sockaddr_in dest_{};
  int recv_fd_ = -1, send_fd_ = -1, latest_fd_ = -1;
  std::mutex send_mutex_;  // one sequence number per message, fragments of one message together
  uint32_t seqno_ = 0;

  SubscriptionTable subs_;
  std::string channel_;  // reused per message

  struct Batch;
  std::unique_ptr<Batch> batch_;
  std::map<std::pair<uint64_t, uint32_t>, std::unique_ptr<Partial>> partials_;  // (sender, seqno)
  Drops drops_;

  std::vector<std::unique_ptr<LatestSub>> latest_;
  std::vector<uint8_t> latest_bytes_;  // reused per drain
  std::vector<Pending> pending_;
  bool in_latest_ = false;  // inside handle_latest's handlers: unsubscribe defers the removal
  // What the runtime last asked the main socket to take (all the node's channels).
  std::optional<std::vector<std::string>> wanted_;
  bool wanted_set_ = false;  // until the runtime asks, the main socket takes everything
};

}  // namespace tether

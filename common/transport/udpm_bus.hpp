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
// What it does not do that LCM does: the start-up self test (deploy/bus-check tests the route),
// and per-subscription queues (the socket's receive buffer is the one queue: recv_buf_size).
#include <netinet/in.h>

#include <cstdint>
#include <map>
#include <memory>
#include <mutex>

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

 private:
  struct Partial;
  void open_receive_socket();
  void dispatch(const std::string& channel, void* data, uint32_t size, int64_t recv_utime);
  void on_fragment(const uint8_t* packet, size_t size, const sockaddr_in& from, int64_t recv_utime);

  std::string url_;
  UdpmAddress address_;
  sockaddr_in dest_{};
  int recv_fd_ = -1, send_fd_ = -1;
  std::mutex send_mutex_;  // one sequence number per message, fragments of one message together
  uint32_t seqno_ = 0;

  SubscriptionTable subs_;
  std::string channel_;  // reused per message

  struct Batch;
  std::unique_ptr<Batch> batch_;
  std::map<std::pair<uint64_t, uint32_t>, std::unique_ptr<Partial>> partials_;  // (sender, seqno)
  Drops drops_;
};

}  // namespace tether

// The direct UDP multicast bus (common/transport/udpm_bus.hpp): it speaks LCM's packets, so
// lcm::LCM and it read each other, short and fragmented; exact and pattern subscriptions, an
// unsubscribe from inside a handler, the kernel filter on its own socket, a bounded burst per
// call; and what is not a good LCM packet is counted and never handed to a handler. Real UDP
// multicast on loopback (ttl=0), each test on its own port.
#include <gtest/gtest.h>

#include <arpa/inet.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <chrono>
#include <cstring>
#include <map>

#include "common/runtime.hpp"
#include "common/transport/lcm_bus.hpp"
#include "common/transport/udpm_bus.hpp"
#include "tests/support/test_bus.hpp"

using namespace tether;

namespace {

std::string url(int port) {
  return "udpm://239.255.76.67:" + std::to_string(port) + "?ttl=0";
}

struct Heard {
  std::map<std::string, int> n;
  std::map<std::string, std::vector<uint8_t>> last;
  void on(const lcm::ReceiveBuffer* rb, const std::string& channel) {
    ++n[channel];
    const auto* p = static_cast<const uint8_t*>(rb->data);
    last[channel].assign(p, p + rb->data_size);
  }
};

// Dispatches what arrives on either side for 300 ms.
void pump(Bus& a, lcm::LCM* b = nullptr, int ms = 300) {
  const auto end = std::chrono::steady_clock::now() + std::chrono::milliseconds(ms);
  while (std::chrono::steady_clock::now() < end) {
    a.handle_ready(1000);
    if (b)
      b->handleTimeout(5);
    else
      usleep(2000);
  }
}

std::vector<uint8_t> pattern(size_t n, uint8_t seed) {
  std::vector<uint8_t> v(n);
  for (size_t i = 0; i < n; ++i) v[i] = static_cast<uint8_t>(seed + i * 7 + (i >> 11));
  return v;
}

// Sends raw bytes to the group, as a forger or a broken program would.
void send_raw(int port, const std::vector<uint8_t>& bytes) {
  const int fd = socket(AF_INET, SOCK_DGRAM, 0);
  const unsigned char ttl = 0;
  setsockopt(fd, IPPROTO_IP, IP_MULTICAST_TTL, &ttl, sizeof ttl);
  sockaddr_in to{};
  to.sin_family = AF_INET;
  to.sin_port = htons(static_cast<uint16_t>(port));
  inet_aton("239.255.76.67", &to.sin_addr);
  ASSERT_EQ(sendto(fd, bytes.data(), bytes.size(), 0, reinterpret_cast<sockaddr*>(&to), sizeof to),
            static_cast<ssize_t>(bytes.size()));
  close(fd);
}

std::vector<uint8_t> be32(uint32_t v) {
  return {uint8_t(v >> 24), uint8_t(v >> 16), uint8_t(v >> 8), uint8_t(v)};
}
std::vector<uint8_t> be16(uint16_t v) {
  return {uint8_t(v >> 8), uint8_t(v)};
}
std::vector<uint8_t> cat(std::initializer_list<std::vector<uint8_t>> parts) {
  std::vector<uint8_t> out;
  for (const auto& p : parts) out.insert(out.end(), p.begin(), p.end());
  return out;
}
std::vector<uint8_t> text(const std::string& s, bool nul = true) {
  std::vector<uint8_t> v(s.begin(), s.end());
  if (nul) v.push_back(0);
  return v;
}

}  // namespace

TEST(UdpmBus, LcmAndTheDirectBusReadEachOtherShortAndFragmented) {
  // Room in both sockets for the burst (3 x 200 KB each way; the kernel's default is 208 KB).
  const std::string u = url(tether::testing::unique_test_port()) + "&recv_buf_size=4194304";
  UdpmBus direct(u);
  auto lcm = open_lcm(u);
  Heard at_direct, at_lcm;
  direct.subscribe("FROM_LCM", &Heard::on, &at_direct);
  direct.subscribe("OWN", &Heard::on, &at_direct);  // a process hears its own messages, as with LCM
  lcm->subscribe("FROM_DIRECT", &Heard::on, &at_lcm)->setQueueCapacity(100);
  const auto small = pattern(300, 1), large = pattern(200'000, 9);  // large: 4 LC03 fragments
  for (int i = 0; i < 3; ++i) {
    lcm->publish("FROM_LCM", small.data(), small.size());
    lcm->publish("FROM_LCM", large.data(), large.size());
    ASSERT_EQ(direct.publish("FROM_DIRECT", small.data(), small.size()), 0);
    ASSERT_EQ(direct.publish("FROM_DIRECT", large.data(), large.size()), 0);
  }
  ASSERT_EQ(direct.publish("OWN", small.data(), small.size()), 0);
  pump(direct, lcm.get());
  EXPECT_EQ(at_direct.n["FROM_LCM"], 6);
  EXPECT_EQ(at_lcm.n["FROM_DIRECT"], 6);
  EXPECT_EQ(at_direct.n["OWN"], 1);
  EXPECT_EQ(at_direct.last["FROM_LCM"], large);  // the fragments reassembled in order, byte for byte
  EXPECT_EQ(at_lcm.last["FROM_DIRECT"], large);
  EXPECT_EQ(direct.drop_counts().incomplete, 0);
  EXPECT_EQ(direct.drop_counts().bad_header, 0);
}

TEST(UdpmBus, PatternsMatchWholeNamesAndAHandlerMayUnsubscribeItself) {
  const std::string u = url(tether::testing::unique_test_port());
  UdpmBus bus(u);
  Heard exact, pat;
  int once = 0;
  BusSubscription* self = nullptr;
  bus.subscribe("A", &Heard::on, &exact);
  bus.subscribe("TETHER_.*", &Heard::on, &pat);
  self = bus.subscribe("A", [&](const lcm::ReceiveBuffer*, const std::string&) {
    ++once;
    bus.unsubscribe(self);  // inside its own dispatch
  });
  const uint8_t b = 1;
  for (const char* ch : {"A", "A", "TETHER_X", "XTETHER_X", "AA"}) bus.publish(ch, &b, 1);
  pump(bus);
  EXPECT_EQ(once, 1);
  EXPECT_EQ(exact.n["A"], 2);  // the other subscription to A still hears both
  EXPECT_EQ(exact.n["AA"], 0);
  EXPECT_EQ(pat.n["TETHER_X"], 1);
  EXPECT_EQ(pat.n["XTETHER_X"], 0);  // the regex is anchored at both ends, as LCM's
  EXPECT_THROW(bus.subscribe("(", &Heard::on, &pat), std::runtime_error);
}

TEST(UdpmBus, WhatIsNotAGoodLcmPacketIsCountedAndNeverDelivered) {
  const int port = tether::testing::unique_test_port();
  UdpmBus bus(url(port));
  Heard h;
  bus.subscribe(".*", &Heard::on, &h);
  send_raw(port, text("hello, not LCM"));
  send_raw(port, {0x4c, 0x43});                                                      // shorter than a header
  send_raw(port, cat({be32(0x4c433032), be32(1), std::vector<uint8_t>(100, 'A')}));  // a channel without its NUL
  // Fragments: number beyond the count; an offset past the message; a count of zero.
  send_raw(port, cat({be32(0x4c433033), be32(2), be32(10), be32(0), be16(3), be16(2), text("C"), {1, 2}}));
  send_raw(port, cat({be32(0x4c433033), be32(3), be32(10), be32(9), be16(1), be16(2), {1, 2, 3}}));
  send_raw(port, cat({be32(0x4c433033), be32(4), be32(10), be32(0), be16(0), be16(0), text("C"), {1}}));
  pump(bus);
  EXPECT_TRUE(h.n.empty());
  EXPECT_EQ(bus.drop_counts().not_lcm, 2);
  EXPECT_GE(bus.drop_counts().bad_header, 4);
  // A good packet after all that still arrives.
  send_raw(port, cat({be32(0x4c433032), be32(5), text("GOOD"), {42}}));
  pump(bus);
  EXPECT_EQ(h.n["GOOD"], 1);
  EXPECT_EQ(h.last["GOOD"], std::vector<uint8_t>{42});
}

TEST(UdpmBus, FragmentsOfMessagesThatNeverCompleteAreEvicted) {
  const int port = tether::testing::unique_test_port();
  UdpmBus bus(url(port));
  Heard h;
  bus.subscribe(".*", &Heard::on, &h);
  // 200 messages whose second fragment was lost: none is delivered, and the bus holds at most
  // its bound of incomplete messages (the rest counted as incomplete when evicted).
  for (uint32_t seq = 0; seq < 200; ++seq)
    send_raw(port, cat({be32(0x4c433033), be32(seq), be32(1000), be32(0), be16(0), be16(2), text("BIG"),
                        std::vector<uint8_t>(100, 7)}));
  pump(bus);
  EXPECT_TRUE(h.n.empty());
  EXPECT_GE(bus.drop_counts().incomplete, 200 - 64);
}

TEST(UdpmBus, TheKernelFilterWorksOnItsSocketAndABurstIsDeliveredInBoundedSlices) {
  const int port = tether::testing::unique_test_port();
  const std::string u = url(port);
  UdpmBus bus(u);
  Heard h;
  bus.subscribe("KEEP", &Heard::on, &h);
  bus.subscribe("DROP", &Heard::on, &h);
  std::string why;
  bus.filter_channels(std::vector<std::string>{"KEEP"}, &why);
  EXPECT_NE(why.find("1 channels on port " + std::to_string(port) + " (1 socket)"), std::string::npos) << why;
  const uint8_t b = 1;
  for (int i = 0; i < 40; ++i) {
    bus.publish("KEEP", &b, 1);
    bus.publish("DROP", &b, 1);
  }
  usleep(100'000);
  EXPECT_EQ(bus.handle_ready(10), 10);  // no more than asked, the rest stays queued in the kernel
  EXPECT_EQ(h.n["KEEP"], 10);
  pump(bus);
  EXPECT_EQ(h.n["KEEP"], 40);
  EXPECT_EQ(h.n["DROP"], 0);  // dropped by the kernel
  bus.filter_channels(std::nullopt, &why);
  bus.publish("DROP", &b, 1);
  pump(bus);
  EXPECT_EQ(h.n["DROP"], 1);
}

TEST(UdpmBus, UrlsAreLcmsSyntaxAndAnythingElseIsOneClearLine) {
  const UdpmAddress d = parse_udpm_url("udpm://");
  EXPECT_EQ(d.port, 7667);
  EXPECT_EQ(d.ttl, 0);
  const UdpmAddress a = parse_udpm_url("udpm://239.1.2.3:7001?ttl=1&recv_buf_size=4194304");
  EXPECT_EQ(a.port, 7001);
  EXPECT_EQ(a.ttl, 1);
  EXPECT_EQ(a.recv_buf_size, 4194304);
  for (const char* bad : {"udpm://10.0.0.1:7667", "udpm://239.1.2.3:99999", "udpm://239.1.2.3:7667?ttl=300",
                          "udpm://239.1.2.3:7667?colour=red", "memq://"}) {
    try {
      parse_udpm_url(bad);
      ADD_FAILURE() << bad << " was accepted";
    } catch (const std::invalid_argument& e) {
      EXPECT_EQ(std::string(e.what()).find('\n'), std::string::npos);
    }
  }
  EXPECT_THROW(UdpmBus("udpm://239.1.2.3:7667?colour=red"), std::runtime_error);
}

TEST(UdpmBus, TheRuntimeChoosesItForUdpmUnlessTetherTransportSaysLcm) {
  const std::string u = tether::testing::unique_test_lcm_url();
  EXPECT_NE(dynamic_cast<UdpmBus*>(open_bus(u).get()), nullptr);
  EXPECT_NE(dynamic_cast<LcmBus*>(open_bus("memq://").get()), nullptr);
  setenv("TETHER_TRANSPORT", "lcm", 1);
  EXPECT_NE(dynamic_cast<LcmBus*>(open_bus(u).get()), nullptr);
  setenv("TETHER_TRANSPORT", "carrier-pigeon", 1);
  EXPECT_THROW(open_bus(u), std::runtime_error);
  unsetenv("TETHER_TRANSPORT");
}

// A latest-value subscription: 500 Hz of state must not wake a node that samples it. Its channel
// never makes the bus's descriptor readable (nor reaches the main socket's handlers), and one
// handle_latest() hands over only the newest of everything that arrived.
TEST(UdpmBus, ALatestValueChannelNeverWakesTheNodeAndOnlyItsNewestIsDelivered) {
  const int port = tether::testing::unique_test_port();
  UdpmBus bus(url(port));
  Heard every;
  bus.subscribe("EVERY", &Heard::on, &every);
  std::vector<uint8_t> got;
  int calls = 0;
  bus.subscribe_latest("STATE", [&](const lcm::ReceiveBuffer* rb, const std::string& ch) {
    EXPECT_EQ(ch, "STATE");
    ++calls;
    const auto* p = static_cast<const uint8_t*>(rb->data);
    got.assign(p, p + rb->data_size);
    return true;
  });
  std::string why;
  bus.filter_channels(std::vector<std::string>{"EVERY", "STATE"}, &why);
  EXPECT_NE(why.find("1 channels on port"), std::string::npos) << why;  // STATE is not the main socket's
  EXPECT_NE(why.find("1 latest-value channel"), std::string::npos) << why;
  for (uint8_t i = 0; i < 50; ++i) bus.publish("STATE", &i, 1);
  usleep(100'000);
  pollfd pfd{bus.fileno(), POLLIN, 0};
  EXPECT_EQ(poll(&pfd, 1, 0), 0) << "a latest-value channel woke the node";
  EXPECT_EQ(bus.handle_ready(1000), 0);
  EXPECT_EQ(bus.handle_latest(), 1);
  EXPECT_EQ(calls, 1);
  EXPECT_EQ(got, std::vector<uint8_t>{49}) << "not the newest";
  EXPECT_EQ(bus.handle_latest(), 0) << "nothing new arrived";
  EXPECT_EQ(calls, 1);
  const uint8_t b = 7;
  bus.publish("EVERY", &b, 1);  // the main socket still wakes for its own channels
  usleep(50'000);
  EXPECT_EQ(poll(&pfd, 1, 0), 1);
  pump(bus);
  EXPECT_EQ(every.n["EVERY"], 1);
  EXPECT_EQ(every.n["STATE"], 0);
}

// The newest is not simply taken: when the handler refuses it (a forged or undecodable message)
// the one before it is offered, so a flood of forgeries cannot hide the genuine state behind it.
TEST(UdpmBus, ARefusedNewestMessageDoesNotHideTheGenuineOneBeforeIt) {
  const int port = tether::testing::unique_test_port();
  UdpmBus bus(url(port));
  std::vector<uint8_t> taken;
  int offered = 0;
  bus.subscribe_latest("STATE", [&](const lcm::ReceiveBuffer* rb, const std::string&) {
    ++offered;
    const auto* p = static_cast<const uint8_t*>(rb->data);
    if (p[0] == 0xff) return false;  // "does not open"
    taken.assign(p, p + rb->data_size);
    return true;
  });
  bus.filter_channels(std::vector<std::string>{"STATE"}, nullptr);
  for (uint8_t genuine : {uint8_t{1}, uint8_t{2}}) bus.publish("STATE", &genuine, 1);
  const uint8_t forged = 0xff;
  for (int i = 0; i < 200; ++i) bus.publish("STATE", &forged, 1);
  usleep(100'000);
  EXPECT_EQ(bus.handle_latest(), 1);
  EXPECT_EQ(taken, std::vector<uint8_t>{2});
  EXPECT_EQ(offered, 201) << "every forgery newer than the genuine state, then the genuine state";
  for (int i = 0; i < 5; ++i) bus.publish("STATE", &forged, 1);
  usleep(50'000);
  EXPECT_EQ(bus.handle_latest(), 0) << "only forgeries arrived: nothing is taken, the node keeps what it had";
  EXPECT_EQ(taken, std::vector<uint8_t>{2});
  EXPECT_THROW(bus.subscribe_latest("STATE.*", [](const lcm::ReceiveBuffer*, const std::string&) { return true; }),
               std::invalid_argument);
}

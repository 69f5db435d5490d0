// The kernel's channel filter (common/bus_filter.hpp): with it on LCM's own receive socket, a
// channel the process subscribes to in LCM but not in the filter never arrives (the kernel
// dropped it), the filtered channels do, fragments of a large message do, and detaching (a
// pattern subscription, or the raw handle taken) brings everything back. Real LCM over UDP
// multicast on loopback (ttl=0), on this test's own port.
#include <gtest/gtest.h>

#include <chrono>
#include <map>

#include "common/bus_filter.hpp"
#include "common/runtime.hpp"

using namespace tether;

namespace {

// Each test its own port: ctest runs them in parallel processes.
std::string url(int port) {
  return "udpm://239.255.76.67:" + std::to_string(port) + "?ttl=0";
}

struct Counts {
  std::map<std::string, int> n;
  std::map<std::string, size_t> bytes;
  void on(const lcm::ReceiveBuffer* rb, const std::string& channel) {
    ++n[channel];
    bytes[channel] = rb->data_size;
  }
};

// Publishes `each` messages on every channel, then dispatches what arrives for 300 ms.
void exchange(lcm::LCM& rx, lcm::LCM& tx, const std::vector<std::string>& channels, int each, size_t size = 64) {
  std::vector<uint8_t> payload(size, 0x5a);
  for (int i = 0; i < each; ++i)
    for (const auto& c : channels) tx.publish(c, payload.data(), static_cast<unsigned>(payload.size()));
  const auto end = std::chrono::steady_clock::now() + std::chrono::milliseconds(300);
  while (std::chrono::steady_clock::now() < end) rx.handleTimeout(20);
}

}  // namespace

TEST(BusFilter, TheKernelDropsWhatTheFilterDoesNotNameAndKeepsWhatItDoes) {
  const std::string kUrl = url(7734);
  auto rx = open_lcm(kUrl);
  auto tx = open_lcm(kUrl);
  Counts c;
  for (const char* ch : {"TETHER_COMMAND", "TETHER_COMMANDX", "TETHER_COMMAN", "B"})
    rx->subscribe(ch, &Counts::on, &c)->setQueueCapacity(1000);
  ASSERT_GE(rx->getFileno(), 0);
  std::string why;
  ASSERT_GE(apply_bus_filter(kUrl, std::vector<std::string>{"TETHER_COMMAND", "B"}, &why), 1) << why;
  EXPECT_NE(why.find("2 channels on port 7734"), std::string::npos) << why;
  exchange(*rx, *tx, {"TETHER_COMMAND", "TETHER_COMMANDX", "TETHER_COMMAN", "B"}, 20);
  EXPECT_EQ(c.n["TETHER_COMMAND"], 20);
  EXPECT_EQ(c.n["B"], 20);
  // A longer name and a prefix of a filtered one are other channels: dropped before LCM saw them.
  EXPECT_EQ(c.n["TETHER_COMMANDX"], 0);
  EXPECT_EQ(c.n["TETHER_COMMAN"], 0);
}

TEST(BusFilter, EveryFragmentOfALargeMessagePasses) {
  const std::string kUrl = url(7735) + "&recv_buf_size=2097152";
  auto rx = open_lcm(kUrl);
  auto tx = open_lcm(kUrl);
  Counts c;
  rx->subscribe("TETHER_CAMERA_FRONT", &Counts::on, &c)->setQueueCapacity(100);
  rx->getFileno();
  ASSERT_GE(apply_bus_filter(kUrl, std::vector<std::string>{"TETHER_CAMERA_FRONT"}), 1);
  exchange(*rx, *tx, {"TETHER_CAMERA_FRONT"}, 3, 150'000);  // LCM sends this in 3 fragments
  EXPECT_EQ(c.n["TETHER_CAMERA_FRONT"], 3);
  EXPECT_EQ(c.bytes["TETHER_CAMERA_FRONT"], 150'000u);
}

TEST(BusFilter, APatternOrNoListTakesTheFilterOff) {
  const std::string kUrl = url(7736);
  auto rx = open_lcm(kUrl);
  auto tx = open_lcm(kUrl);
  Counts c;
  rx->subscribe("A", &Counts::on, &c)->setQueueCapacity(1000);
  rx->subscribe("B", &Counts::on, &c)->setQueueCapacity(1000);
  rx->getFileno();
  ASSERT_GE(apply_bus_filter(kUrl, std::vector<std::string>{"A"}), 1);
  exchange(*rx, *tx, {"A", "B"}, 10);
  EXPECT_EQ(c.n["B"], 0);
  std::string why;
  ASSERT_GE(apply_bus_filter(kUrl, std::vector<std::string>{"A", "TETHER_.*"}, &why), 1);
  EXPECT_NE(why.find("no kernel channel filter"), std::string::npos) << why;
  exchange(*rx, *tx, {"A", "B"}, 10);
  EXPECT_EQ(c.n["B"], 10);
  ASSERT_GE(apply_bus_filter(kUrl, std::vector<std::string>{"A"}), 1);
  ASSERT_GE(apply_bus_filter(kUrl, std::nullopt), 1);
  exchange(*rx, *tx, {"A", "B"}, 10);
  EXPECT_EQ(c.n["B"], 20);
  EXPECT_EQ(c.n["A"], 30);
}

TEST(BusFilter, NonMulticastUrlsAndOverlongNamesAreRefusedCleanly) {
  std::string why;
  EXPECT_EQ(apply_bus_filter("memq://", std::vector<std::string>{"A"}, &why), 0);
  EXPECT_NE(why.find("not udpm"), std::string::npos);
  EXPECT_THROW(lcm_channel_filter({std::string(200, 'x')}), std::invalid_argument);
  // Applied, such a name takes the filter off instead of failing the node.
  const std::string kUrl = url(7738);
  auto rx = open_lcm(kUrl);
  Counts c;
  rx->subscribe("B", &Counts::on, &c)->setQueueCapacity(100);
  rx->getFileno();
  ASSERT_GE(apply_bus_filter(kUrl, std::vector<std::string>{"A"}), 1);
  ASSERT_GE(apply_bus_filter(kUrl, std::vector<std::string>{"A", std::string(200, 'x')}, &why), 1);
  EXPECT_NE(why.find("too long"), std::string::npos) << why;
  auto tx = open_lcm(kUrl);
  exchange(*rx, *tx, {"B"}, 5);
  EXPECT_EQ(c.n["B"], 5);
  EXPECT_TRUE(is_channel_pattern("TETHER_.*"));
  EXPECT_FALSE(is_channel_pattern("TETHER_COMMAND"));
}

// A socket the process had before (a parent's, inherited) is not filtered: the filter would be
// the parent's too.
TEST(BusFilter, SocketsThatWereThereBeforeAreLeftAlone) {
  const std::string kUrl = url(7737);
  auto parent = open_lcm(kUrl);
  Counts c;
  parent->subscribe("B", &Counts::on, &c)->setQueueCapacity(1000);
  parent->getFileno();
  const auto before = bus_sockets(kUrl);
  ASSERT_EQ(before.size(), 1u);
  auto mine = open_lcm(kUrl);
  Counts m;
  mine->subscribe("A", &Counts::on, &m)->setQueueCapacity(1000);
  mine->getFileno();
  EXPECT_EQ(apply_bus_filter(kUrl, std::vector<std::string>{"A"}, nullptr, before), 1);
  auto tx = open_lcm(kUrl);
  exchange(*parent, *tx, {"A", "B"}, 10);
  EXPECT_EQ(c.n["B"], 10);  // the earlier socket still hears B
}

TEST(BusFilter, TheReceiveBufferIsAddedOnlyWhereTheUrlHasNone) {
  EXPECT_EQ(with_recv_buf_size("udpm://239.255.76.67:7667", 4096), "udpm://239.255.76.67:7667?recv_buf_size=4096");
  EXPECT_EQ(with_recv_buf_size("udpm://239.255.76.67:7667?ttl=0", 4096), "udpm://239.255.76.67:7667?ttl=0&recv_buf_size=4096");
  EXPECT_EQ(with_recv_buf_size("udpm://g:1?recv_buf_size=9", 4096), "udpm://g:1?recv_buf_size=9");
  EXPECT_EQ(with_recv_buf_size("memq://", 4096), "memq://");
  EXPECT_EQ(with_recv_buf_size("udpm://g:1", 0), "udpm://g:1");
}

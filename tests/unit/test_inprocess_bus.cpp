// Lockstep's in-process bus (common/transport/inprocess_bus.hpp): what memq:// did, without the
// pipe — one FIFO over every publisher, handlers in subscription order, a message published from
// a handler delivered after those already queued, a bounded drain, and an unsubscribe from inside
// a handler. The lockstep determinism tests (byte-identical streams) cover it end to end.
#include <gtest/gtest.h>

#include "common/transport/inprocess_bus.hpp"

using namespace tether;

TEST(InProcessBus, DeliversInPublishOrderToHandlersInSubscriptionOrder) {
  InProcessBus bus;
  std::vector<std::string> seen;
  auto note = [&](const char* who) {
    return [&seen, who](const lcm::ReceiveBuffer* rb, const std::string& ch) {
      seen.push_back(std::string(who) + ":" + ch + ":" + std::to_string(static_cast<const uint8_t*>(rb->data)[0]));
    };
  };
  bus.subscribe("A", note("first"));
  bus.subscribe(".*", note("all"));
  bus.subscribe("A", [&](const lcm::ReceiveBuffer* rb, const std::string&) {
    const uint8_t v = static_cast<const uint8_t*>(rb->data)[0];
    if (v == 1) {
      const uint8_t echo = 9;
      bus.publish("B", &echo, 1);  // queued behind what is already there
    }
  });
  const uint8_t one = 1, two = 2;
  bus.publish("A", &one, 1);
  bus.publish("C", &two, 1);
  EXPECT_EQ(bus.queued(), 2u);
  EXPECT_EQ(bus.handle_ready(1), 1);  // bounded: one message
  EXPECT_EQ(bus.handle_ready(100), 2);
  EXPECT_EQ(bus.handle_ready(100), 0);
  const std::vector<std::string> want = {"first:A:1", "all:A:1", "all:C:2", "all:B:9"};
  EXPECT_EQ(seen, want);
  EXPECT_EQ(bus.fileno(), -1);
}

TEST(InProcessBus, AHandlerMayUnsubscribeItselfAndTheBytesAreTheCallersCopy) {
  InProcessBus bus;
  int calls = 0;
  BusSubscription* self = nullptr;
  std::vector<uint8_t> got;
  self = bus.subscribe("X", [&](const lcm::ReceiveBuffer* rb, const std::string&) {
    ++calls;
    const auto* p = static_cast<const uint8_t*>(rb->data);
    got.assign(p, p + rb->data_size);
    bus.unsubscribe(self);
  });
  std::vector<uint8_t> payload = {1, 2, 3};
  bus.publish("X", payload.data(), 3);
  payload[0] = 42;  // after publish: the bus holds its own copy
  bus.publish("X", payload.data(), 3);
  bus.handle_ready(10);
  EXPECT_EQ(calls, 1);
  EXPECT_EQ(got, (std::vector<uint8_t>{1, 2, 3}));
}

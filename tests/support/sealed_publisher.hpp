#pragma once
// A test that puts messages on a lockstep bus from outside any node seals them as a node would
// (the lockstep key), or the nodes refuse them as forgeries (rx.<channel>.unsealed).
#include "common/runtime.hpp"

namespace tether::testing {

class SealedPublisher {
 public:
  explicit SealedPublisher(Lockstep& ls, std::string sender = "test@lockstep")
      : bus_(ls.bus(), ls.clock(), ls.keys(), std::move(sender), 1) {}
  template <class Msg>
  void publish(const std::string& channel, const Msg& msg) {
    bus_.publish(channel, msg);
  }
  void publish_raw(const std::string& channel, const std::vector<uint8_t>& bytes) {
    bus_.publish_raw(channel, bytes.data(), bytes.size());
  }

 private:
  BusClient bus_;
};

}  // namespace tether::testing

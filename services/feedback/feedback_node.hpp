#pragma once
#include <cstdio>

#include "common/node.hpp"
#include "services/feedback/feedback.hpp"

namespace tether {

// tether-feedback on the bus. On a terminal the status line is redrawn in place (10 Hz);
// otherwise (a pipe, a log) one status line per second. Transitions always get a line.
class FeedbackNode final : public Node {
 public:
  FeedbackNode(std::FILE* out, bool tty) : out_(out), tty_(tty) {}
  std::string service_name() const override { return "feedback"; }
  void setup(NodeContext& ctx) override;

 private:
  FeedbackCore core_;
  std::FILE* out_;
  bool tty_;
  int ticks_ = 0;
};

}  // namespace tether

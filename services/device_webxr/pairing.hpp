#pragma once
// Who may drive: the WebSocket that carries a headset's frames moves the arm, and a port on the
// LAN is open to every host there and to every page in the headset's browser (WebSockets are not
// bound by the same-origin policy). So a connection is accepted only when
//   - its Origin is this server's own page (https://<the Host it asked for>): another site open in
//     the same browser cannot connect in the user's name;
//   - it carries the pairing code (?pair=CODE) the service printed at start (8 characters from a
//     32-letter alphabet, 40 bits, compared in constant time): another host on the LAN cannot;
//   - fewer than max_failures wrong attempts were made in the last window_s: guessing is bounded
//     (after that, every new connection is refused until the window passes: a host that keeps
//     guessing locks the headset out too, which is the safe side).
// Pure: the request's fields and the time in.
#include <deque>
#include <string>

#include "common/clock.hpp"

namespace tether {

struct PairingConfig {
  int max_failures = 10;  // wrong attempts within window_s before every new connection is refused
  double window_s = 60;   // [s]
};

class PairingGate {
 public:
  // code "" makes a random one (/dev/urandom).
  explicit PairingGate(std::string code = "", PairingConfig config = {});

  // "" when the connection may open; else why not (one line).
  std::string admit(const std::string& origin, const std::string& host, const std::string& pair, Micros now_us);
  const std::string& code() const { return code_; }
  static std::string random_code();
  void set_tls(bool tls) { tls_ = tls; }  // the scheme the Origin must have: https (or http with --no-tls)

 private:
  std::string code_;
  PairingConfig cfg_;
  bool tls_ = true;
  std::deque<Micros> failures_;
};

}  // namespace tether

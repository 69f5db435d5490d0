// tether-link: the two-host rig's link (tools/two_host/README.md). Runs in the namespace between
// the operator's and the robot's, joined to the LCM multicast group on both veth interfaces, and
// forwards every datagram from one side to the other through that direction's impairment (delay,
// jitter, loss, reorder, duplication, a bandwidth cap, a partition). Nothing else joins the two
// hosts: the kernel does not route multicast, and both sides send with ttl=1.
// A control socket takes one line per datagram: "<to_robot|to_operator|both> <impairment>", e.g.
// "both delay_ms=20 jitter_ms=5 loss=0.05", "both down", "both up"; the answer is "ok ..." or
// "error ...". SIGTERM/SIGINT print the counts (and write --json) and exit 0.
#include <arpa/inet.h>
#include <net/if.h>
#include <netinet/in.h>
#include <poll.h>
#include <signal.h>
#include <sys/prctl.h>
#include <sys/socket.h>
#include <sys/un.h>
#include <time.h>
#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <map>
#include <queue>
#include <stdexcept>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "common/cli.hpp"
#include "tools/two_host/link_control.hpp"
#include "tools/two_host/link_impairment.hpp"

using namespace tether;

namespace {

volatile sig_atomic_t g_stop = 0;
void on_signal(int) {
  g_stop = 1;
}

int64_t now_us() {
  timespec ts{};
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return static_cast<int64_t>(ts.tv_sec) * 1'000'000 + ts.tv_nsec / 1000;
}

[[noreturn]] void fail(const std::string& what) {
  std::fprintf(stderr, "tether-link: %s: %s\n", what.c_str(), std::strerror(errno));
  std::exit(2);
}

int send_socket(unsigned ifindex, const std::string& ifname) {
  const int fd = socket(AF_INET, SOCK_DGRAM, 0);
  if (fd < 0) fail("socket");
  ip_mreqn m{};
  m.imr_ifindex = static_cast<int>(ifindex);
  const unsigned char ttl = 1, loop = 0;  // one hop, and never back into this namespace
  if (setsockopt(fd, IPPROTO_IP, IP_MULTICAST_IF, &m, sizeof m) != 0) fail("IP_MULTICAST_IF " + ifname);
  if (setsockopt(fd, IPPROTO_IP, IP_MULTICAST_TTL, &ttl, sizeof ttl) != 0) fail("IP_MULTICAST_TTL");
  if (setsockopt(fd, IPPROTO_IP, IP_MULTICAST_LOOP, &loop, sizeof loop) != 0) fail("IP_MULTICAST_LOOP");
  if (setsockopt(fd, SOL_SOCKET, SO_BINDTODEVICE, ifname.c_str(), static_cast<socklen_t>(ifname.size())) != 0)
    fail("SO_BINDTODEVICE " + ifname);
  const int buf = 4 << 20;
  setsockopt(fd, SOL_SOCKET, SO_SNDBUF, &buf, sizeof buf);
  return fd;
}

struct Pending {
  int64_t at_us;
  uint64_t order;  // ties in arrival order
  int to;          // 0: to_operator, 1: to_robot
  std::vector<uint8_t> bytes;
  bool operator>(const Pending& o) const { return at_us != o.at_us ? at_us > o.at_us : order > o.order; }
};

nlohmann::json counts_json(const LinkDirection& d) {
  const LinkCounts& c = d.counts();
  return {{"in", c.in},
          {"out", c.out},
          {"lost", c.lost},
          {"partitioned", c.partitioned},
          {"overflow", c.overflow},
          {"duplicated", c.duplicated},
          {"reordered", c.reordered},
          {"bytes_out", c.bytes_out},
          {"impairment", describe(d.impairment())}};
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app(
      "Forwards LCM multicast between the operator's and the robot's interfaces of the two-host rig, through a delay, "
      "jitter, loss, reorder, duplication, bandwidth and partition model per direction.",
      "tether-link");
  std::string operator_if, robot_if, group = "239.255.76.67", control, json_path, initial;
  int port = 0;
  uint64_t seed = 1;
  auto* op_opt = app.add_option("--operator-if", operator_if, "the interface towards the operator's host (in this namespace)");
  auto* robot_opt = app.add_option("--robot-if", robot_if, "the interface towards the robot's host");
  app.add_option("--group", group, "the LCM multicast group")->capture_default_str();
  auto* port_opt = app.add_option("--port", port, "the LCM port")->check(CLI::Range(1, 65535));
  app.add_option("--impair", initial, "both directions from the start, e.g. \"delay_ms=5 jitter_ms=2\"");
  app.add_option("--control", control, "a unix datagram socket path for impairment commands while running");
  app.add_option("--json", json_path, "write the counts here on exit");
  app.add_option("--seed", seed, "the impairment's random generator")->capture_default_str();
  std::string send;
  app.add_option("--send", send, "client: send this one command to --control and print the answer (no relay)");
  CLI11_PARSE(app, argc, argv);
  if (!send.empty()) {  // the same client tether-fault's link step uses
    std::string answer;
    const std::string err = send_link_command(control, send, &answer);
    std::printf("%s\n", err.empty() ? answer.c_str() : err.c_str());
    return err.empty() ? 0 : 1;
  }
  if (!*op_opt || !*robot_opt || !*port_opt) {
    std::fprintf(stderr, "tether-link: --operator-if, --robot-if and --port are required (or --send)\n");
    return 2;
  }

  LinkDirection dirs[2] = {LinkDirection(seed * 2 + 1), LinkDirection(seed * 2 + 2)};  // [0] to_operator, [1] to_robot
  const char* dir_name[2] = {"to_operator", "to_robot"};
  try {
    const Impairment m = parse_impairment(initial, Impairment{});
    dirs[0].set(m);
    dirs[1].set(m);
  } catch (const std::invalid_argument& e) {
    std::fprintf(stderr, "tether-link: --impair: %s\n", e.what());
    return 2;
  }
  const unsigned if_op = if_nametoindex(operator_if.c_str()), if_robot = if_nametoindex(robot_if.c_str());
  if (!if_op) fail("no interface " + operator_if);
  if (!if_robot) fail("no interface " + robot_if);

  const int rx = socket(AF_INET, SOCK_DGRAM, 0);
  if (rx < 0) fail("socket");
  const int one = 1, rcvbuf = 8 << 20;
  setsockopt(rx, SOL_SOCKET, SO_REUSEADDR, &one, sizeof one);
  setsockopt(rx, SOL_SOCKET, SO_RCVBUF, &rcvbuf, sizeof rcvbuf);
  if (setsockopt(rx, IPPROTO_IP, IP_PKTINFO, &one, sizeof one) != 0) fail("IP_PKTINFO");
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_port = htons(static_cast<uint16_t>(port));
  addr.sin_addr.s_addr = htonl(INADDR_ANY);
  if (bind(rx, reinterpret_cast<sockaddr*>(&addr), sizeof addr) != 0) fail("bind port " + std::to_string(port));
  for (unsigned ifindex : {if_op, if_robot}) {
    ip_mreqn m{};
    if (inet_pton(AF_INET, group.c_str(), &m.imr_multiaddr) != 1) fail("bad group " + group);
    m.imr_ifindex = static_cast<int>(ifindex);
    if (setsockopt(rx, IPPROTO_IP, IP_ADD_MEMBERSHIP, &m, sizeof m) != 0) fail("IP_ADD_MEMBERSHIP");
  }
  const int tx[2] = {send_socket(if_op, operator_if), send_socket(if_robot, robot_if)};
  sockaddr_in dest = addr;
  inet_pton(AF_INET, group.c_str(), &dest.sin_addr);

  int ctl = -1;
  if (!control.empty()) {
    ctl = socket(AF_UNIX, SOCK_DGRAM, 0);
    sockaddr_un u{};
    u.sun_family = AF_UNIX;
    if (control.size() >= sizeof u.sun_path) fail("control path too long");
    std::strcpy(u.sun_path, control.c_str());
    unlink(control.c_str());
    if (bind(ctl, reinterpret_cast<sockaddr*>(&u), sizeof u) != 0) fail("bind " + control);
  }
  signal(SIGTERM, on_signal);
  signal(SIGINT, on_signal);
  prctl(PR_SET_TIMERSLACK, 1000UL);  // wake within ~1 us of a departure, not the default 50 us
  std::fprintf(stderr, "tether-link: %s <-> %s, %s:%d, both ways: %s\n", operator_if.c_str(), robot_if.c_str(), group.c_str(),
               port, describe(dirs[0].impairment()).c_str());

  std::priority_queue<Pending, std::vector<Pending>, std::greater<>> queue;
  uint64_t order = 0;
  std::vector<uint8_t> buf(70000);
  while (!g_stop) {
    const int64_t t = now_us();
    while (!queue.empty() && queue.top().at_us <= t) {
      const Pending& p = queue.top();
      sendto(tx[p.to], p.bytes.data(), p.bytes.size(), 0, reinterpret_cast<const sockaddr*>(&dest), sizeof dest);
      queue.pop();
    }
    int64_t wait_us = 100'000;
    if (!queue.empty()) wait_us = std::max<int64_t>(0, queue.top().at_us - t);
    pollfd fds[2] = {{rx, POLLIN, 0}, {ctl, POLLIN, 0}};
    // ppoll, not poll: its timeout is in nanoseconds, so a departure 0.3 ms away is a 0.3 ms sleep.
    // poll's milliseconds rounded it to 0, and with thousands of datagrams a second in flight the
    // relay spun (47 % of a core in a session, enough to stall the follower on two cores).
    const timespec ts{static_cast<time_t>(wait_us / 1'000'000), static_cast<long>(wait_us % 1'000'000) * 1000};
    const int n = ppoll(fds, ctl >= 0 ? 2 : 1, &ts, nullptr);
    if (n < 0 && errno != EINTR) fail("poll");
    if (n <= 0) continue;
    if (fds[0].revents & POLLIN) {
      for (;;) {
        char cmsg_buf[CMSG_SPACE(sizeof(in_pktinfo))];
        iovec iov{buf.data(), buf.size()};
        msghdr msg{};
        msg.msg_iov = &iov;
        msg.msg_iovlen = 1;
        msg.msg_control = cmsg_buf;
        msg.msg_controllen = sizeof cmsg_buf;
        const ssize_t got = recvmsg(rx, &msg, MSG_DONTWAIT);
        if (got < 0) break;
        unsigned in_if = 0;
        for (cmsghdr* c = CMSG_FIRSTHDR(&msg); c; c = CMSG_NXTHDR(&msg, c))
          if (c->cmsg_level == IPPROTO_IP && c->cmsg_type == IP_PKTINFO)
            in_if = static_cast<unsigned>(reinterpret_cast<in_pktinfo*>(CMSG_DATA(c))->ipi_ifindex);
        const int to = in_if == if_op ? 1 : in_if == if_robot ? 0 : -1;
        if (to < 0) continue;
        const int64_t arrived = now_us();
        for (int64_t at : dirs[to].schedule(arrived, static_cast<size_t>(got)))
          queue.push(Pending{at, order++, to, std::vector<uint8_t>(buf.begin(), buf.begin() + got)});
      }
    }
    if (ctl >= 0 && (fds[1].revents & POLLIN)) {
      char line[512];
      sockaddr_un from{};
      socklen_t from_len = sizeof from;
      const ssize_t got = recvfrom(ctl, line, sizeof line - 1, 0, reinterpret_cast<sockaddr*>(&from), &from_len);
      if (got <= 0) continue;
      line[got] = 0;
      std::string cmd(line), answer;
      while (!cmd.empty() && (cmd.back() == '\n' || cmd.back() == ' ')) cmd.pop_back();
      const size_t sp = cmd.find(' ');
      const std::string which = cmd.substr(0, sp), spec = sp == std::string::npos ? "" : cmd.substr(sp + 1);
      try {
        if (which != "both" && which != "to_robot" && which != "to_operator")
          throw std::invalid_argument("'" + which + "': the first word is both, to_robot or to_operator");
        for (int d = 0; d < 2; ++d) {
          if (which != "both" && which != dir_name[d]) continue;
          dirs[d].set(parse_impairment(spec, dirs[d].impairment()));
          std::fprintf(stderr, "tether-link: %s: %s\n", dir_name[d], describe(dirs[d].impairment()).c_str());
        }
        answer = "ok " + describe(dirs[which == "to_operator" ? 0 : 1].impairment());
      } catch (const std::invalid_argument& e) {
        answer = std::string("error ") + e.what();
        std::fprintf(stderr, "tether-link: control: %s\n", answer.c_str());
      }
      if (from_len > sizeof(sa_family_t))
        sendto(ctl, answer.data(), answer.size(), 0, reinterpret_cast<sockaddr*>(&from), from_len);
    }
  }
  nlohmann::json out = {{"to_operator", counts_json(dirs[0])}, {"to_robot", counts_json(dirs[1])}};
  std::fprintf(stderr, "tether-link: %s\n", out.dump().c_str());
  if (!json_path.empty()) std::ofstream(json_path) << out.dump(2) << "\n";
  if (!control.empty()) unlink(control.c_str());
  return 0;
}

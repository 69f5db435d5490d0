#include "tools/two_host/link_control.hpp"

#include <poll.h>
#include <sys/socket.h>
#include <sys/un.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>

namespace tether {

std::string send_link_command(const std::string& socket_path, const std::string& command, std::string* answer) {
  sockaddr_un to{}, me{};
  if (socket_path.empty()) return std::string("no link control socket (") + kLinkControlEnv + " is not set)";
  if (socket_path.size() + 16 >= sizeof to.sun_path) return "the link control socket path is too long";
  const int fd = socket(AF_UNIX, SOCK_DGRAM, 0);
  if (fd < 0) return std::string("socket: ") + std::strerror(errno);
  // The answer comes back to this address: a name beside the link's, unique to this process.
  me.sun_family = to.sun_family = AF_UNIX;
  std::strcpy(to.sun_path, socket_path.c_str());
  const std::string mine = socket_path + "." + std::to_string(getpid());
  std::strcpy(me.sun_path, mine.c_str());
  unlink(mine.c_str());
  std::string err;
  if (bind(fd, reinterpret_cast<sockaddr*>(&me), sizeof me) != 0) {
    err = "bind " + mine + ": " + std::strerror(errno);
  } else if (sendto(fd, command.data(), command.size(), 0, reinterpret_cast<sockaddr*>(&to), sizeof to) < 0) {
    err = "send to " + socket_path + ": " + std::strerror(errno);
  } else {
    pollfd p{fd, POLLIN, 0};
    char buf[512];
    if (poll(&p, 1, 1000) != 1) {
      err = "no answer from the link in 1 s";
    } else {
      const ssize_t n = recv(fd, buf, sizeof buf - 1, 0);
      const std::string got = n > 0 ? std::string(buf, static_cast<size_t>(n)) : "";
      if (answer) *answer = got;
      if (got.rfind("ok", 0) != 0) err = got.empty() ? "an empty answer from the link" : got;
    }
  }
  close(fd);
  unlink(mine.c_str());
  return err;
}

}  // namespace tether

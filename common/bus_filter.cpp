#include "common/bus_filter.hpp"

#include <arpa/inet.h>
#include <dirent.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <sys/stat.h>

#include <cstdlib>
#include <cstring>
#include <stdexcept>

namespace tether {

namespace {

constexpr uint32_t kLcmShort = 0x4c433032;     // "LC02": magic, seq, channel NUL, payload
constexpr uint32_t kLcmFragment = 0x4c433033;  // "LC03": magic, seq, sizes, fragment numbers, ...
constexpr uint32_t kUdpHeader = 8;
constexpr uint32_t kChannelAt = kUdpHeader + 8;  // after the LC02 magic and seq
constexpr uint32_t kAccept = 0xffffffffu;        // keep the whole packet

int port_of(const std::string& url) {
  if (url.rfind("udpm://", 0) != 0) return -1;
  const auto end = url.find('?');
  const std::string hostport = url.substr(7, end == std::string::npos ? std::string::npos : end - 7);
  const auto colon = hostport.rfind(':');
  if (colon == std::string::npos) return 7667;  // LCM's default port
  char* tail = nullptr;
  const long port = std::strtol(hostport.c_str() + colon + 1, &tail, 10);
  return (*tail == '\0' && port > 0 && port < 65536) ? static_cast<int>(port) : -1;
}

// This process's UDP sockets bound to port (LCM's receive socket; its send socket has its own).
std::vector<std::pair<int, ino_t>> sockets_on_port(int port) {
  std::vector<std::pair<int, ino_t>> fds;
  DIR* dir = opendir("/proc/self/fd");
  if (!dir) return fds;
  while (dirent* e = readdir(dir)) {
    char* tail = nullptr;
    const long fd = std::strtol(e->d_name, &tail, 10);
    if (*tail != '\0' || fd < 0 || fd == dirfd(dir)) continue;
    struct stat st {};
    if (fstat(static_cast<int>(fd), &st) != 0 || !S_ISSOCK(st.st_mode)) continue;
    int type = 0;
    socklen_t len = sizeof type;
    if (getsockopt(static_cast<int>(fd), SOL_SOCKET, SO_TYPE, &type, &len) != 0 || type != SOCK_DGRAM) continue;
    sockaddr_in addr{};
    len = sizeof addr;
    if (getsockname(static_cast<int>(fd), reinterpret_cast<sockaddr*>(&addr), &len) != 0 || addr.sin_family != AF_INET) continue;
    if (ntohs(addr.sin_port) == port) fds.emplace_back(static_cast<int>(fd), st.st_ino);
  }
  closedir(dir);
  return fds;
}

}  // namespace

bool is_channel_pattern(const std::string& name) {
  return name.find_first_of(".*+?[](){}|^$\\") != std::string::npos;
}

std::vector<sock_filter> lcm_channel_filter(const std::vector<std::string>& channels, bool accept_fragments) {
  std::vector<sock_filter> p;
  p.push_back(BPF_STMT(BPF_LD | BPF_W | BPF_ABS, kUdpHeader));           // A = magic
  p.push_back(BPF_JUMP(BPF_JMP | BPF_JEQ | BPF_K, kLcmFragment, 0, 1));  // fragment: accept (or drop)
  p.push_back(BPF_STMT(BPF_RET | BPF_K, accept_fragments ? kAccept : 0));
  p.push_back(BPF_JUMP(BPF_JMP | BPF_JEQ | BPF_K, kLcmShort, 1, 0));  // not LCM: drop
  p.push_back(BPF_STMT(BPF_RET | BPF_K, 0));
  for (const auto& ch : channels) {
    if (ch.size() > 120) throw std::invalid_argument("channel name too long for the bus filter: " + ch);
    // One block per channel: compare each byte and the NUL; a mismatch jumps to the next block.
    const size_t n = ch.size() + 1;
    for (size_t j = 0; j < n; ++j) {
      const auto byte = static_cast<uint8_t>(j < ch.size() ? ch[j] : '\0');
      const auto to_next_block = static_cast<uint8_t>(2 * (n - 1 - j) + 1);
      p.push_back(BPF_STMT(BPF_LD | BPF_B | BPF_ABS, static_cast<uint32_t>(kChannelAt + j)));
      p.push_back(BPF_JUMP(BPF_JMP | BPF_JEQ | BPF_K, byte, 0, to_next_block));
    }
    p.push_back(BPF_STMT(BPF_RET | BPF_K, kAccept));
  }
  p.push_back(BPF_STMT(BPF_RET | BPF_K, 0));
  if (p.size() > BPF_MAXINSNS) throw std::invalid_argument("too many channels for one bus filter");
  return p;
}

std::set<ino_t> bus_sockets(const std::string& lcm_url) {
  std::set<ino_t> out;
  const int port = port_of(lcm_url);
  if (port > 0)
    for (const auto& [fd, ino] : sockets_on_port(port)) out.insert(ino);
  return out;
}

std::string with_recv_buf_size(const std::string& lcm_url, int64_t bytes) {
  if (bytes <= 0 || lcm_url.rfind("udpm://", 0) != 0 || lcm_url.find("recv_buf_size") != std::string::npos) return lcm_url;
  return lcm_url + (lcm_url.find('?') == std::string::npos ? "?" : "&") + "recv_buf_size=" + std::to_string(bytes);
}

namespace {
// The program for channels, or none (*refused says why) when it must read everything.
bool filter_program(const std::optional<std::vector<std::string>>& channels, std::vector<sock_filter>& program,
                    std::string& refused, bool accept_fragments = true) {
  bool filter = channels.has_value();
  if (filter)
    for (const auto& c : *channels) filter = filter && !is_channel_pattern(c);
  if (filter) {
    try {
      program = lcm_channel_filter(*channels, accept_fragments);
    } catch (const std::invalid_argument& e) {  // a name the program cannot hold: read everything
      filter = false;
      refused = std::string(" (") + e.what() + ")";
    }
  }
  return filter;
}

bool set_filter(int fd, bool filter, const std::vector<sock_filter>& program) {
  sock_fprog prog{static_cast<unsigned short>(program.size()), const_cast<sock_filter*>(program.data())};
  const int unused = 0;  // SO_DETACH_FILTER takes no value, but the kernel wants an int's length
  const int rc = filter ? setsockopt(fd, SOL_SOCKET, SO_ATTACH_FILTER, &prog, sizeof prog)
                        : setsockopt(fd, SOL_SOCKET, SO_DETACH_FILTER, &unused, sizeof unused);
  return rc == 0 || (!filter && errno == ENOENT);  // ENOENT: there was no filter to detach
}

std::string filter_line(bool filter, const std::optional<std::vector<std::string>>& channels, int port, int changed,
                        const std::string& refused) {
  return filter ? "kernel channel filter: " + std::to_string(channels->size()) + " channels on port " + std::to_string(port) +
                      " (" + std::to_string(changed) + " socket" + (changed == 1 ? "" : "s") + ")"
                : "no kernel channel filter (this process may read any channel)" + refused;
}
}  // namespace

int apply_bus_filter(const std::string& lcm_url, const std::optional<std::vector<std::string>>& channels, std::string* why,
                     const std::set<ino_t>& others) {
  const int port = port_of(lcm_url);
  if (port < 0) {
    if (why) *why = "no kernel channel filter (" + lcm_url + " is not udpm://)";
    return 0;
  }
  std::vector<sock_filter> program;
  std::string refused;
  const bool filter = filter_program(channels, program, refused);
  int changed = 0;
  for (const auto& [fd, ino] : sockets_on_port(port)) {
    if (others.count(ino)) continue;
    changed += set_filter(fd, filter, program);
  }
  if (why) *why = filter_line(filter, channels, port, changed, refused);
  return changed;
}

int attach_channel_filter(int fd, const std::optional<std::vector<std::string>>& channels, std::string* why,
                          const std::string& lcm_url, bool accept_fragments) {
  if (fd < 0) {
    if (why) *why = "no kernel channel filter (no receive socket yet)";
    return 0;
  }
  std::vector<sock_filter> program;
  std::string refused;
  const bool filter = filter_program(channels, program, refused, accept_fragments);
  const int changed = set_filter(fd, filter, program) ? 1 : 0;
  if (why) *why = filter_line(filter, channels, port_of(lcm_url), changed, refused);
  return changed;
}

}  // namespace tether

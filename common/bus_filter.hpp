#pragma once
// The kernel drops what a process does not subscribe to (docs/design.md §3). LCM's UDP multicast
// puts every channel in one group, so every process's socket receives every message on the bus,
// and its receive thread wakes, copies and parses each one only to drop most. A classic BPF
// socket filter on LCM's receive socket accepts only LCM packets for the channels the process
// subscribes to (and every fragment of a large message, whose later fragments carry no channel
// name), so the kernel drops the rest before any process work. What it buys: a flood on one
// channel costs only that channel's subscribers (the 20k msg/s bad-MAC drill live), and every
// service stops waking for traffic it never reads.
#include <linux/filter.h>
#include <sys/types.h>

#include <cstdint>
#include <set>

#include <optional>
#include <string>
#include <vector>

namespace tether {

// The filter program: accepts LC03 (fragment) packets and LC02 packets whose NUL-terminated
// channel is one of channels (exact names); drops everything else. Offsets are from the UDP
// header, as a UDP socket's filter sees the packet. Throws std::invalid_argument for a channel
// too long for the program's jumps (over 120 bytes) or more than 4096 instructions.
// Without accept_fragments, LC03 packets are dropped too (a socket that takes only one-datagram
// messages: UdpmBus's latest-value socket).
std::vector<sock_filter> lcm_channel_filter(const std::vector<std::string>& channels, bool accept_fragments = true);

// True when a subscription name is an LCM regular expression rather than one channel.
bool is_channel_pattern(const std::string& name);

// Attaches lcm_channel_filter(channels) to this process's LCM receive sockets for the udpm URL's
// port (found among the process's open sockets: UDP, bound to that port), or detaches any filter
// when channels is nullopt, names a pattern, or cannot be held by the program (then *why says
// so). Returns the number of sockets changed; *why gets a line for the log. Never throws for a
// channel list, and it is not an error when there is nothing to filter (memq://, no socket yet).
// Sockets in `others` (inode numbers, from bus_sockets() before this process opened LCM) are
// left alone: a socket inherited from a parent is the parent's too, and so would be its filter.
int apply_bus_filter(const std::string& lcm_url, const std::optional<std::vector<std::string>>& channels,
                     std::string* why = nullptr, const std::set<ino_t>& others = {});
// The same on one socket the caller owns (common/transport/udpm_bus.hpp); lcm_url only names the
// port in *why.
int attach_channel_filter(int fd, const std::optional<std::vector<std::string>>& channels, std::string* why,
                          const std::string& lcm_url, bool accept_fragments = true);
// The inode numbers of the process's UDP sockets on the URL's port now.
std::set<ino_t> bus_sockets(const std::string& lcm_url);

// How much the kernel holds for the same socket: the URL with LCM's recv_buf_size=bytes added,
// when it is udpm:// and names none already (the caller's choice wins). The kernel caps it at
// net.core.rmem_max.
std::string with_recv_buf_size(const std::string& lcm_url, int64_t bytes);

}  // namespace tether

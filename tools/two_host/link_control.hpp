#pragma once
// A client of tether-link's control socket (tools/two_host/README.md): one command, one answer.
#include <string>

namespace tether {

// The environment variable that names the link's control socket (deploy/two-host/rig.sh sets it
// for what runs on the rig; tether-fault's link action reads it).
inline constexpr const char* kLinkControlEnv = "TETHER_LINK_CONTROL";

// Sends "<both|to_robot|to_operator> <spec>" and waits up to 1 s for the answer. Returns "" on
// "ok ...", else the reason (no socket, no answer, or the link's "error ...").
std::string send_link_command(const std::string& socket_path, const std::string& command, std::string* answer = nullptr);

}  // namespace tether

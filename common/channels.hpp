#pragma once
// The one channel table (docs/design.md §4). The logger, the audit, health checks and the lcm-spy
// launcher all read it; a channel that is not here is not part of Tether.
#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include "common/clock.hpp"

namespace tether {

struct ChannelSpec {
  std::string_view name;     // exact channel name, or a prefix when is_prefix
  std::string_view type;     // LCM type, "tether.device_sample_t"
  int64_t (*fingerprint)();  // the generated type's getHash()
  double nominal_rate_hz;    // 0 for event channels (published on change only)
  double max_age_s;          // a consumer treats older data as stale; 0 = no bound (events)
  bool logged;               // recorded by the episode logger
  bool is_prefix;            // TETHER_CAMERA_<name>
  std::string_view description;
  size_t max_bytes = 64 * 1024;  // [bytes] a payload larger than this is refused before decoding
  // Carried in a tether.sealed_t envelope (common/seal.hpp): a MAC with the bus key, checked
  // before decoding. Every channel that can cause or permit motion, or feeds the supervisor or
  // the authority, is sealed; camera frames are not (nothing in the motion path reads them).
  bool sealed = true;
  // The seal's send stamp is not held to the receiver's clock (common/seal.hpp): the clock
  // channels, which must cross hosts before any offset is known, carry their own freshness
  // (the exchange's t1 nonce; the estimate's remote stamp). Their MAC and replay window still apply.
  bool freshness_in_message = false;
};

// Subscription queues are bounded by bytes as well as by count: at most this much payload may
// wait in one queue (LCM bounds its queues by count only).
inline constexpr size_t kMaxQueueBytes = 64u << 20;  // 64 MiB

// How long a TETHER_LEASE announcement stays valid (its max age in the table): 3.5 periods.
Micros lease_max_age_us();

// The largest payload a channel may carry (its table entry, else the 64 KiB default).
size_t max_payload_bytes(std::string_view channel);
// The queue capacity for a subscription: the requested count, but no more than kMaxQueueBytes
// of the channel's largest payloads (a camera channel holds 16 frames, not 1000).
int queue_capacity_for(std::string_view channel, int requested);

const std::vector<ChannelSpec>& channel_table();

// tether-logger files a message that failed its seal under <CHANNEL> + this (recorded, never read as the channel).
inline constexpr const char* kRejectedSuffix = "/REJECTED";

// Whether messages on this channel must be sealed (a channel outside the table is not).
bool is_sealed_channel(std::string_view channel);

// Whether a sealed channel's freshness is the message's own business (ChannelSpec::freshness_in_message).
bool is_freshness_in_message(std::string_view channel);

// Exact match first, then prefix entries (TETHER_CAMERA_FRONT -> TETHER_CAMERA_). nullptr if none.
const ChannelSpec* find_channel(std::string_view channel);

// Channel names used in code: one place, so a rename is one edit.
namespace channel {
inline constexpr const char* kDevice = "TETHER_DEVICE";
inline constexpr const char* kDeviceUpstream = "TETHER_DEVICE_UPSTREAM";
inline constexpr const char* kTarget = "TETHER_TARGET";
inline constexpr const char* kCommand = "TETHER_COMMAND";
inline constexpr const char* kCommandShadow = "TETHER_COMMAND_SHADOW";
inline constexpr const char* kState = "TETHER_STATE";
inline constexpr const char* kStateUpstream = "TETHER_STATE_UPSTREAM";
inline constexpr const char* kTask = "TETHER_TASK";
inline constexpr const char* kCameraPrefix = "TETHER_CAMERA_";
inline constexpr const char* kCameraFront = "TETHER_CAMERA_FRONT";
inline constexpr const char* kCameraWrist = "TETHER_CAMERA_WRIST";
inline constexpr const char* kAuthority = "TETHER_AUTHORITY";
inline constexpr const char* kLease = "TETHER_LEASE";
inline constexpr const char* kWatchdog = "TETHER_WATCHDOG";
inline constexpr const char* kOperator = "TETHER_OPERATOR";
inline constexpr const char* kEpisode = "TETHER_EPISODE";
inline constexpr const char* kCalibration = "TETHER_CALIBRATION";
inline constexpr const char* kHeartbeat = "TETHER_HEARTBEAT";
inline constexpr const char* kProcess = "TETHER_PROCESS";
inline constexpr const char* kProcessV2 = "TETHER_PROCESS_V2";
inline constexpr const char* kFault = "TETHER_FAULT";
inline constexpr const char* kPolicyShadow = "TETHER_POLICY_SHADOW";
inline constexpr const char* kJointTarget = "TETHER_JOINT_TARGET";
inline constexpr const char* kHand = "TETHER_HAND";
inline constexpr const char* kHandTarget = "TETHER_HAND_TARGET";
inline constexpr const char* kHandState = "TETHER_HAND_STATE";
inline constexpr const char* kClockExchange = "TETHER_CLOCK_EXCHANGE";
inline constexpr const char* kClock = "TETHER_CLOCK";
inline constexpr const char* kPlanRequest = "TETHER_PLAN_REQUEST";
inline constexpr const char* kPlan = "TETHER_PLAN";
}  // namespace channel

}  // namespace tether

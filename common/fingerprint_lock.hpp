#pragma once
// The schema lock (lcmtypes/fingerprints.lock): released LCM fingerprints, one "type 0xHASH" per
// line. LCM hashes field names and types (and nested types), not type names, so an edited type
// keeps its name but changes its hash; and two differently named types can collide.
#include <cstdint>
#include <map>
#include <string>
#include <vector>

namespace tether {

struct TypeFingerprint {
  std::string type;      // "tether.pose_t"
  uint64_t fingerprint;  // getHash() as written on the wire
};

// Every type generated from lcmtypes/tether, sorted by name.
std::vector<TypeFingerprint> generated_fingerprints();

// Throws std::runtime_error("<source>:<line>: ...") on a line that is not "type 0xHEX".
std::map<std::string, uint64_t> parse_fingerprint_lock(const std::string& text, const std::string& source = "fingerprints.lock");
std::string format_fingerprint_lock(const std::vector<TypeFingerprint>& types);
std::string hex_fingerprint(uint64_t fp);

// One line per violation; empty when the generated types match the lock:
//  - a locked type whose fingerprint changed (released types are never edited: add <name>_v2_t),
//  - a generated type missing from the lock (an unannounced type),
//  - a locked type no longer generated (old definitions stay so old logs decode),
//  - two generated types sharing one fingerprint.
std::vector<std::string> check_fingerprint_lock(const std::vector<TypeFingerprint>& generated,
                                                const std::map<std::string, uint64_t>& lock);

}  // namespace tether

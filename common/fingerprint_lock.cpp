#include "common/fingerprint_lock.hpp"

#include <algorithm>
#include <cstdio>
#include <sstream>
#include <stdexcept>

#include <tether/all_types.hpp>

namespace tether {

std::vector<TypeFingerprint> generated_fingerprints() {
  std::vector<TypeFingerprint> out;
#define TETHER_ADD_TYPE(t) out.push_back({"tether." #t, static_cast<uint64_t>(t::getHash())});
  TETHER_FOR_EACH_LCM_TYPE(TETHER_ADD_TYPE)
#undef TETHER_ADD_TYPE
  std::sort(out.begin(), out.end(), [](auto& a, auto& b) { return a.type < b.type; });
  return out;
}

std::string hex_fingerprint(uint64_t fp) {
  char buf[24];
  std::snprintf(buf, sizeof buf, "0x%016llx", static_cast<unsigned long long>(fp));
  return buf;
}

std::map<std::string, uint64_t> parse_fingerprint_lock(const std::string& text, const std::string& source) {
  std::map<std::string, uint64_t> lock;
  std::istringstream in(text);
  std::string line;
  int n = 0;
  while (std::getline(in, line)) {
    ++n;
    const auto first = line.find_first_not_of(" \t\r");
    if (first == std::string::npos || line[first] == '#') continue;
    std::istringstream fields(line);
    std::string type, hex, extra;
    fields >> type >> hex >> extra;
    const auto bad = [&](const std::string& why) { throw std::runtime_error(source + ":" + std::to_string(n) + ": " + why); };
    if (hex.size() != 18 || hex.rfind("0x", 0) != 0 || !extra.empty())
      bad("expected '<package.type> 0x<16 hex digits>', got '" + line + "'");
    size_t used = 0;
    uint64_t fp = 0;
    try {
      fp = std::stoull(hex.substr(2), &used, 16);
    } catch (const std::exception&) {
      used = 0;
    }
    if (used != 16) bad("'" + hex + "' is not a hexadecimal fingerprint");
    if (!lock.emplace(type, fp).second) bad("type '" + type + "' is listed twice");
  }
  return lock;
}

std::string format_fingerprint_lock(const std::vector<TypeFingerprint>& types) {
  std::string s =
      "# Released LCM fingerprints of Tether's wire types (tether-fingerprints --write).\n"
      "# A released type is never edited: a change is a new type <name>_v2_t on a new channel.\n";
  for (const auto& t : types) s += t.type + " " + hex_fingerprint(t.fingerprint) + "\n";
  return s;
}

std::vector<std::string> check_fingerprint_lock(const std::vector<TypeFingerprint>& generated,
                                                const std::map<std::string, uint64_t>& lock) {
  std::vector<std::string> errors;
  std::map<uint64_t, std::string> by_fp;
  std::map<std::string, uint64_t> gen;
  for (const auto& t : generated) {
    gen[t.type] = t.fingerprint;
    auto [it, fresh] = by_fp.emplace(t.fingerprint, t.type);
    if (!fresh)
      errors.push_back(it->second + " and " + t.type + " share fingerprint " + hex_fingerprint(t.fingerprint) +
                       ": a log cannot tell them apart (add or rename a field)");
    auto locked = lock.find(t.type);
    if (locked == lock.end())
      errors.push_back(t.type + " is not in the lock: announce a new type with tether-fingerprints --write");
    else if (locked->second != t.fingerprint)
      errors.push_back(t.type + " changed (" + hex_fingerprint(locked->second) + " -> " + hex_fingerprint(t.fingerprint) +
                       "): a released type is never edited; restore it and add a new type " +
                       t.type.substr(0, t.type.size() - 2) + "_v2_t");
  }
  for (const auto& [type, fp] : lock)
    if (!gen.count(type)) errors.push_back(type + " is locked but no longer generated: keep its definition so old logs decode");
  return errors;
}

}  // namespace tether

// tether-keys: makes and rotates the bus key file (common/seal.hpp). The file is a keyring:
// receivers accept every key in it, senders seal with the newest. It is written mode 0600,
// atomically; every running service re-reads it within a second.
#include <sodium.h>
#include <sys/stat.h>

#include <filesystem>
#include <iostream>

#include "common/cli.hpp"
#include "common/seal.hpp"

namespace {

using tether::BusKey;

// A short, non-secret name for a key: the first 8 hex digits of its BLAKE2b hash.
std::string key_fingerprint(const BusKey& k) {
  unsigned char h[16];
  crypto_generichash(h, sizeof h, k.bytes.data(), k.bytes.size(), nullptr, 0);
  char out[9];
  std::snprintf(out, sizeof out, "%02x%02x%02x%02x", h[0], h[1], h[2], h[3]);
  return out;
}

void make_parent(const std::string& path) {
  const auto parent = std::filesystem::path(path).parent_path();
  if (parent.empty() || std::filesystem::exists(parent)) return;
  std::filesystem::create_directories(parent);
  ::chmod(parent.c_str(), 0700);
}

int generate(const std::string& path, bool force, bool quiet_if_present) {
  if (std::filesystem::exists(path)) {
    if (quiet_if_present) {
      tether::Keyring::load(path);  // present: still refuse a readable or malformed one
      return 0;
    }
    if (!force) throw std::runtime_error(path + " exists (rotate it, or --force to replace every key)");
  }
  make_parent(path);
  const BusKey k = tether::random_bus_key(1);
  tether::write_keyring(path, {k});
  std::cout << "wrote key id 1 (" << key_fingerprint(k) << ") to " << path << " (mode 0600)\n";
  return 0;
}

int rotate(const std::string& path) {
  auto ring = tether::Keyring::load(path);
  std::vector<BusKey> keys = ring->keys();
  int32_t next = 0;
  for (const auto& k : keys) next = std::max(next, k.id);
  const BusKey k = tether::random_bus_key(next + 1);
  keys.push_back(k);
  tether::write_keyring(path, keys);
  std::cout << "added key id " << k.id << " (" << key_fingerprint(k) << "); services seal with it within a second."
            << " Retire the old one when every service has it: tether-keys retire " << path << " " << keys.front().id << "\n";
  return 0;
}

int retire(const std::string& path, int32_t id) {
  auto ring = tether::Keyring::load(path);
  if (ring->current().id == id)
    throw std::runtime_error("key id " + std::to_string(id) + " is the one senders use; rotate first");
  std::vector<BusKey> keys;
  for (const auto& k : ring->keys())
    if (k.id != id) keys.push_back(k);
  if (keys.size() == ring->keys().size()) throw std::runtime_error(path + " has no key id " + std::to_string(id));
  tether::write_keyring(path, keys);
  std::cout << "retired key id " << id << "; messages sealed with it are now refused (unknown_sender)\n";
  return 0;
}

int show(const std::string& path) {
  auto ring = tether::Keyring::load(path);
  for (const auto& k : ring->keys())
    std::cout << "key id " << k.id << "  " << key_fingerprint(k) << (k.id == ring->current().id ? "  (sealing)" : "") << "\n";
  return 0;
}

int lockstep(const std::string& path) {
  make_parent(path);
  tether::write_keyring(path, tether::Keyring::lockstep()->keys());
  std::cout << "wrote the fixed lockstep key (id 1) to " << path
            << ": for replaying lockstep-recorded logs into processes; never for a real bus\n";
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app("Makes, shows and rotates the bus key file that seals Tether's motion channels.", "tether-keys");
  app.require_subcommand(1);
  std::string path;
  bool force = false, if_missing = false;
  int32_t id = 0;
  auto* gen = app.add_subcommand("generate", "write a new key file with one random key (mode 0600)");
  gen->add_option("path", path, "key file")->required();
  gen->add_flag("--force", force, "replace an existing file (every running service then refuses the old key)");
  gen->add_flag("--if-missing", if_missing, "do nothing when the file exists (it is still checked)");
  auto* rot = app.add_subcommand("rotate", "add a new key; senders switch to it, receivers keep accepting the old");
  rot->add_option("path", path, "key file")->required();
  auto* ret = app.add_subcommand("retire", "remove an old key id");
  ret->add_option("path", path, "key file")->required();
  ret->add_option("id", id, "key id to remove")->required();
  auto* sh = app.add_subcommand("show", "list key ids and short fingerprints (never the keys)");
  sh->add_option("path", path, "key file")->required();
  auto* chk = app.add_subcommand("check", "load the file as a service would (mode, format); exit 2 if refused");
  chk->add_option("path", path, "key file")->required();
  auto* ls = app.add_subcommand("lockstep", "write lockstep's fixed test key (to replay lockstep logs into processes)");
  ls->add_option("path", path, "key file")->required();
  app.add_flag_callback("--version", [] {
    std::cout << "tether-keys " << tether::software_version() << "\n";
    std::exit(0);
  });
  return tether::run_main(app, argc, argv, [&] {
    if (*gen) return generate(path, force, if_missing);
    if (*rot) return rotate(path);
    if (*ret) return retire(path, id);
    if (*sh) return show(path);
    if (*chk) {
      tether::Keyring::load(path);
      std::cout << path << ": ok\n";
      return 0;
    }
    return lockstep(path);
  });
}

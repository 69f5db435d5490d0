#include "tools/replay/replay_compare.hpp"

#include <lcm/lcm-cpp.hpp>

#include <openssl/evp.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <memory>
#include <regex>
#include <sstream>
#include <stdexcept>

#include "common/channels.hpp"
#include "common/decode.hpp"
#include "common/frames.hpp"

namespace tether {

LogDigest digest_log(const std::string& path, const std::string& skip) {
  lcm::LogFile log(path, "r");
  if (!log.good()) throw std::runtime_error(path + ": cannot read the log");
  const std::regex skipped(skip.empty() ? std::string("$^") : skip);
  std::unique_ptr<EVP_MD_CTX, decltype(&EVP_MD_CTX_free)> ctx(EVP_MD_CTX_new(), &EVP_MD_CTX_free);
  if (!ctx || EVP_DigestInit_ex(ctx.get(), EVP_sha256(), nullptr) != 1) throw std::runtime_error("SHA-256: cannot start");
  LogDigest d;
  while (const lcm::LogEvent* e = log.readNextEvent()) {
    if (std::regex_match(e->channel, skipped)) {
      ++d.skipped;
      continue;
    }
    // channel, NUL, 4-byte big-endian length, payload: no two event streams hash alike.
    const uint32_t n = static_cast<uint32_t>(e->datalen);
    const unsigned char len[4] = {static_cast<unsigned char>(n >> 24), static_cast<unsigned char>(n >> 16),
                                  static_cast<unsigned char>(n >> 8), static_cast<unsigned char>(n)};
    EVP_DigestUpdate(ctx.get(), e->channel.c_str(), e->channel.size() + 1);
    EVP_DigestUpdate(ctx.get(), len, sizeof len);
    EVP_DigestUpdate(ctx.get(), e->data, n);
    ++d.events;
  }
  unsigned char md[EVP_MAX_MD_SIZE];
  unsigned int md_len = 0;
  EVP_DigestFinal_ex(ctx.get(), md, &md_len);
  static const char* kHex = "0123456789abcdef";
  for (unsigned i = 0; i < md_len; ++i) d.sha256 += {kHex[md[i] >> 4], kHex[md[i] & 15]};
  return d;
}

void ReplayOutputs::add(const std::string& channel, const void* data, size_t size) {
  if (channel == channel::kTarget) {
    target_t t;
    if (!decode_and_validate(data, size, t)) targets[t.trace.device_seq] = t;
  } else if (channel == channel::kCommand) {
    joint_command_t c;
    if (!decode_and_validate(data, size, c)) commands[c.trace.device_seq] = c;
  }
}

ReplayOutputs ReplayOutputs::from_log(const std::string& path) {
  lcm::LogFile log(path, "r");
  if (!log.good()) throw std::runtime_error(path + ": cannot read the LCM log");
  ReplayOutputs o;
  while (const lcm::LogEvent* e = log.readNextEvent()) o.add(e->channel, e->data, static_cast<size_t>(e->datalen));
  return o;
}

bool ReplayComparison::pass() const {
  return std::all_of(fields.begin(), fields.end(), [](const ReplayField& f) { return f.pass; });
}

std::string ReplayComparison::table() const {
  std::ostringstream o;
  char line[256];
  std::snprintf(line, sizeof line, "%-30s %9s %6s %12s %12s  %s\n", "FIELD", "COMPARED", "OVER", "WORST", "TOLERANCE", "RESULT");
  o << line;
  for (const auto& f : fields) {
    std::snprintf(line, sizeof line, "%-30s %9zu %6zu %12.3g %12.3g  %s%s\n", f.field.c_str(), f.compared, f.over, f.worst,
                  f.tolerance, f.pass ? "PASS" : "FAIL", f.note.empty() ? "" : ("  " + f.note).c_str());
    o << line;
  }
  o << "replay: " << (pass() ? "PASS" : "FAIL") << "\n";
  return o.str();
}

ReplayComparison compare_replay(const ReplayOutputs& rec, const ReplayOutputs& rep, const ReplayTolerances& tol) {
  ReplayComparison out;
  auto matched = [&](const char* name, size_t recorded, size_t found) {
    ReplayField f;
    f.field = name;
    f.compared = recorded;
    f.over = recorded - found;
    f.worst = recorded ? static_cast<double>(found) / static_cast<double>(recorded) : 0;
    f.tolerance = tol.min_matched_fraction;
    f.pass = recorded > 0 && f.worst >= tol.min_matched_fraction;
    f.note = "fraction of recorded samples found in the replay";
    out.fields.push_back(f);
  };
  // Targets.
  ReplayField tp{"target.tcp_target.position", 0, 0, 0, tol.target_position_m, true, ""},
      tr{"target.tcp_target.orientation", 0, 0, 0, tol.target_rotation_rad, true, ""},
      tf{"target.clutch/epoch/saturated", 0, 0, 0, 0, true, ""};
  size_t t_found = 0;
  for (const auto& [seq, a] : rec.targets) {
    auto it = rep.targets.find(seq);
    if (it == rep.targets.end()) continue;
    ++t_found;
    const target_t& b = it->second;
    const Eigen::Isometry3d A = to_isometry(a.tcp_target), B = to_isometry(b.tcp_target);
    const double dp = (A.translation() - B.translation()).norm();
    const double dr = Eigen::AngleAxisd(A.linear().transpose() * B.linear()).angle();
    for (auto* f : {&tp, &tr, &tf}) ++f->compared;
    tp.worst = std::max(tp.worst, dp);
    tr.worst = std::max(tr.worst, dr);
    tp.over += dp > tol.target_position_m;
    tr.over += dr > tol.target_rotation_rad;
    const bool flags = a.clutch_engaged == b.clutch_engaged && a.mapping_epoch == b.mapping_epoch && a.saturated == b.saturated;
    tf.over += !flags;
    tf.worst = std::max(tf.worst, flags ? 0.0 : 1.0);
  }
  matched("target matched", rec.targets.size(), t_found);
  for (auto* f : {&tp, &tr, &tf}) {
    f->pass = f->over == 0 && f->compared > 0;
    out.fields.push_back(*f);
  }
  // Commands.
  ReplayField cq{"command.position", 0, 0, 0, tol.command_position_rad, true, ""},
      cg{"command.gripper_opening", 0, 0, 0, tol.command_gripper, true, ""},
      cm{"command.mode/authority_state", 0, 0, 0, tol.max_mode_mismatch_fraction, true, ""};
  size_t c_found = 0;
  for (const auto& [seq, a] : rec.commands) {
    auto it = rep.commands.find(seq);
    if (it == rep.commands.end()) continue;
    ++c_found;
    const joint_command_t& b = it->second;
    ++cm.compared;
    if (a.mode != b.mode || a.authority_state != b.authority_state) {
      ++cm.over;
      continue;  // a hold and a motion command are not comparable joint by joint
    }
    ++cq.compared;
    ++cg.compared;
    double dq = 0;
    for (size_t j = 0; j < a.position.size() && j < b.position.size(); ++j)
      dq = std::max(dq, std::abs(a.position[j] - b.position[j]));
    if (a.position.size() != b.position.size()) dq = 1e9;
    const double dg = std::abs(a.gripper_opening - b.gripper_opening);
    cq.worst = std::max(cq.worst, dq);
    cg.worst = std::max(cg.worst, dg);
    cq.over += dq > tol.command_position_rad;
    cg.over += dg > tol.command_gripper;
  }
  matched("command matched", rec.commands.size(), c_found);
  cm.worst = cm.compared ? static_cast<double>(cm.over) / static_cast<double>(cm.compared) : 1;
  cm.pass = cm.compared > 0 && cm.worst <= tol.max_mode_mismatch_fraction;
  cm.note = "fraction of commands whose mode differs";
  for (auto* f : {&cq, &cg}) f->pass = f->over == 0 && f->compared > 0;
  out.fields.push_back(cm);
  out.fields.push_back(cq);
  out.fields.push_back(cg);
  return out;
}

}  // namespace tether

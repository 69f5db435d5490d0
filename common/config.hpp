#pragma once
// TOML configuration (toml++) with strict checking: every key a program reads is declared by
// reading it with a default; a key in the file that nothing read, a wrong type, or a value out of
// range is an error naming file, line and key. Call finish() after reading everything.
#include <cstdint>
#include <limits>
#include <memory>
#include <optional>
#include <set>
#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

namespace toml {
inline namespace v3 {
class table;
class node;
}  // namespace v3
}  // namespace toml

namespace tether {

// A path from a config file: relative paths are relative to base_dir (the file's folder).
std::string resolve_path(const std::string& path, const std::string& base_dir);

// A parameter: its key and, where it is read, its unit and meaning. That read is the one
// declaration of a parameter: its default (the value passed in), range and choices come from the
// same call, and --print-config and the config tables in the docs are generated from it
// (tools/docs/config_tables.py checks that the committed tables are current).
//   cfg.get_double({"servo.rate_hz", "Hz", "command rate"}, c.rate_hz, 10, 5000)
struct Param {
  std::string_view key, unit, meaning;
  Param(const char* k) : key(k) {}
  Param(std::string_view k) : key(k) {}
  Param(const std::string& k) : key(k) {}
  Param(std::string_view k, std::string_view u, std::string_view m) : key(k), unit(u), meaning(m) {}
};

// One parameter a program read, as --print-config lists it.
struct DeclaredParam {
  std::string key, kind, default_value, range, unit, meaning;
};

// --print-config: the program's config (load_config_or_defaults) prints what was read at
// finish() as a Markdown table and throws ConfigPrinted, which run_main turns into exit 0.
void request_config_print(bool on = true);
struct ConfigPrinted : std::exception {
  const char* what() const noexcept override { return "config printed"; }
};
std::string declared_markdown(const std::vector<DeclaredParam>& params);

class ConfigError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

class Config {
 public:
  // An empty config: every get() returns its default.
  Config();
  ~Config();
  Config(Config&&) noexcept;
  Config& operator=(Config&&) noexcept;

  // Throws ConfigError("<path>: cannot read ..." or "<path>:<line>:<col>: <parse error>").
  static Config load_file(const std::string& path);
  // The whole file as a table, for files with their own schema (hand models, glove
  // calibrations); the same one-line errors as load_file.
  static toml::table read_table(const std::string& path);
  static Config from_string(std::string_view text, std::string source_name = "<string>");

  const std::string& source() const { return source_; }
  bool has(std::string_view dotted_key) const;

  // Typed reads of "section.key". Integers are accepted where a double is asked for.
  double get_double(Param key, double default_value, double min = -std::numeric_limits<double>::infinity(),
                    double max = std::numeric_limits<double>::infinity());
  int64_t get_int(Param key, int64_t default_value, int64_t min = std::numeric_limits<int64_t>::min(),
                  int64_t max = std::numeric_limits<int64_t>::max());
  bool get_bool(Param key, bool default_value);
  std::string get_string(Param key, const std::string& default_value);
  // One of the allowed values.
  std::string get_choice(Param key, const std::string& default_value, const std::vector<std::string>& allowed);
  std::vector<double> get_doubles(Param key, const std::vector<double>& default_value,
                                  std::optional<size_t> required_size = std::nullopt);

  std::vector<std::string> get_strings(Param key, const std::vector<std::string>& default_value);

  // Arrays of tables ([[service]]) are read element by element: "service[0].name".
  size_t array_size(std::string_view key) const;  // 0 when absent
  // The keys of a table (e.g. an env = {A = "1"} table), sorted; empty when absent.
  std::vector<std::string> table_keys(std::string_view key) const;

  // Marks a whole subtree as consumed (a caller that walks it itself).
  void accept_subtree(std::string_view key);

  // Throws ConfigError listing every key in the file that nothing read. For the program's config
  // under --print-config: prints declared() and throws ConfigPrinted instead.
  void finish() const;
  // Every parameter read so far, in reading order (a key read twice is listed once).
  const std::vector<DeclaredParam>& declared() const { return declared_; }
  // This is the program's own config (--config): --print-config prints it.
  void mark_program_config() { program_config_ = true; }

 private:
  const toml::node* find(std::string_view key) const;
  [[noreturn]] void fail(const toml::node* node, std::string_view key, const std::string& what) const;

  std::string source_;
  std::unique_ptr<toml::table> table_;
  std::set<std::string, std::less<>> consumed_;
  void declare(const Param& p, const char* kind, std::string default_value, std::string range = {});
  std::vector<DeclaredParam> declared_;
  bool program_config_ = false;
};

// One session file may configure every service ([authority], [mapper], ...). A service reads its
// own sections strictly and accepts the other known ones without reading them; an unknown
// top-level section is still an error (typos are caught by the service that owns the section).
// (Defined in common/cli.cpp.)
void accept_other_service_sections(Config& cfg, const std::vector<std::string>& own);

}  // namespace tether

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
  double get_double(std::string_view key, double default_value, double min = -std::numeric_limits<double>::infinity(),
                    double max = std::numeric_limits<double>::infinity());
  int64_t get_int(std::string_view key, int64_t default_value, int64_t min = std::numeric_limits<int64_t>::min(),
                  int64_t max = std::numeric_limits<int64_t>::max());
  bool get_bool(std::string_view key, bool default_value);
  std::string get_string(std::string_view key, const std::string& default_value);
  // One of the allowed values.
  std::string get_choice(std::string_view key, const std::string& default_value, const std::vector<std::string>& allowed);
  std::vector<double> get_doubles(std::string_view key, const std::vector<double>& default_value,
                                  std::optional<size_t> required_size = std::nullopt);

  std::vector<std::string> get_strings(std::string_view key, const std::vector<std::string>& default_value);

  // Arrays of tables ([[service]]) are read element by element: "service[0].name".
  size_t array_size(std::string_view key) const;  // 0 when absent
  // The keys of a table (e.g. an env = {A = "1"} table), sorted; empty when absent.
  std::vector<std::string> table_keys(std::string_view key) const;

  // Marks a whole subtree as consumed (a caller that walks it itself).
  void accept_subtree(std::string_view key);

  // Throws ConfigError listing every key in the file that nothing read.
  void finish() const;

 private:
  const toml::node* find(std::string_view key) const;
  [[noreturn]] void fail(const toml::node* node, std::string_view key, const std::string& what) const;

  std::string source_;
  std::unique_ptr<toml::table> table_;
  std::set<std::string, std::less<>> consumed_;
};

}  // namespace tether

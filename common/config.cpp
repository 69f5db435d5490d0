#include "common/config.hpp"

#include <charconv>
#include <cmath>
#include <cstdio>

#include <cmath>

#include <filesystem>
#include <sstream>
#include <toml++/toml.h>

namespace tether {
namespace {

std::string where(const std::string& source, const toml::node* node) {
  std::ostringstream s;
  s << source;
  if (node && node->source().begin.line > 0) s << ":" << node->source().begin.line;
  return s.str();
}

const char* type_name(const toml::node& n) {
  switch (n.type()) {
    case toml::node_type::string:
      return "string";
    case toml::node_type::integer:
      return "integer";
    case toml::node_type::floating_point:
      return "float";
    case toml::node_type::boolean:
      return "boolean";
    case toml::node_type::array:
      return "array";
    case toml::node_type::table:
      return "table";
    default:
      return "date/time";
  }
}

void collect_leaves(const toml::table& t, const std::string& prefix,
                    std::vector<std::pair<std::string, const toml::node*>>& out) {
  for (auto&& [k, v] : t) {
    std::string key = prefix.empty() ? std::string(k.str()) : prefix + "." + std::string(k.str());
    if (auto* sub = v.as_table()) {
      collect_leaves(*sub, key, out);
    } else if (auto* arr = v.as_array(); arr && !arr->empty() && arr->is_array_of_tables()) {
      // [[service]] entries are read as "service[0].name", ...
      for (size_t i = 0; i < arr->size(); ++i) collect_leaves(*arr->get(i)->as_table(), key + "[" + std::to_string(i) + "]", out);
    } else
      out.emplace_back(key, &v);
  }
}

ConfigError parse_failure(const std::string& source, const toml::parse_error& e) {
  std::ostringstream s;
  s << source << ":" << e.source().begin.line << ":" << e.source().begin.column << ": " << e.description();
  return ConfigError(s.str());
}

}  // namespace

std::string resolve_path(const std::string& path, const std::string& base_dir) {
  if (path.empty() || std::filesystem::path(path).is_absolute()) return path;
  return (std::filesystem::path(base_dir) / path).lexically_normal().string();
}

namespace {

bool g_print_config = false;

// The shortest text that reads back as the same double (0.05, not 0.050000000000000003).
std::string number_text(double v) {
  if (std::floor(v) == v && std::abs(v) < 1e15) return std::to_string(static_cast<long long>(v));  // 100000, not 1e+05
  char buf[64];
  const auto r = std::to_chars(buf, buf + sizeof buf, v);
  return std::string(buf, r.ptr);
}

std::string range_text(double min, double max) {
  const bool lo = std::isfinite(min), hi = std::isfinite(max);
  if (lo && hi) return "[" + number_text(min) + ", " + number_text(max) + "]";
  if (lo) return "≥ " + number_text(min);
  if (hi) return "≤ " + number_text(max);
  return "";
}

}  // namespace

void request_config_print(bool on) {
  g_print_config = on;
}

std::string declared_markdown(const std::vector<DeclaredParam>& params) {
  // A '|' in a cell would end it: Markdown tables take it escaped.
  auto cell = [](std::string s) {
    for (size_t i = 0; (i = s.find('|', i)) != std::string::npos; i += 2) s.replace(i, 1, "\\|");
    return s.empty() ? std::string("–") : s;
  };
  std::string out = "| key | default | range | unit | meaning |\n|---|---|---|---|---|\n";
  for (const auto& p : params)
    out += "| `" + p.key + "` | " + cell(p.default_value) + " | " + cell(p.range) + " | " + cell(p.unit) + " | " +
           (p.meaning.empty() ? std::string() : cell(p.meaning)) + " |\n";
  return out;
}

void Config::declare(const Param& p, const char* kind, std::string default_value, std::string range) {
  for (auto& d : declared_)
    if (d.key == p.key) {  // read again (get_choice reads through get_string): keep the first, add what it lacked
      if (d.unit.empty()) d.unit = p.unit;
      if (d.meaning.empty()) d.meaning = p.meaning;
      return;
    }
  declared_.push_back(
      {std::string(p.key), kind, std::move(default_value), std::move(range), std::string(p.unit), std::string(p.meaning)});
}

Config::Config() : source_("<defaults>"), table_(std::make_unique<toml::table>()) {}
Config::~Config() = default;
Config::Config(Config&&) noexcept = default;
Config& Config::operator=(Config&&) noexcept = default;

toml::table Config::read_table(const std::string& path) {
  std::error_code ec;
  if (!std::filesystem::is_regular_file(path, ec))
    throw ConfigError(path +
                      ": cannot read config: " + (std::filesystem::exists(path, ec) ? "not a regular file" : "no such file"));
  try {
    return toml::parse_file(path);
  } catch (const toml::parse_error& e) {
    throw parse_failure(path, e);
  }
}

Config Config::load_file(const std::string& path) {
  Config c;
  c.source_ = path;
  c.table_ = std::make_unique<toml::table>(read_table(path));
  return c;
}

Config Config::from_string(std::string_view text, std::string source_name) {
  try {
    Config c;
    c.source_ = source_name;
    c.table_ = std::make_unique<toml::table>(toml::parse(text, source_name));
    return c;
  } catch (const toml::parse_error& e) {
    throw parse_failure(source_name, e);
  }
}

const toml::node* Config::find(std::string_view key) const {
  return table_->at_path(key).node();
}

bool Config::has(std::string_view key) const {
  return find(key) != nullptr;
}

void Config::fail(const toml::node* node, std::string_view key, const std::string& what) const {
  throw ConfigError(where(source_, node) + ": key '" + std::string(key) + "' " + what);
}

double Config::get_double(Param param, double default_value, double min, double max) {
  const std::string_view key = param.key;
  declare(param, "number", number_text(default_value), range_text(min, max));
  consumed_.emplace(key);
  const toml::node* n = find(key);
  if (!n) return default_value;
  double v;
  if (auto f = n->value_exact<double>())
    v = *f;
  else if (auto i = n->value_exact<int64_t>())
    v = static_cast<double>(*i);
  else
    fail(n, key, std::string("must be a number, got ") + type_name(*n));
  if (!std::isfinite(v)) fail(n, key, "must be a finite number (inf and nan are not settings)");
  if (!(v >= min && v <= max)) {
    std::ostringstream s;
    s << "= " << v << " is outside [" << min << ", " << max << "]";
    fail(n, key, s.str());
  }
  return v;
}

int64_t Config::get_int(Param param, int64_t default_value, int64_t min, int64_t max) {
  const std::string_view key = param.key;
  declare(param, "integer", std::to_string(default_value),
          range_text(min == std::numeric_limits<int64_t>::min() ? -INFINITY : static_cast<double>(min),
                     max == std::numeric_limits<int64_t>::max() ? INFINITY : static_cast<double>(max)));
  consumed_.emplace(key);
  const toml::node* n = find(key);
  if (!n) return default_value;
  auto i = n->value_exact<int64_t>();
  if (!i) fail(n, key, std::string("must be an integer, got ") + type_name(*n));
  if (*i < min || *i > max)
    fail(n, key, "= " + std::to_string(*i) + " is outside [" + std::to_string(min) + ", " + std::to_string(max) + "]");
  return *i;
}

bool Config::get_bool(Param param, bool default_value) {
  const std::string_view key = param.key;
  declare(param, "bool", default_value ? "true" : "false");
  consumed_.emplace(key);
  const toml::node* n = find(key);
  if (!n) return default_value;
  auto b = n->value_exact<bool>();
  if (!b) fail(n, key, std::string("must be true or false, got ") + type_name(*n));
  return *b;
}

std::string Config::get_string(Param param, const std::string& default_value) {
  const std::string_view key = param.key;
  declare(param, "string", "\"" + default_value + "\"");
  consumed_.emplace(key);
  const toml::node* n = find(key);
  if (!n) return default_value;
  auto s = n->value_exact<std::string>();
  if (!s) fail(n, key, std::string("must be a string, got ") + type_name(*n));
  return *s;
}

std::string Config::get_choice(Param param, const std::string& default_value, const std::vector<std::string>& allowed) {
  const std::string_view key = param.key;
  std::string list;
  for (const auto& a : allowed) list += (list.empty() ? "" : " | ") + a;
  declare(param, "choice", "\"" + default_value + "\"", list);
  std::string v = get_string(key, default_value);
  for (const auto& a : allowed)
    if (a == v) return v;
  std::string names;
  for (const auto& a : allowed) names += (names.empty() ? "" : ", ") + a;
  fail(find(key), key, "= \"" + v + "\" is not one of: " + names);
}

std::vector<double> Config::get_doubles(Param param, const std::vector<double>& default_value,
                                        std::optional<size_t> required_size) {
  const std::string_view key = param.key;
  std::string shown;
  for (double d : default_value) shown += (shown.empty() ? "" : ", ") + number_text(d);
  declare(param, "numbers", "[" + shown + "]", required_size ? std::to_string(*required_size) + " values" : "");
  consumed_.emplace(key);
  const toml::node* n = find(key);
  if (!n) return default_value;
  const toml::array* a = n->as_array();
  if (!a) fail(n, key, std::string("must be an array of numbers, got ") + type_name(*n));
  std::vector<double> out;
  for (auto&& e : *a) {
    if (auto f = e.value_exact<double>())
      out.push_back(*f);
    else if (auto i = e.value_exact<int64_t>())
      out.push_back(static_cast<double>(*i));
    else
      fail(n, key, std::string("must be an array of numbers, has a ") + type_name(e));
    if (!std::isfinite(out.back()))
      fail(n, key, "element " + std::to_string(out.size() - 1) + " must be a finite number (inf and nan are not settings)");
  }
  if (required_size && out.size() != *required_size)
    fail(n, key, "must have " + std::to_string(*required_size) + " numbers, has " + std::to_string(out.size()));
  return out;
}

std::vector<std::string> Config::get_strings(Param param, const std::vector<std::string>& default_value) {
  const std::string_view key = param.key;
  std::string shown;
  for (const auto& d : default_value) shown += (shown.empty() ? "\"" : ", \"") + d + "\"";
  declare(param, "strings", "[" + shown + "]");
  consumed_.emplace(key);
  const toml::node* n = find(key);
  if (!n) return default_value;
  const toml::array* a = n->as_array();
  if (!a) fail(n, key, std::string("must be an array of strings, got ") + type_name(*n));
  std::vector<std::string> out;
  for (auto&& e : *a) {
    auto v = e.value_exact<std::string>();
    if (!v) fail(n, key, std::string("must be an array of strings, has a ") + type_name(e));
    out.push_back(*v);
  }
  return out;
}

void Config::accept_subtree(std::string_view key) {
  consumed_.emplace(std::string(key) + ".*");
}

size_t Config::array_size(std::string_view key) const {
  const toml::node* n = find(key);
  if (!n) return 0;
  const toml::array* a = n->as_array();
  if (!a) fail(n, key, std::string("must be an array, got ") + type_name(*n));
  return a->size();
}

std::vector<std::string> Config::table_keys(std::string_view key) const {
  const toml::node* n = find(key);
  if (!n) return {};
  const toml::table* t = n->as_table();
  if (!t) fail(n, key, std::string("must be a table, got ") + type_name(*n));
  std::vector<std::string> keys;
  for (auto&& [k, v] : *t) keys.emplace_back(k.str());
  return keys;
}

void Config::finish() const {
  if (program_config_ && g_print_config) {
    std::fputs(declared_markdown(declared_).c_str(), stdout);
    std::fflush(stdout);
    throw ConfigPrinted();
  }
  std::vector<std::pair<std::string, const toml::node*>> leaves;
  collect_leaves(*table_, "", leaves);
  std::string errors;
  for (const auto& [key, node] : leaves) {
    if (consumed_.count(key)) continue;
    bool under_subtree = false;
    for (size_t dot = key.find('.'); dot != std::string::npos; dot = key.find('.', dot + 1))
      if (consumed_.count(key.substr(0, dot) + ".*")) under_subtree = true;
    if (under_subtree) continue;
    if (!errors.empty()) errors += "; ";
    errors += where(source_, node) + ": unknown key '" + key + "'";
  }
  if (!errors.empty()) throw ConfigError(errors);
}

}  // namespace tether

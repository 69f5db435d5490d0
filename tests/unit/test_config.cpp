#include <gtest/gtest.h>

#include <cstdio>
#include <fstream>

#include "common/config.hpp"

using tether::Config;
using tether::ConfigError;

namespace {
std::string error_of(const std::function<void()>& f) {
  try {
    f();
  } catch (const ConfigError& e) {
    return e.what();
  }
  return "";
}
}  // namespace

TEST(Config, DefaultsWhenAbsentAndValuesWhenPresent) {
  Config c = Config::from_string("[servo]\nrate_hz = 250\ngain = 2.5\nname = \"a\"\nramp = true\n", "t.toml");
  EXPECT_DOUBLE_EQ(c.get_double("servo.rate_hz", 500), 250.0);  // integer accepted as a number
  EXPECT_DOUBLE_EQ(c.get_double("servo.gain", 1), 2.5);
  EXPECT_EQ(c.get_string("servo.name", "x"), "a");
  EXPECT_TRUE(c.get_bool("servo.ramp", false));
  EXPECT_EQ(c.get_int("servo.missing", 7), 7);
  EXPECT_NO_THROW(c.finish());
}

TEST(Config, UnknownKeyNamesFileLineAndKey) {
  Config c = Config::from_string("[servo]\nrate_hz = 250\n\nratee_hz = 10\n", "servo.toml");
  c.get_double("servo.rate_hz", 500);
  const std::string e = error_of([&] { c.finish(); });
  EXPECT_NE(e.find("servo.toml:4"), std::string::npos) << e;
  EXPECT_NE(e.find("servo.ratee_hz"), std::string::npos) << e;
}

TEST(Config, WrongTypeNamesLineAndType) {
  Config c = Config::from_string("[a]\nx = \"fast\"\n", "w.toml");
  const std::string e = error_of([&] { c.get_double("a.x", 1); });
  EXPECT_NE(e.find("w.toml:2"), std::string::npos) << e;
  EXPECT_NE(e.find("'a.x'"), std::string::npos) << e;
  EXPECT_NE(e.find("got string"), std::string::npos) << e;
  EXPECT_NE(error_of([&] { c.get_int("a.x", 1); }), "");
  EXPECT_NE(error_of([&] { c.get_bool("a.x", true); }), "");
}

TEST(Config, FloatIsNotAnInteger) {
  Config c = Config::from_string("n = 2.5\n");
  EXPECT_NE(error_of([&] { c.get_int("n", 1); }).find("must be an integer"), std::string::npos);
}

TEST(Config, RangeAndChoiceAreChecked) {
  Config c = Config::from_string("rate_hz = -5\nmode = \"warp\"\nv = [1, 2]\n", "r.toml");
  EXPECT_NE(error_of([&] { c.get_double("rate_hz", 100, 0.1, 1000); }).find("outside"), std::string::npos);
  EXPECT_NE(error_of([&] { c.get_choice("mode", "position", {"position", "velocity"}); }).find("not one of"), std::string::npos);
  EXPECT_NE(error_of([&] { c.get_doubles("v", {}, 3); }).find("must have 3"), std::string::npos);
  EXPECT_EQ(c.get_doubles("v", {}, 2), (std::vector<double>{1, 2}));
}

TEST(Config, ParseErrorHasLineAndColumn) {
  const std::string e = error_of([] { Config::from_string("a = 1\nb = = 2\n", "p.toml"); });
  EXPECT_NE(e.find("p.toml:2:"), std::string::npos) << e;
}

TEST(Config, MissingFileIsOneLine) {
  const std::string e = error_of([] { Config::load_file("/nonexistent/tether.toml"); });
  EXPECT_NE(e.find("/nonexistent/tether.toml: cannot read config: no such file"), std::string::npos) << e;
  EXPECT_EQ(e.find('\n'), std::string::npos);
}

TEST(Config, LoadsFromFile) {
  char path[] = "/tmp/tether_config_XXXXXX";
  int fd = mkstemp(path);
  ASSERT_GE(fd, 0);
  close(fd);
  std::ofstream(path) << "[bus]\nurl = \"memq://\"\n";
  Config c = Config::load_file(path);
  EXPECT_EQ(c.get_string("bus.url", ""), "memq://");
  EXPECT_NO_THROW(c.finish());
  std::remove(path);
}

TEST(Config, AcceptedSubtreeIsNotUnknown) {
  Config c = Config::from_string("[robots.arm7]\nurdf = \"a\"\n[robots.arm6]\nurdf = \"b\"\n[other]\nk = 1\n");
  c.accept_subtree("robots");
  const std::string e = error_of([&] { c.finish(); });
  EXPECT_EQ(e.find("robots"), std::string::npos) << e;
  EXPECT_NE(e.find("other.k"), std::string::npos) << e;
}

TEST(Config, StringArrays) {
  Config c = Config::from_string("cams = [\"front\", \"wrist\"]\nbad = [1]\n", "s.toml");
  EXPECT_EQ(c.get_strings("cams", {}), (std::vector<std::string>{"front", "wrist"}));
  EXPECT_NE(error_of([&] { c.get_strings("bad", {}); }).find("array of strings"), std::string::npos);
  EXPECT_EQ(c.get_strings("none", {"x"}), (std::vector<std::string>{"x"}));
}

// inf and nan are TOML numbers but never settings: a workspace of [inf, inf, inf] would disable
// the envelope it configures. The error names file, line and key.
TEST(Config, InfAndNanAreRefusedInNumbersAndArrays) {
  Config c = Config::from_string("[mapper.workspace]\nmax_m = [inf, inf, inf]\n\ngain = nan\n", "mapper.toml");
  const std::string e = error_of([&] { c.get_doubles("mapper.workspace.max_m", {0.7, 0.4, 0.6}, 3); });
  EXPECT_NE(e.find("mapper.toml:2"), std::string::npos) << e;
  EXPECT_NE(e.find("mapper.workspace.max_m"), std::string::npos) << e;
  EXPECT_NE(e.find("finite"), std::string::npos) << e;
  const std::string g = error_of([&] { c.get_double("mapper.workspace.gain", 1.0); });
  EXPECT_NE(g.find("mapper.toml:4"), std::string::npos) << g;
  EXPECT_NE(g.find("finite"), std::string::npos) << g;
}

// The one declaration of a parameter: what --print-config and the docs' tables are made of.
TEST(ConfigDeclarations, EachReadDeclaresKeyKindDefaultRangeUnitAndMeaningOnce) {
  Config c = Config::from_string("[servo]\nrate_hz = 250\n");
  EXPECT_EQ(c.get_double({"servo.rate_hz", "Hz", "command rate"}, 500, 10, 5000), 250);
  c.get_double("servo.gain", 0.05);
  c.get_int("servo.n", 3, 1);
  c.get_choice({"servo.mode", "", "how"}, "fast", {"fast", "slow"});
  c.get_doubles("servo.home", {0, 1.5}, 2);
  c.get_double("servo.rate_hz", 1);  // read again: still one entry, the first declaration's
  const auto& d = c.declared();
  ASSERT_EQ(d.size(), 5u);
  EXPECT_EQ(d[0].key, "servo.rate_hz");
  EXPECT_EQ(d[0].default_value, "500") << "the default in the code, not the value in the file";
  EXPECT_EQ(d[0].range, "[10, 5000]");
  EXPECT_EQ(d[0].unit, "Hz");
  EXPECT_EQ(d[0].meaning, "command rate");
  EXPECT_EQ(d[1].default_value, "0.05") << "the shortest text that reads back as the same double";
  EXPECT_EQ(d[1].range, "");
  EXPECT_EQ(d[2].range, "≥ 1");
  EXPECT_EQ(d[3].kind, "choice");
  EXPECT_EQ(d[3].range, "fast | slow");
  EXPECT_EQ(d[4].default_value, "[0, 1.5]");
  const std::string md = tether::declared_markdown(d);
  EXPECT_NE(md.find("| `servo.rate_hz` | 500 | [10, 5000] | Hz | command rate |"), std::string::npos) << md;
  EXPECT_NE(md.find("fast \\| slow"), std::string::npos) << "a | inside a cell is escaped";
}

TEST(ConfigDeclarations, OnlyTheProgramsConfigPrintsAtFinishUnderPrintConfig) {
  Config other = Config::from_string("");
  other.get_double("robot.gripper_travel_m", 0.04);
  Config program = Config::from_string("");
  program.mark_program_config();
  program.get_double({"servo.rate_hz", "Hz", "command rate"}, 500);
  EXPECT_NO_THROW(program.finish()) << "without --print-config, finish() only checks";
  tether::request_config_print();
  EXPECT_NO_THROW(other.finish()) << "a robot file read on the way is not the program's config";
  testing::internal::CaptureStdout();
  EXPECT_THROW(program.finish(), tether::ConfigPrinted);
  const std::string out = testing::internal::GetCapturedStdout();
  EXPECT_NE(out.find("`servo.rate_hz`"), std::string::npos) << out;
  EXPECT_EQ(out.find("gripper_travel_m"), std::string::npos) << out;
  tether::request_config_print(false);
}

// The commissioning ladder stops at its first NO-GO with the failing check's reason, writes the
// checkpoint table either way, and never reports a gate it did not run as passed.
#include <gtest/gtest.h>

#include "tests/robot/robot_folders.hpp"
#include "tools/commission/ladder.hpp"

using namespace tether;
using namespace tether::testing;

namespace {

LadderOptions options(const std::string& robot, const std::string& out) {
  LadderOptions o;
  o.robot = robot;
  o.out = out;
  o.bin_dir = build_dir() + "/bin";
  return o;
}

const GateResult& gate(const LadderReport& r, const std::string& name) {
  for (const auto& g : r.gates)
    if (g.name == name) return g;
  throw std::runtime_error("no gate " + name);
}

}  // namespace

TEST(Commission, APlantedFaultStopsTheLadderAtItsGateWithTheReason) {
  const std::string robot = copy_of_armx("fault-axis");
  const std::string mjcf = robot + "/armx.xml";
  write(mjcf, replace_once(read(mjcf), "<joint name=\"joint3\" type=\"hinge\" axis=\"1 0 0\"",
                           "<joint name=\"joint3\" type=\"hinge\" axis=\"0 1 0\""));
  LadderOptions o = options(robot, folder("commission"));
  o.only = {"ik_limits", "watchdog", "dataset"};
  const LadderReport r = run_ladder(o, [](const std::string& line) { std::printf("%s\n", line.c_str()); });
  EXPECT_FALSE(r.pass());
  const GateResult& ik = gate(r, "ik_limits");
  EXPECT_EQ(ik.verdict, Verdict::kNoGo);
  EXPECT_NE(ik.summary.find("tether-robot exited 1"), std::string::npos) << ik.summary;
  EXPECT_NE(ik.summary.find("FAIL fk:"), std::string::npos) << "the reason is the check's own line: " << ik.summary;
  EXPECT_NE(ik.summary.find("not the same arm"), std::string::npos) << ik.summary;
  EXPECT_EQ(gate(r, "watchdog").verdict, Verdict::kNotRun);
  EXPECT_NE(gate(r, "watchdog").summary.find("not reached"), std::string::npos);
  EXPECT_EQ(gate(r, "device_time").verdict, Verdict::kNotRun);
  EXPECT_NE(gate(r, "device_time").summary.find("not selected"), std::string::npos);
  EXPECT_FALSE(fs::exists(fs::path(o.out) / "4-watchdog")) << "a gate not reached leaves no folder";

  const nlohmann::json j = nlohmann::json::parse(read(o.out + "/checkpoint.json"));
  EXPECT_EQ(j.at("pass"), false);
  EXPECT_EQ(j.at("robot_name"), "armx");
  EXPECT_FALSE(j.at("software").get<std::string>().empty());
  EXPECT_EQ(j.at("gates").at(2).at("verdict"), "NO-GO");
  EXPECT_FALSE(j.at("gates").at(2).at("commands").empty()) << "the commands, for a person to repeat";
  const std::string md = read(o.out + "/checkpoint.md");
  EXPECT_NE(md.find("**NO-GO**"), std::string::npos) << md;
  EXPECT_NE(md.find("| 3 | ik_limits | NO-GO |"), std::string::npos) << md;
}

TEST(Commission, TheDrillGatesPassOnTheImportedArm) {
  LadderOptions o = options(imported_armx(), folder("commission"));
  o.only = {"watchdog", "gripper_hand"};
  const LadderReport r = run_ladder(o, [](const std::string&) {});
  EXPECT_TRUE(r.pass());
  EXPECT_EQ(gate(r, "watchdog").verdict, Verdict::kPass) << gate(r, "watchdog").summary;
  EXPECT_EQ(gate(r, "gripper_hand").verdict, Verdict::kPass) << gate(r, "gripper_hand").summary;
  EXPECT_TRUE(fs::exists(fs::path(o.out) / "5-gripper_hand" / "gripper-drill.json"));
  EXPECT_EQ(gate(r, "policy").verdict, Verdict::kNotRun);
}

TEST(Commission, AnUnknownGateIsRefused) {
  LadderOptions o = options("arm7", folder("commission"));
  o.only = {"watchdgo"};
  EXPECT_THROW(run_ladder(o, [](const std::string&) {}), std::runtime_error);
}

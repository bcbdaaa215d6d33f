// dq rig check: the device table on stdout, exit 1 naming the first failed device (one line), a
// missing rig file refused; against an emulated ROHand on a pseudo-terminal.
#include <gtest/gtest.h>

#include <algorithm>
#include <fstream>

#include "hw/rohand_emulator.h"
#include "tests/testing/testing.h"

namespace dq::hw {
namespace {

TEST(RigCli, CheckPrintsTheTableAndNamesTheFirstFailure) {
  testing::TempDir tmp("rig");
  RoHandEmulator hand;
  const auto path = (tmp / "rig.yaml").string();
  std::ofstream(path) << "backend: real\nhand: {driver: rohand, port: " << hand.port() << "}\n";
  auto r = testing::run_dq({"rig", "check", path, "--seconds", "0.2"});
  EXPECT_EQ(r.code, 0) << r.err;
  EXPECT_NE(r.out.find("hand"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find(" ok "), std::string::npos) << r.out;
  std::ofstream(path) << "backend: real\nhand: {driver: rohand, port: " << hand.port()
                      << "}\narm: {driver: flexiv, serial: R4}\n";
  r = testing::run_dq({"rig", "check", path, "--seconds", "0.2"});
  EXPECT_EQ(r.code, 1) << r.err;
  EXPECT_NE(r.out.find("FAILED"), std::string::npos) << r.out;
  EXPECT_NE(r.err.find("arm (flexiv"), std::string::npos) << r.err;
  EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
  r = testing::run_dq({"rig", "check", (tmp / "none.yaml").string()});
  EXPECT_EQ(r.code, 1);
  EXPECT_NE(r.err.find("no such rig file"), std::string::npos) << r.err;
}

}  // namespace
}  // namespace dq::hw

// `quadtune identify` end to end: a simulated flight of a "different drone" is fitted back, the
// files of docs/outputs.md are written, identified.toml works as --params, and bad input exits 2
// with nothing written.
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>

#include <sys/wait.h>
#include <unistd.h>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "tests/support.h"

namespace {

namespace fs = std::filesystem;
using namespace quadtune::test_support;
using quadtune::test_support::kConical;

using CmdResult = CommandResult;
CmdResult run(const std::string& args, const fs::path& dir) {
  return run_shell(std::string(QUADTUNE_BIN) + " " + args, dir / ".stdout", dir / ".stderr");
}

using IdentifyCli = TempDirTest;

TEST_F(IdentifyCli, FitsADifferentDroneAndWritesAnOverrideFile) {
  const std::string drone =
      " --set plant.mass=0.5 --set plant.Ix=2.5e-3 --set weight_change.enabled=false --set "
      "disturbances.enabled=false"
      " --set experiment.duration=20";
  ASSERT_EQ(run("simulate " + kConical + drone + " --quiet --out " + (dir_ / "log").string(), dir_).rc, 0);
  const fs::path out = dir_ / "fit";
  const CmdResult r =
      run("identify " + (dir_ / "log" / "timeseries.csv").string() + " --experiment " + kConical +
              " --set experiment.duration=20 --threads 2 --quiet --out " + out.string(),
          dir_);
  ASSERT_EQ(r.rc, 0) << r.err;
  for (const char* f : {"identified.toml", "report.md", "residuals.png", "manifest.json"})
    EXPECT_TRUE(fs::exists(out / f)) << f;
  const auto m = nlohmann::json::parse(slurp(out / "manifest.json"));
  for (const auto& e : m["identify"]["estimates"]) {
    if (e["name"] == "plant.mass") {
      EXPECT_NEAR(e["estimate"].get<double>(), 0.5, 1e-6);
    }
    if (e["name"] == "plant.Ix") {
      EXPECT_NEAR(e["estimate"].get<double>(), 2.5e-3, 1e-8);
    }
  }
  // identified.toml is an override file: validate and simulate read it.
  EXPECT_EQ(run("validate " + kConical + " --params " + (out / "identified.toml").string(), dir_).rc, 0);
}

TEST_F(IdentifyCli, BadInputExitsTwoAndWritesNothing) {
  ASSERT_EQ(
      run("simulate " + kConical + " --set experiment.duration=2 --quiet --out " + (dir_ / "log").string(),
          dir_)
          .rc,
      0);
  const std::string log = (dir_ / "log" / "timeseries.csv").string();
  const fs::path out = dir_ / "out";
  struct Case {
    std::string args, must;
  };
  std::ofstream(dir_ / "short.csv") << "t,x\n0,1\n";
  const std::vector<Case> cases = {
      {log + " --experiment " + kConical + " --fit plant.mass,plant.bogus", "plant.bogus"},
      {(dir_ / "absent.csv").string() + " --experiment " + kConical, "absent.csv"},
      {(dir_ / "short.csv").string() + " --experiment " + kConical, "short.csv"},
      {log + " --experiment " + kConical + " --set experiment.control_period=0.02", "0.02"},
      {log + " --experiment " + kConical + " --segment-steps 5000", "rows"},
      {dir_.string() + " --experiment " + kConical, dir_.string()},
  };
  for (const auto& c : cases) {
    const CmdResult r = run("identify " + c.args + " --quiet --out " + out.string(), dir_);
    EXPECT_EQ(r.rc, 2) << c.args << ": " << r.err;
    EXPECT_NE(r.err.find(c.must), std::string::npos) << c.args << ": " << r.err;
    EXPECT_FALSE(fs::exists(out)) << c.args;
  }
}

}  // namespace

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

namespace {

const std::string kExport = std::string(QUADTUNE_SOURCE_DIR) + "/tests/data/export/";
const std::string kExportFiles = kExport + "position.csv " + kExport + "attitude.csv " + kExport + "inputs.csv";
const std::string kExportFlight = " --experiment " + kExport + "flight.toml";

// The estimate and standard error of `name` in a manifest.
std::pair<double, double> estimate_of(const nlohmann::json& m, const std::string& name) {
  for (const auto& e : m["identify"]["estimates"])
    if (e["name"] == name) return {e["estimate"].get<double>(), e["std_error"].get<double>()};
  ADD_FAILURE() << "no estimate of " << name;
  return {0.0, 0.0};
}

// The shipped export-shaped log (tests/data/make_export_log.sh: mass 0.5 kg, Ix 2.5e-3 kg m^2,
// Iy and Iz nominal, k_T 9.0e-6 N/(rad/s)^2) by the README's commands.
TEST_F(IdentifyCli, FitsTheShippedExportByTheDocumentedCommandWithinThreeStandardErrors) {
  const fs::path out = dir_ / "fit";
  const CmdResult r = run("identify " + kExportFiles + " --map " + std::string(QUADTUNE_SOURCE_DIR) +
                              "/docs/examples/log-map.toml" + kExportFlight + " --quiet --out " + out.string(),
                          dir_);
  ASSERT_EQ(r.rc, 0) << r.err;
  const auto m = nlohmann::json::parse(slurp(out / "manifest.json"));
  EXPECT_EQ(m["identify"]["columns"], "measured");
  EXPECT_EQ(m["identify"]["log_files"].size(), 3u);
  const std::vector<std::pair<std::string, double>> truth = {
      {"plant.mass", 0.5}, {"plant.Ix", 2.5e-3}, {"plant.Iy", 2.985236e-3}, {"plant.Iz", 4.80374e-3}};
  for (const auto& [name, value] : truth) {
    const auto [est, se] = estimate_of(m, name);
    EXPECT_LT(std::abs(est - value), 3.0 * se) << name << " " << est << " +- " << se;
    EXPECT_LT(se, 0.1 * value) << name;
  }
  const std::string report = slurp(out / "report.md");
  EXPECT_NE(report.find("How to read this"), std::string::npos);
  EXPECT_NE(report.find("| psi |"), std::string::npos);
  EXPECT_EQ(report.find("| vx |"), std::string::npos);  // unfitted states are not listed
  EXPECT_EQ(report.find("nan"), std::string::npos);
  EXPECT_TRUE(fs::exists(out / "residuals.png"));
#ifndef QUADTUNE_SANITIZED_BUILD  // the rotor path is covered in the library (tests/io/test_log_map.cpp)
  const fs::path rotor_out = dir_ / "rotors";
  const CmdResult rr = run("identify " + kExportFiles + " --map " + kExport + "rotor-map.toml" + kExportFlight +
                               " --fit plant.thrust_coefficient,plant.Ix,plant.Iy,plant.Iz --set plant.mass=0.5"
                               " --out " + rotor_out.string(),
                           dir_);
  ASSERT_EQ(rr.rc, 0) << rr.err;
  EXPECT_NE(rr.err.find("fitting as --columns measured"), std::string::npos) << rr.err;
  const auto [kt, se] = estimate_of(nlohmann::json::parse(slurp(rotor_out / "manifest.json")), "plant.thrust_coefficient");
  EXPECT_LT(std::abs(kt - 9.0e-6), 3.0 * se) << kt << " +- " << se;
  EXPECT_LT(se, 1e-7);
#endif
}

TEST_F(IdentifyCli, BadMapsUnitsAndLogsExitTwoNamingTheFileAndColumnWritingNothing) {
  const fs::path out = dir_ / "out";
  std::ofstream(dir_ / "unit.toml") << "[log]\ntime = \"timestamp\"\ntime_unit = \"usec\"\n";
  std::ofstream(dir_ / "column.toml") << "[log]\ntime = \"timestamp\"\ntime_unit = \"us\"\nx = \"x_m\"\ny = \"y_meas\"\n"
                                         "z = \"z_meas\"\nphi = \"phi_meas\"\ntheta = \"theta_meas\"\npsi = \"psi_meas\"\n"
                                         "T = \"T\"\ntau_phi = \"tau_phi\"\ntau_theta = \"tau_theta\"\ntau_psi = \"tau_psi\"\n";
  std::string att = slurp(kExport + "attitude.csv");
  att.replace(att.find('\n', att.find('\n') + 1) + 1, 7, "1010x00");  // row 2's timestamp
  std::ofstream(dir_ / "attitude.csv") << att;
  const std::string map = " --map " + std::string(QUADTUNE_SOURCE_DIR) + "/docs/examples/log-map.toml";
  const std::string pos = kExport + "position.csv ", inp = " " + kExport + "inputs.csv";
  struct Case {
    std::string args, must;
  };
  const std::vector<Case> cases = {
      {kExportFiles + " --map " + (dir_ / "unit.toml").string(), "unit.toml:3: log.time_unit: found \"usec\""},
      {kExportFiles + " --map " + (dir_ / "column.toml").string(), "x_m (map key log.x of"},
      {pos + (dir_ / "attitude.csv").string() + inp + map, "attitude.csv:3: timestamp: found \"1010x00"},
      {kExportFiles + " --map " + (dir_ / "absent.toml").string(), "absent.toml"},
      {kExportFiles, "second log file"},
      {kExportFiles + map + " --columns true", "--columns true"},
      {kExportFiles + map + " --fit plant.thrust_coefficient", "log.rotors"},
  };
  for (const auto& c : cases) {
    const CmdResult r = run("identify " + c.args + kExportFlight + " --quiet --out " + out.string(), dir_);
    EXPECT_EQ(r.rc, 2) << c.args << ": " << r.err;
    EXPECT_NE(r.err.find(c.must), std::string::npos) << c.args << ": " << r.err;
    EXPECT_FALSE(fs::exists(out)) << c.args;
  }
}

}  // namespace

// The manifest's common part (experiments/io/provenance.h, docs/outputs.md "manifest.json"): the
// tool, the build and its libraries (the layers above add theirs), the command line as given; what
// a loaded experiment contributes, each value equal to the scenario's; the attitude gains of a
// fuzzy PID as scheduled at e = de = 0.
#include <filesystem>
#include <regex>
#include <string>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "experiments/io/config.h"
#include "experiments/io/provenance.h"
#include "sim/plant_lanes.h"
#include "sim/fuzzy_pid.h"

namespace quadtune {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;
const fs::path kConical = fs::path(QUADTUNE_SOURCE_DIR) / "experiments" / "conical.toml";

TEST(Provenance, ToolBuildAndCommandWithTheLibrariesOfTheLayersAbove) {
  const json m =
      provenance("quadtune simulate conical.toml --seed 7", {{"nlopt", "2.7.1"}, {"ceres", "2.1.0"}});
  EXPECT_EQ(m.size(), 3u) << m.dump(2);
  EXPECT_EQ(m["tool"]["name"], "quadtune");
  const std::regex version(R"(\d+\.\d+\.\d+)");
  EXPECT_TRUE(std::regex_match(m["tool"]["version"].get<std::string>(), version)) << m["tool"];
  EXPECT_FALSE(m["tool"]["git_commit"].get<std::string>().empty());
  EXPECT_EQ(m["command"], "quadtune simulate conical.toml --seed 7");
  EXPECT_GE(m["build"]["cxx_standard"].get<long>(), 202002L);  // C++20
  EXPECT_FALSE(m["build"]["compiler"].get<std::string>().empty());
  EXPECT_EQ(m["build"]["simd_lanes"].get<int>(), machine_lanes());
  EXPECT_TRUE(lanes_supported(m["build"]["simd_lanes"].get<int>()));
  const json& libs = m["build"]["libraries"];
  for (const char* lib : {"eigen", "nlohmann_json", "tomlplusplus", "boost"}) {
    ASSERT_TRUE(libs.contains(lib)) << lib << " in " << libs;
    EXPECT_FALSE(libs[lib].get<std::string>().empty()) << lib;
  }
  EXPECT_TRUE(std::regex_match(libs["eigen"].get<std::string>(), version)) << libs["eigen"];
  EXPECT_EQ(libs["nlopt"], "2.7.1");
  EXPECT_EQ(libs["ceres"], "2.1.0");
  // Without the layers above: only the four of io/.
  EXPECT_EQ(provenance("x")["build"]["libraries"].size(), 4u);
}

TEST(Provenance, AnExperimentsPartIsItsScenarioKeyByKey) {
  const Experiment ex = load_experiment(kConical, {"experiment.seed=11", "plant.mass=0.5"});
  const Scenario& s = ex.scenario;
  const json m = experiment_provenance(ex);
  for (const char* key : {"experiment", "config_sha256", "seed", "controller", "control_period", "duration",
                          "integration_substeps", "plant", "position_gains", "attitude_gains", "noise",
                          "disturbances", "config"})
    EXPECT_TRUE(m.contains(key)) << key;
  EXPECT_EQ(m.size(), 13u) << m.dump(2);
  EXPECT_EQ(m["experiment"], kConical.string());
  EXPECT_EQ(m["config_sha256"], ex.config_sha256);
  EXPECT_EQ(m["config_sha256"].get<std::string>().size(), 64u);
  EXPECT_EQ(m["seed"], 11u);
  EXPECT_EQ(m["controller"], "pid");
  EXPECT_EQ(m["control_period"].get<double>(), s.control_period_s);
  EXPECT_EQ(m["duration"].get<double>(), s.duration_s);
  EXPECT_EQ(m["plant"]["mass"].get<double>(), 0.5);
  EXPECT_EQ(m["plant"]["Iz"].get<double>(), s.plant.Iz);
  EXPECT_EQ(m["position_gains"]["k6"].get<double>(), s.position_gains.k6);
  EXPECT_EQ(m["attitude_gains"]["theta"]["kd"].get<double>(), s.controller.pid[1].kd);
  EXPECT_EQ(m["noise"], s.noise.enabled);
  EXPECT_EQ(m["config"], ex.resolved);
}

TEST(Provenance, AFuzzyPidsGainsAreThoseItSchedulesAtZeroError) {
  Scenario s = load_experiment(kConical, {"experiment.controller=\"fuzzy_pid\""}).scenario;
  ASSERT_EQ(s.controller.kind, ControllerKind::kFuzzyPid);
  const json g = attitude_gains_json(s);
  const char* axes[3] = {"phi", "theta", "psi"};
  for (int a = 0; a < 3; ++a) {
    const ScheduledGains z = schedule_gains(s.controller.fuzzy.axes[a], 0.0, 0.0);
    EXPECT_EQ(g[axes[a]]["kp"].get<double>(), z.kp) << axes[a];
    EXPECT_EQ(g[axes[a]]["ki"].get<double>(), z.ki) << axes[a];
    EXPECT_EQ(g[axes[a]]["kd"].get<double>(), z.kd) << axes[a];
  }
  // The PID: its own gains, whatever the fuzzy section says.
  s.controller.kind = ControllerKind::kPid;
  EXPECT_EQ(attitude_gains_json(s)["psi"]["ki"].get<double>(), s.controller.pid[2].ki);
}

}  // namespace
}  // namespace quadtune

// Experiment files (experiments/io/config.h): the shipped files load with the paper's values; bad
// files, bad --set overrides and bad waypoint CSVs give a ConfigError whose message names the
// file (and line), the key and the value found (a message a user can act on).
#include <filesystem>
#include <fstream>
#include <regex>
#include <string>
#include <vector>

#include <unistd.h>

#include <gtest/gtest.h>

#include "experiments/io/config.h"
#include "experiments/io/toml_section.h"
#include "experiments/workflows/settings.h"
#include "tests/support.h"

namespace quadtune {
namespace {

namespace fs = std::filesystem;
using test_support::config_error;
using test_support::TempDirTest;
const fs::path kExperiments = fs::path(QUADTUNE_SOURCE_DIR) / "experiments";

// A fresh directory per test, removed afterwards.
using TempDir = TempDirTest;

bool contains(const std::string& s, const std::string& sub) { return s.find(sub) != std::string::npos; }

// "file:N:" or "line N" / "line \"N\"" for line N.
bool names_line(const std::string& msg, int n) {
  const std::string N = std::to_string(n);
  return std::regex_search(msg, std::regex(":" + N + "(:|\\b)")) ||
         std::regex_search(msg, std::regex("line \"?" + N + "\"?\\b"));
}

// ---------------------------------------------------------------------------------------------
// Shipped files

TEST(ShippedExperiments, ConicalLoadsWithThePapersValues) {
  const Experiment ex = load_checked_experiment(kExperiments / "conical.toml");
  const Scenario& s = ex.scenario;
  EXPECT_EQ(ex.name, "conical");
  EXPECT_EQ(s.controller.kind, ControllerKind::kPid);
  EXPECT_EQ(s.seed, 1u);
  EXPECT_EQ(s.duration_s, 60.0);
  EXPECT_EQ(s.control_period_s, 0.01);
  EXPECT_EQ(s.steps(), 6000);
  // Plant: AR.Drone 2.0 (the sources beside each value in experiments/conical.toml), g of paper section 3.
  EXPECT_EQ(s.plant.mass, 0.429);
  EXPECT_EQ(s.plant.Ix, 2.237568e-3);
  EXPECT_EQ(s.plant.Iy, 2.985236e-3);
  EXPECT_EQ(s.plant.Iz, 4.80374e-3);
  EXPECT_EQ(s.plant.g, 9.81);
  // Trajectory: eq. (48)-(51).
  ASSERT_NE(s.trajectory, nullptr);
  for (double t : {0.0, 7.3, 30.0, 59.5}) {
    const ReferencePoint r = s.trajectory->at(t);
    EXPECT_NEAR(r.pos.x(), 0.2 * t * std::sin(t / 3.0), 1e-12);
    EXPECT_NEAR(r.pos.y(), 0.2 * t * std::cos(t / 3.0), 1e-12);
    EXPECT_NEAR(r.pos.z(), 0.8 * t + 2.0, 1e-12);
    EXPECT_NEAR(r.psi, 0.0873 * std::sin(t / 3.0), 1e-12);
  }
  // Starts on the reference: position (0, 0, 2), velocity (0, 0.2, 0.8), level, yaw 0, rates 0.
  const double x0[12] = {0, 0, 2, 0, 0.2, 0.8, 0, 0, 0, 0, 0, 0};
  for (int i = 0; i < 12; ++i) EXPECT_NEAR(s.initial_state[i], x0[i], 1e-15) << i;
  // Disturbances: exactly the five terms of eq. (43)-(47).
  EXPECT_TRUE(s.disturbances_enabled);
  const auto paper = paper_disturbances(s.plant);
  ASSERT_EQ(s.disturbances.size(), paper.size());
  for (std::size_t i = 0; i < paper.size(); ++i) {
    SCOPED_TRACE("term " + std::to_string(i));
    EXPECT_EQ(s.disturbances[i].channel, paper[i].channel);
    EXPECT_EQ(s.disturbances[i].shape, paper[i].shape);
    EXPECT_DOUBLE_EQ(s.disturbances[i].amplitude, paper[i].amplitude);
    EXPECT_EQ(s.disturbances[i].omega1, paper[i].omega1);
    EXPECT_EQ(s.disturbances[i].omega2, paper[i].omega2);
    EXPECT_EQ(s.disturbances[i].t_start, paper[i].t_start);
    EXPECT_EQ(s.disturbances[i].t_end, paper[i].t_end);
  }
  // Noise: variance 0.01 on position and attitude.
  EXPECT_TRUE(s.noise.enabled);
  EXPECT_EQ(s.noise.position_std_m, 0.1);
  EXPECT_EQ(s.noise.attitude_std_rad, 0.1);
  EXPECT_TRUE(s.weight_change.enabled);
  EXPECT_EQ(ex.config_sha256.size(), 64u);
  EXPECT_EQ(ex.resolved["trajectory"]["type"], "conical");
  EXPECT_EQ(ex.resolved["plant"]["mass"], 0.429);
  // Loading twice gives the same hash.
  EXPECT_EQ(load_checked_experiment(kExperiments / "conical.toml").config_sha256, ex.config_sha256);
}

TEST(ShippedExperiments, SquareLoads) {
  const fs::path p = kExperiments / "square.toml";
  if (!fs::exists(p)) GTEST_SKIP() << p << " does not exist yet";
  const Experiment ex = load_checked_experiment(p);
  EXPECT_EQ(ex.resolved["trajectory"]["type"], "square");
  const auto* w = dynamic_cast<const WaypointTrajectory*>(ex.scenario.trajectory.get());
  ASSERT_NE(w, nullptr);
  // A square: every waypoint at one altitude, legs parallel to x or y.
  const auto& wp = w->waypoints();
  ASSERT_GE(wp.size(), 5u);
  for (std::size_t i = 1; i < wp.size(); ++i) {
    EXPECT_EQ(wp[i].pos.z(), wp[0].pos.z());
    const Eigen::Vector3d d = wp[i].pos - wp[i - 1].pos;
    EXPECT_TRUE(d.x() == 0.0 || d.y() == 0.0) << "leg " << i;
  }
  EXPECT_GT(ex.scenario.steps(), 0);
}

TEST(ShippedExperiments, SpiralLoads) {
  const fs::path p = kExperiments / "spiral.toml";
  if (!fs::exists(p)) GTEST_SKIP() << p << " does not exist yet";
  const Experiment ex = load_checked_experiment(p);
  EXPECT_EQ(ex.resolved["trajectory"]["type"], "spiral");
  EXPECT_NE(dynamic_cast<const SpiralTrajectory*>(ex.scenario.trajectory.get()), nullptr);
  EXPECT_GT(ex.scenario.steps(), 0);
}

TEST(ShippedExperiments, EveryShippedFileLoads) {
  int n = 0;
  for (const auto& e : fs::directory_iterator(kExperiments)) {
    if (e.path().extension() != ".toml" || e.path().filename() == "paper.toml")
      continue;  // paper.toml: the reproduce study's configuration (tests/test_reproduce.cpp)
    ++n;
    EXPECT_NO_THROW(load_checked_experiment(e.path())) << e.path();
  }
  EXPECT_GE(n, 1);
}

// ---------------------------------------------------------------------------------------------
// Bad experiment files

struct BadFile {
  const char* name;
  const char* toml;
  std::vector<std::string> must_contain;  // besides the file name
  int line;                               // 0: not checked
};

// The typo suggestion of messages: optimal string alignment distance, hand-counted.
TEST(ClosestName, SuggestsTheNearestNameWithinAFewEditsAndNothingFarther) {
  const std::vector<std::string> names = {"simulate", "validate", "keys", "tune", "verify"};
  EXPECT_EQ(toml_section::closest_name("simulat", names), "simulate");  // 1 deletion
  EXPECT_EQ(toml_section::closest_name("tuen", names), "tune");         // 1 swap of neighbours
  EXPECT_EQ(toml_section::closest_name("verfiy", names), "verify");     // 1 swap
  EXPECT_EQ(toml_section::closest_name("kyes", names), "keys");         // 1 swap (4 letters: 1 allowed)
  EXPECT_EQ(toml_section::closest_name("kxyz", names), "");             // 3 edits from keys
  EXPECT_EQ(toml_section::closest_name("vlaidte", names), "validate");  // 2 edits (7 letters: 2 allowed)
  EXPECT_EQ(toml_section::closest_name("bogus", names), "");
  EXPECT_EQ(toml_section::closest_name("tune", names), "") << "the word itself is not a suggestion";
  EXPECT_EQ(toml_section::did_you_mean("simulat", names), "; did you mean \"simulate\"?");
  EXPECT_EQ(toml_section::did_you_mean("bogus", names), "");
  EXPECT_EQ(toml_section::names_with_suggestion("tuen", {"tune", "keys"}),
            "tune, keys; did you mean \"tune\"?");
  EXPECT_EQ(toml_section::names_with_suggestion("bogus", {"tune", "keys"}), "tune, keys");
}

class BadExperiment : public TempDir, public ::testing::WithParamInterface<BadFile> {};

TEST_P(BadExperiment, ConfigErrorNamesFileKeyAndValue) {
  const BadFile& c = GetParam();
  const fs::path p = write(std::string(c.name) + ".toml", c.toml);
  const std::string msg = config_error([&] { load_checked_experiment(p); });
  EXPECT_TRUE(contains(msg, p.string())) << msg;
  for (const auto& s : c.must_contain) EXPECT_TRUE(contains(msg, s)) << "missing \"" << s << "\" in: " << msg;
  if (c.line > 0) {
    EXPECT_TRUE(names_line(msg, c.line)) << "line " << c.line << " not named in: " << msg;
  }
}

const BadFile kBadFiles[] = {
    {"unknown_top_level_key",
     "[experiment]\nduration = 5.0\nbogus = 1\n",
     {"experiment.bogus", "unknown key"},
     3},
    {"unknown_root_key", "speed = 3\n", {"speed", "unknown key"}, 1},
    {"unknown_nested_key",
     "[plant]\nmass = 0.429\nmasss = 1\n",
     {"plant.masss", "unknown key", "did you mean \"mass\"?"},
     3},
    {"mistyped_key_suggested",
     "[experiment]\nduraton = 5.0\n",
     {"experiment.duraton", "did you mean \"duration\"?"},
     2},
    {"unknown_table", "[plantt]\nmass = 0.429\n", {"plantt", "unknown key"}, 0},
    {"unknown_deep_key",
     "[attitude.pid.phi]\nkp = 0.1\nkpp = 0.2\n",
     {"attitude.pid.phi.kpp", "unknown key"},
     3},
    {"wrong_type", "[plant]\nmass = \"heavy\"\n", {"plant.mass", "heavy"}, 2},
    {"wrong_type_bool", "[noise]\nenabled = 1\n", {"noise.enabled", "integer 1"}, 2},
    {"negative_mass", "[plant]\nmass = -0.5\n", {"plant.mass", "-0.5", "> 0"}, 2},
    {"zero_control_period",
     "[experiment]\ncontrol_period = 0\n",
     {"experiment.control_period", "found 0", "> 0"},
     2},
    {"negative_control_period",
     "[experiment]\ncontrol_period = -0.01\n",
     {"experiment.control_period", "-0.01"},
     2},
    {"nan_mass", "[plant]\nmass = nan\n", {"plant.mass", "nan"}, 2},
    {"inf_gain", "[position_controller]\nk4 = inf\n", {"position_controller.k4", "inf"}, 2},
    {"unknown_trajectory_type",
     "[trajectory]\ntype = \"circle\"\n",
     {"trajectory.type", "circle", "conical"},
     2},
    {"unknown_controller",
     "[experiment]\ncontroller = \"lqr\"\n",
     {"experiment.controller", "lqr", "fel"},
     2},
    {"fractional_substeps",
     "[experiment]\nintegration_substeps = 1.5\n",
     {"experiment.integration_substeps", "1.5"},
     2},
    {"negative_pid_gain", "[attitude.pid.theta]\nki = -0.05\n", {"attitude.pid.theta.ki", "-0.05"}, 2},
    {"bad_disturbance_channel",
     "[[disturbances.terms]]\nchannel = \"w\"\namplitude = 1.0\n",
     {"disturbances.terms[0].channel", "\"w\""},
     2},
    {"bad_torque_limits", "[limits]\ntorque_max = [0.3, 0.3]\n", {"limits.torque_max", "2"}, 2},
    {"toml_syntax_error", "[plant\nmass = 1\n", {}, 1},
};
INSTANTIATE_TEST_SUITE_P(Files, BadExperiment, ::testing::ValuesIn(kBadFiles),
                         [](const auto& info) { return std::string(info.param.name); });

TEST(BadExperimentPath, MissingFileNamesTheFile) {
  const std::string msg = config_error([] { load_checked_experiment("/nonexistent/dir/nothing.toml"); });
  EXPECT_TRUE(contains(msg, "/nonexistent/dir/nothing.toml")) << msg;
}

// ---------------------------------------------------------------------------------------------
// extends = "base.toml"

using Extends = TempDir;

TEST_F(Extends, ChildOverlaysItsBase) {
  write("base.toml", "[experiment]\nduration = 7.0\nseed = 3\n[plant]\nmass = 0.40\nIx = 2e-3\n");
  const fs::path child =
      write("child.toml", "extends = \"base.toml\"\n[experiment]\nseed = 9\n[plant]\nmass = 0.44\n");
  const Experiment ex = load_checked_experiment(child);
  EXPECT_EQ(ex.scenario.duration_s, 7.0);   // from the base
  EXPECT_EQ(ex.scenario.seed, 9u);          // replaced by the child
  EXPECT_EQ(ex.scenario.plant.mass, 0.44);  // replaced by the child
  EXPECT_EQ(ex.scenario.plant.Ix, 2e-3);    // the base's [plant] keys survive the child's [plant]
  EXPECT_EQ(ex.name, "child");
}

TEST_F(Extends, ErrorsNameTheFileThatHoldsTheBadKey) {
  write("base.toml", "[plant]\nmass = 0.40\nmasss = 2\n");
  const fs::path child = write("child.toml", "extends = \"base.toml\"\n[plant]\nIx = 2e-3\n");
  std::string msg = config_error([&] { load_checked_experiment(child); });
  EXPECT_TRUE(contains(msg, (dir_ / "base.toml").string())) << msg;
  EXPECT_TRUE(contains(msg, "plant.masss")) << msg;
  EXPECT_TRUE(names_line(msg, 3)) << msg;
  const fs::path orphan = write("orphan.toml", "extends = \"missing.toml\"\n");
  msg = config_error([&] { load_checked_experiment(orphan); });
  EXPECT_TRUE(contains(msg, "missing.toml")) << msg;
  const fs::path a = write("a.toml", "extends = \"b.toml\"\n");
  write("b.toml", "extends = \"a.toml\"\n");
  msg =
      config_error([&] { load_checked_experiment(a); });  // a cycle ends with an error, not a stack overflow
  EXPECT_TRUE(contains(msg, "extends")) << msg;
  const fs::path num = write("num.toml", "extends = 5\n");
  msg = config_error([&] { load_checked_experiment(num); });
  EXPECT_TRUE(contains(msg, "extends")) << msg;
  EXPECT_TRUE(contains(msg, "5")) << msg;
}

// ---------------------------------------------------------------------------------------------
// --set overrides

TEST(Overrides, SetChangesValues) {
  const fs::path conical = kExperiments / "conical.toml";
  const Experiment base = load_checked_experiment(conical);
  const Experiment ex = load_checked_experiment(
      conical, {"plant.mass=0.5", "experiment.controller=fel", "experiment.duration=2"});
  EXPECT_EQ(ex.scenario.plant.mass, 0.5);
  EXPECT_EQ(ex.scenario.controller.kind, ControllerKind::kFel);  // a bare string
  EXPECT_EQ(ex.scenario.duration_s, 2.0);
  EXPECT_EQ(ex.scenario.steps(), 200);
  EXPECT_EQ(ex.scenario.plant.Ix, base.scenario.plant.Ix);  // the rest of [plant] is kept
  EXPECT_EQ(ex.resolved["plant"]["mass"], 0.5);
  EXPECT_NE(ex.config_sha256, base.config_sha256);
  // Quoted strings, booleans, integers; later overrides win.
  const Experiment q =
      load_checked_experiment(conical, {"experiment.controller=\"fuzzy_pid\"", "noise.enabled=false",
                                        "experiment.seed=42", "plant.mass=0.4", "plant.mass=0.41"});
  EXPECT_EQ(q.scenario.controller.kind, ControllerKind::kFuzzyPid);
  EXPECT_FALSE(q.scenario.noise.enabled);
  EXPECT_EQ(q.scenario.seed, 42u);
  EXPECT_EQ(q.scenario.plant.mass, 0.41);
  // A table not in the file.
  const Experiment t = load_checked_experiment(
      conical, {"trajectory.type=hover", "trajectory.hover.position=[1.0, 2.0, 3.0]"});
  const ReferencePoint r = t.scenario.trajectory->at(5.0);
  EXPECT_EQ(r.pos, Eigen::Vector3d(1.0, 2.0, 3.0));
}

TEST(Overrides, BadSetSyntaxIsAConfigError) {
  const fs::path conical = kExperiments / "conical.toml";
  std::string msg = config_error([&] { load_checked_experiment(conical, {"plant.mass"}); });
  EXPECT_TRUE(contains(msg, "--set")) << msg;
  EXPECT_TRUE(contains(msg, "plant.mass")) << msg;
  EXPECT_TRUE(contains(msg, "key=value")) << msg;
  msg = config_error([&] { load_checked_experiment(conical, {"=0.5"}); });
  EXPECT_TRUE(contains(msg, "--set")) << msg;
  // A value of the wrong type, an unknown key and a bad value are reported like in a file.
  msg = config_error([&] { load_checked_experiment(conical, {"plant.mass=heavy"}); });
  EXPECT_TRUE(contains(msg, "plant.mass")) << msg;
  EXPECT_TRUE(contains(msg, "heavy")) << msg;
  msg = config_error([&] { load_checked_experiment(conical, {"plant.masss=1"}); });
  EXPECT_TRUE(contains(msg, "plant.masss")) << msg;
  msg = config_error([&] { load_checked_experiment(conical, {"experiment.controller=lqr"}); });
  EXPECT_TRUE(contains(msg, "experiment.controller")) << msg;
  EXPECT_TRUE(contains(msg, "lqr")) << msg;
  msg = config_error([&] { load_checked_experiment(conical, {"plant.mass=-1"}); });
  EXPECT_TRUE(contains(msg, "plant.mass")) << msg;
  EXPECT_TRUE(contains(msg, "-1")) << msg;
}

// ---------------------------------------------------------------------------------------------
// Waypoint CSV

using WaypointCsv = TempDir;

TEST_F(WaypointCsv, GoodFileLoads) {
  const fs::path p = write("wp.csv", "t,x,y,z,psi\n0,0,0,1,0\n1.5,1,0,1,0.1\n3, 1 ,2,1.5,-0.2\n");
  const auto w = read_waypoints_csv(p);
  ASSERT_EQ(w.size(), 3u);
  EXPECT_EQ(w[1].t, 1.5);
  EXPECT_EQ(w[1].pos, Eigen::Vector3d(1, 0, 1));
  EXPECT_EQ(w[1].psi, 0.1);
  EXPECT_EQ(w[2].t, 3.0);
  EXPECT_EQ(w[2].pos, Eigen::Vector3d(1, 2, 1.5));
  EXPECT_EQ(w[2].psi, -0.2);
}

TEST_F(WaypointCsv, ColumnsMayComeInAnyOrder) {
  const fs::path p = write("wp.csv", "psi,z,y,x,t\n0.5,1,2,3,0\n0.25,4,5,6,2\n");
  const auto w = read_waypoints_csv(p);
  ASSERT_EQ(w.size(), 2u);
  EXPECT_EQ(w[0].pos, Eigen::Vector3d(3, 2, 1));
  EXPECT_EQ(w[1].t, 2.0);
  EXPECT_EQ(w[1].psi, 0.25);
}

TEST_F(WaypointCsv, NonNumericCellNamesFileAndLine) {
  const fs::path p = write("wp.csv", "t,x,y,z,psi\n0,0,0,1,0\n1,abc,0,1,0\n2,1,1,1,0\n");
  const std::string msg = config_error([&] { read_waypoints_csv(p); });
  EXPECT_TRUE(contains(msg, p.string())) << msg;
  EXPECT_TRUE(names_line(msg, 3)) << msg;
  EXPECT_TRUE(contains(msg, "abc")) << msg;
}

TEST_F(WaypointCsv, MissingColumnInHeaderNamesFileAndColumn) {
  const fs::path p = write("wp.csv", "t,x,y,z\n0,0,0,1\n1,1,0,1\n");
  const std::string msg = config_error([&] { read_waypoints_csv(p); });
  EXPECT_TRUE(contains(msg, p.string())) << msg;
  EXPECT_TRUE(contains(msg, "psi")) << msg;
  EXPECT_TRUE(contains(msg, "header") || names_line(msg, 1)) << msg;
}

TEST_F(WaypointCsv, MissingCellInARowNamesFileAndLine) {
  const fs::path p = write("wp.csv", "t,x,y,z,psi\n0,0,0,1,0\n1,1,0,1,0\n2,1,1,1\n");
  const std::string msg = config_error([&] { read_waypoints_csv(p); });
  EXPECT_TRUE(contains(msg, p.string())) << msg;
  EXPECT_TRUE(names_line(msg, 4)) << msg;
}

TEST_F(WaypointCsv, NonIncreasingTimeNamesFileLineAndValue) {
  const fs::path p = write("wp.csv", "t,x,y,z,psi\n0,0,0,1,0\n1,1,0,1,0\n1,1,1,1,0\n");
  const std::string msg = config_error([&] { read_waypoints_csv(p); });
  EXPECT_TRUE(contains(msg, p.string())) << msg;
  EXPECT_TRUE(names_line(msg, 4)) << msg;
  EXPECT_TRUE(contains(msg, "t = 1")) << msg;
  const fs::path q = write("wp2.csv", "t,x,y,z,psi\n0,0,0,1,0\n2,1,0,1,0\n3,1,1,1,0\n2.5,0,1,1,0\n");
  const std::string m2 = config_error([&] { read_waypoints_csv(q); });
  EXPECT_TRUE(names_line(m2, 5)) << m2;
  EXPECT_TRUE(contains(m2, "2.5")) << m2;
}

TEST_F(WaypointCsv, TooFewWaypointsAndMissingFile) {
  const fs::path p = write("wp.csv", "t,x,y,z,psi\n0,0,0,1,0\n");
  std::string msg = config_error([&] { read_waypoints_csv(p); });
  EXPECT_TRUE(contains(msg, p.string())) << msg;
  msg = config_error([&] { read_waypoints_csv(dir_ / "absent.csv"); });
  EXPECT_TRUE(contains(msg, (dir_ / "absent.csv").string())) << msg;
}

TEST_F(WaypointCsv, ExperimentReadsTheFileRelativeToItself) {
  write("path.csv", "t,x,y,z,psi\n0,0,0,1,0\n2,2,0,1,0\n4,2,2,1,0.5\n");
  const fs::path toml = write("wp.toml",
                              "[experiment]\nduration = 4.0\n"
                              "[trajectory]\ntype = \"waypoints\"\n"
                              "[trajectory.waypoints]\nfile = \"path.csv\"\ntiming = \"linear\"\n");
  const Experiment ex = load_checked_experiment(toml);
  const ReferencePoint r = ex.scenario.trajectory->at(3.0);
  EXPECT_NEAR(r.pos.x(), 2.0, 1e-12);
  EXPECT_NEAR(r.pos.y(), 1.0, 1e-12);
  EXPECT_NEAR(r.vel.y(), 1.0, 1e-12);
  EXPECT_NEAR(r.psi, 0.25, 1e-12);
  // Initial state at the reference: the first waypoint.
  EXPECT_EQ(ex.scenario.initial_state.head<3>(), Eigen::Vector3d(0, 0, 1));
  // A bad CSV behind an experiment is reported with the CSV's path and line.
  write("path.csv", "t,x,y,z,psi\n0,0,0,1,0\n2,2,0,1,0\n1,2,2,1,0.5\n");
  const std::string msg = config_error([&] { load_checked_experiment(toml); });
  EXPECT_TRUE(contains(msg, (dir_ / "path.csv").string())) << msg;
  EXPECT_TRUE(names_line(msg, 4)) << msg;
}

}  // namespace
}  // namespace quadtune

// ---------------------------------------------------------------------------------------------
// Regressions from the review of the first version.
namespace quadtune {
namespace {

TEST_F(TempDir, ErrorInAFileThatExtendsAnotherNamesItsOwnLine) {
  const std::string base = (kExperiments / "conical.toml").string();
  const fs::path f = write("child.toml", "extends = \"" + base + "\"\n[plant]\nmass = -1\n");
  const std::string msg = config_error([&] { load_checked_experiment(f); });
  EXPECT_TRUE(contains(msg, "child.toml")) << msg;
  EXPECT_TRUE(names_line(msg, 3)) << msg;
  EXPECT_TRUE(contains(msg, "plant.mass")) << msg;
}

TEST_F(TempDir, DisturbanceTermErrorsNameTheFile) {
  const fs::path f = write("d.toml", "[disturbances]\n[[disturbances.terms]]\nchannel = \"z\"\nbogus = 1\n");
  const std::string msg = config_error([&] { load_checked_experiment(f); });
  EXPECT_TRUE(contains(msg, "d.toml:4")) << msg;
  EXPECT_TRUE(contains(msg, "disturbances.terms[0].bogus")) << msg;
}

TEST_F(TempDir, ParametersAConstantDisturbanceWouldIgnoreAreErrors) {
  const fs::path f =
      write("d.toml", "[disturbances]\n[[disturbances.terms]]\nchannel = \"z\"\namplitude = 1\nomega1 = 2\n");
  const std::string msg = config_error([&] { load_checked_experiment(f); });
  EXPECT_TRUE(contains(msg, "omega1")) << msg;
  EXPECT_TRUE(contains(msg, "constant")) << msg;
}

TEST_F(TempDir, AnExtendingFileIsNamedByItsOwnStem) {
  const std::string base = (kExperiments / "conical.toml").string();
  EXPECT_EQ(load_checked_experiment(write("child.toml", "extends = \"" + base + "\"\n")).name, "child");
  EXPECT_EQ(load_checked_experiment(
                write("named.toml", "extends = \"" + base + "\"\n[experiment]\nname = \"mine\"\n"))
                .name,
            "mine");
}

TEST_F(TempDir, WaypointFileIsRelativeToTheFileThatNamesIt) {
  fs::create_directories(dir_ / "sub");
  write("sub/wp.csv", "t,x,y,z,psi\n0,0,0,2,0\n5,1,0,2,0\n");
  write("sub/base.toml",
        "extends = \"" + (kExperiments / "conical.toml").string() +
            "\"\n[trajectory]\ntype = \"waypoints\"\n[trajectory.waypoints]\nfile = \"wp.csv\"\n");
  const Experiment ex = load_checked_experiment(write("top.toml", "extends = \"sub/base.toml\"\n"));
  EXPECT_EQ(ex.resolved["trajectory"]["waypoints"]["count"], 2);
  // The CSV's contents are part of the configuration hash.
  const std::string h1 = ex.config_sha256;
  write("sub/wp.csv", "t,x,y,z,psi\n0,0,0,2,0\n5,2,0,2,0\n");
  EXPECT_NE(load_checked_experiment(dir_ / "top.toml").config_sha256, h1);
}

TEST(Regressions, StepCountOverflowIsAnErrorNamingBothKeys) {
  const auto conical = kExperiments / "conical.toml";
  const std::string msg =
      config_error([&] { load_checked_experiment(conical, {"experiment.control_period=1e-300"}); });
  EXPECT_TRUE(contains(msg, "duration")) << msg;
  EXPECT_TRUE(contains(msg, "control_period")) << msg;
}

TEST(Regressions, EveryControllersOptionsAreCheckedWhicheverIsSelected) {
  const auto conical = kExperiments / "conical.toml";
  const std::string msg =
      config_error([&] { load_checked_experiment(conical, {"attitude.fuzzy_pid.phi.kp_max=0.0001"}); });
  EXPECT_TRUE(contains(msg, "kp_max")) << msg;
}

TEST(Regressions, SetWithALineBreakIsRejected) {
  const auto conical = kExperiments / "conical.toml";
  const std::string msg =
      config_error([&] { load_checked_experiment(conical, {"plant.mass=0.5\nplant.Ix=9"}); });
  EXPECT_TRUE(contains(msg, "line break")) << msg;
}

TEST(Regressions, ZeroPositionNoiseDoesNotShiftTheAttitudeNoise) {
  const auto conical = kExperiments / "conical.toml";
  struct Sink : StepSink {
    std::vector<double> phi_noise;
    void record(const StepRecord& r, std::span<const double>) override {
      phi_noise.push_back(r.meas[3] - r.state[kPhi]);
    }
  } a, b;
  Scenario s1 = load_checked_experiment(conical, {"experiment.duration=1"}).scenario;
  Scenario s2 = load_checked_experiment(conical, {"experiment.duration=1", "noise.position_std=0"}).scenario;
  simulate(s1, &a);
  simulate(s2, &b);
  ASSERT_EQ(a.phi_noise.size(), b.phi_noise.size());
  // Same draws: at step 0 the states agree, so the attitude noise must be the same number.
  EXPECT_EQ(a.phi_noise[0], b.phi_noise[0]);
}

}  // namespace
}  // namespace quadtune

// Constraints of `tune` (tuning/constraint.h): a known constrained optimum through run_search for
// native (COBYLA, ISRES, AUGLAG around BOBYQA) and penalised (DIRECT + BOBYQA, Ceres) algorithms,
// the aggregation and violation rules by hand, and the command end to end (a real step flight whose
// constrained optimum is known, feasible best.toml replayed by simulate, nothing feasible, bad constraints
// exit 2 with nothing written).
#include <cmath>
#include <filesystem>
#include <fstream>
#include <sstream>

#include <unistd.h>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "experiments/io/config.h"
#include "experiments/workflows/settings.h"
#include "tuning/constraint.h"
#include "tuning/search.h"

#include "tests/support.h"

namespace quadtune::constraint_tests {

namespace fs = std::filesystem;
using namespace quadtune::test_support;

// f(x) = (x - 1)^2 on [0, 2] subject to x <= 0.5: the unconstrained minimum x = 1 violates it, the
// constrained one sits on the boundary, x = 0.5, f = 0.25. c = (x - 0.5) / 0.5; U = 2 > max f = 1.
Objective constrained_parabola(bool impossible = false) {
  return [impossible](std::span<const double> x) {
    Evaluation e;
    e.cost = (x[0] - 1.0) * (x[0] - 1.0);
    e.constraints = {impossible ? 1.0 : (x[0] - 0.5) / 0.5};
    e.infeasible_offset = 2.0;
    e.residuals = {x[0] - 1.0, std::sqrt(2.0 * (ranked_cost(e) - e.cost))};
    return e;
  };
}

SearchSummary search_parabola(const std::string& algorithm, const std::string& polish, long budget,
                              bool impossible = false) {
  SearchOptions o;
  o.algorithm = algorithm;
  o.local_algorithm = polish;
  o.mlsl_local_algorithm = "LN_BOBYQA";  // AUGLAG's subproblems (ignored by the others)
  o.budget = budget;
  o.n_constraints = 1;
  o.evaluate_start = true;
  return run_search({{"x", 0.0, 2.0, 0.2}}, constrained_parabola(impossible), o);
}

TEST(Constraints, EveryAlgorithmFamilyEndsFeasibleOnTheBoundary) {
  struct Case {
    std::string algorithm, polish;
    long budget;
    double tol;
  };
  for (const Case& c : {Case{"LN_COBYLA", "none", 60, 1e-4}, Case{"GN_ISRES", "LN_COBYLA", 300, 1e-3},
                        Case{"GN_DIRECT_L", "LN_BOBYQA", 80, 1e-3}, Case{"GN_DIRECT_L", "none", 80, 1e-2},
                        Case{"AUGLAG", "none", 200, 1e-3}, Case{"AUGLAG", "LN_BOBYQA", 200, 1e-3},
                        Case{"ceres", "none", 40, 1e-2}}) {
    const SearchSummary s = search_parabola(c.algorithm, c.polish, c.budget);
    ASSERT_EQ(s.best_x.size(), 1u);
    EXPECT_TRUE(s.best_feasible) << c.algorithm;
    ASSERT_EQ(s.best_constraints.size(), 1u);
    EXPECT_LE(s.best_constraints[0], 0.0) << c.algorithm << " x = " << s.best_x[0];
    EXPECT_LE(s.best_x[0], 0.5) << c.algorithm;
    EXPECT_NEAR(s.best_x[0], 0.5, c.tol) << c.algorithm;
    EXPECT_EQ(s.best_cost, (s.best_x[0] - 1.0) * (s.best_x[0] - 1.0)) << "a feasible best costs its own cost";
  }
}

TEST(Constraints, NothingFeasibleIsReportedAndTheBestIsTheLeastInfeasible) {
  const SearchSummary s = search_parabola("GN_DIRECT_L", "none", 20, true);
  EXPECT_FALSE(s.best_feasible);
  // Equal violations everywhere: ranked by cost + U (1 + V), so the objective still decides.
  EXPECT_NEAR(s.best_x[0], 1.0, 0.05);
  EXPECT_EQ(s.best_cost, (s.best_x[0] - 1.0) * (s.best_x[0] - 1.0) + 2.0 * 2.0);
}

TEST(Constraints, RankingPutsEveryInfeasiblePointAboveEveryFeasibleOne) {
  Evaluation feasible, barely;
  feasible.cost = 1.9;
  feasible.constraints = {0.0, -3.0};
  feasible.infeasible_offset = 2.0;
  barely.cost = 0.0;
  barely.constraints = {1e-12, -1.0};
  barely.infeasible_offset = 2.0;
  EXPECT_EQ(total_violation(feasible), 0.0);
  EXPECT_EQ(ranked_cost(feasible), 1.9);
  EXPECT_GT(ranked_cost(barely), ranked_cost(feasible));
  EXPECT_TRUE(constraints_are_native("LN_COBYLA"));
  EXPECT_TRUE(constraints_are_native("GN_ISRES"));
  EXPECT_FALSE(constraints_are_native("LN_BOBYQA"));
}

TEST(Constraints, AggregatedInTheDirectionOfViolationAndFailuresMakeItInfeasible) {
  Constraint at_most{true, kReqPeakTilt, kChAll, true, 0.3, "PEAK_TILT<=0.3", "test"};
  Constraint at_least{true, kReqMinAlt, kChAll, false, 0.5, "MIN_ALT>=0.5", "test"};
  ObjectiveOptions o;
  o.aggregation = Aggregation::kMax;
  const std::vector<double> v = {0.2, 0.4, 0.6};
  EXPECT_DOUBLE_EQ(aggregate_constraint(v, at_most, o), 0.6);
  EXPECT_DOUBLE_EQ(aggregate_constraint(v, at_least, o), 0.2) << ">=: the worst is the lowest";
  o.aggregation = Aggregation::kMean;
  EXPECT_DOUBLE_EQ(aggregate_constraint(v, at_least, o), 0.4);
  // c = (g - 0.3) / 0.3 and (0.5 - g) / 0.5; a failed flight adds 1 and makes it positive.
  EXPECT_DOUBLE_EQ(normalised_violation(0.15, 0, 3, at_most), -0.5);
  EXPECT_DOUBLE_EQ(normalised_violation(0.15, 1, 3, at_most), 1.0);
  EXPECT_DOUBLE_EQ(normalised_violation(0.6, 2, 3, at_most), 3.0);
  EXPECT_DOUBLE_EQ(normalised_violation(0.4, 0, 3, at_least), 0.2);
  EXPECT_DOUBLE_EQ(normalised_violation(std::nan(""), 3, 3, at_least), 3.0);
  EXPECT_EQ(at_least.name(), "MIN_ALT:all");
  EXPECT_EQ(at_most.describe(), "PEAK_TILT:all <= 0.3");
}

TEST(Constraints, ParsedWithChannelsDefaultsAndPreciseMessages) {
  const Constraint a = parse_constraint("SAT:phi<=0.01", "--constraint");
  EXPECT_TRUE(a.requirement);
  EXPECT_EQ(a.metric, kReqSat);
  EXPECT_EQ(a.channel, kChPhi);
  EXPECT_TRUE(a.at_most);
  EXPECT_EQ(a.value, 0.01);
  const Constraint b = parse_constraint("MIN_ALT>=0.5", "--constraint");
  EXPECT_EQ(b.channel, kChAll);
  EXPECT_FALSE(b.at_most);
  const Constraint t = parse_constraint("RMSE:theta<=0.02", "--constraint");
  EXPECT_FALSE(t.requirement);
  EXPECT_EQ(t.metric, 0);
  EXPECT_EQ(t.channel, kChTheta);
  auto message = [](const std::string& text) {
    try {
      parse_constraint(text, "--constraint");
    } catch (const ConfigError& e) {
      return std::string(e.what());
    }
    return std::string("accepted");
  };
  EXPECT_NE(message("PEAK_TILTT<=0.3").find("did you mean \"PEAK_TILT\""), std::string::npos);
  EXPECT_NE(message("PEAK<=0.3").find("PEAK needs a channel"), std::string::npos);
  EXPECT_NE(message("RMSE<=0.3").find("x, y, z, phi, theta, psi"), std::string::npos);
  EXPECT_NE(message("SAT:x<=0.1").find("z, phi, theta, psi, all"), std::string::npos);
  EXPECT_NE(message("IAC:y<=1").find("has no channel y"), std::string::npos);
  EXPECT_NE(message("RMSE:thetaa<=1").find("did you mean \"theta\""), std::string::npos);
  EXPECT_NE(message("SAT<0.01").find("no <= or >="), std::string::npos);
  EXPECT_NE(message("SAT<=abc").find("not a finite number"), std::string::npos);
  EXPECT_NE(message("SAT<=inf").find("not a finite number"), std::string::npos);
  EXPECT_NE(message("SAT<=").find("--constraint \"SAT<=\""), std::string::npos);
}

// ---------------------------------------------------------------------------------------------
// The command

const fs::path kSource = QUADTUNE_SOURCE_DIR;
const std::string kConical = (kSource / "experiments" / "conical.toml").string();

CommandResult run_tune_cmd(const std::string& args) {
  return run_shell(std::string(QUADTUNE_BIN) + " " + args,
                   fs::temp_directory_path() / ("qt_constraint_out_" + std::to_string(::getpid())));
}

using ConstraintCli = TempDirTest;

// One training seed, 3 s flights: the tuner's constraint value is the flight's metric, which
// `simulate --seed 101 --params best.toml` must give again.
fs::path one_seed_experiment(const fs::path& dir, const std::string& tune_extra = "") {
  const fs::path exp = dir / "one.toml";
  std::ofstream(exp)
      << "extends = \"" << kConical
      << "\"\n[experiment]\nduration = 3.0\n[tune]\ntrain_seed_count = 1\nvalidation_seed_count = 2\n"
      << tune_extra;
  return exp;
}

double metric_of(const fs::path& metrics_csv, const std::string& channel_metric) {
  std::istringstream in(slurp(metrics_csv));
  std::string line;
  while (std::getline(in, line))
    if (line.rfind(channel_metric + ",", 0) == 0) return std::stod(line.substr(line.rfind(',') + 1));
  ADD_FAILURE() << channel_metric << " not in " << metrics_csv;
  return std::nan("");
}

TEST_F(ConstraintCli, BestTomlIsFeasibleAndSimulateReplaysItsConstraintValue) {
  // The [tune] form; the start flies PEAK_TILT 0.057 rad and SAT 0.0033, and most points DIRECT
  // samples violate one of the two (history.csv: feasible 0).
  const fs::path exp = one_seed_experiment(dir_, "constraints = [\"PEAK_TILT<=0.07\", \"SAT:all<=0.01\"]\n");
  const CommandResult r = run_tune_cmd(
      "tune " + exp.string() + " --controller pid --budget 12 --quiet --out " + (dir_ / "t").string());
  ASSERT_EQ(r.rc, 0) << r.err;
  const auto m = nlohmann::json::parse(slurp(dir_ / "t" / "manifest.json"));
  EXPECT_TRUE(m["tune"]["feasible"].get<bool>());
  ASSERT_EQ(m["tune"]["constraints"].size(), 2u);
  const double g = m["tune"]["constraints"][0]["train_best"].get<double>();
  EXPECT_LE(g, 0.07);
  const std::string history = slurp(dir_ / "t" / "history.csv");
  EXPECT_NE(history.find(",validation_cost,violation:PEAK_TILT:all,violation:SAT:all,feasible\n"),
            std::string::npos);
  const std::string best = slurp(dir_ / "t" / "best.toml");
  EXPECT_EQ(best.find("NOT FEASIBLE"), std::string::npos);
  EXPECT_NE(best.find("# constraint PEAK_TILT:all <= 0.07: training value"), std::string::npos) << best;
  const CommandResult s =
      run_tune_cmd("simulate " + exp.string() + " --controller pid --seed 101 --quiet --params " +
                   (dir_ / "t" / "best.toml").string() + " --out " + (dir_ / "s").string());
  ASSERT_EQ(s.rc, 0) << s.err;
  EXPECT_EQ(metric_of(dir_ / "s" / "metrics.csv", "all,PEAK_TILT"), g);
  EXPECT_LE(metric_of(dir_ / "s" / "metrics.csv", "all,SAT"), 0.01);
}

// A real flight with a known constrained optimum: a 1 m step in x (4 s, no noise), tuning the x
// position gain k1 in [0.2, 0.9] for RMSE(x) alone. Over that box RMSE(x) falls and PEAK_TILT rises
// with k1 (k1 = 0.2: 0.576 m, 0.099 rad; 0.5: 0.479, 0.193; 0.9: 0.442, 0.292), so the
// unconstrained best is the upper bound, and under PEAK_TILT <= 0.2 the optimum is the k1 where
// PEAK_TILT = 0.2: 0.52264 (COBYLA, ISRES + COBYLA, AUGLAG and Ceres all end within 1e-3 of it).
TEST_F(ConstraintCli, StepGainStopsWherePeakTiltReachesItsBound) {
  const fs::path exp = dir_ / "step.toml";
  std::ofstream(exp) << "extends = \"" << kConical << "\"\n"
                     << "[experiment]\nduration = 4.0\n[trajectory]\ntype = \"step\"\n"
                     << "[noise]\nenabled = false\n[position_controller]\nk1 = 0.3\n"
                     << "[tune]\ntrain_seed_count = 1\nvalidation_seed_count = 1\n"
                     << "constraints = [\"PEAK_TILT<=0.2\"]\n"
                     << "[[tune.terms]]\nchannel = \"x\"\nmetric = \"RMSE\"\n";
  const std::string tune =
      "tune " + exp.string() + " --controller pid --param position_controller.k1=0.2:0.9 --quiet";
  // Native (COBYLA): on the boundary.
  ASSERT_EQ(run_tune_cmd(tune + " --algorithm LN_COBYLA --budget 12 --out " + (dir_ / "c").string()).rc, 0);
  const std::string best = slurp(dir_ / "c" / "best.toml");
  const auto at = best.find("position_controller.k1 = ");
  ASSERT_NE(at, std::string::npos) << best;
  const double k1 = std::stod(best.substr(at + 25));
  EXPECT_NEAR(k1, 0.52264, 2e-4);
  ASSERT_EQ(
      run_tune_cmd("simulate " + exp.string() + " --controller pid --quiet --timeseries none --params " +
                   (dir_ / "c" / "best.toml").string() + " --out " + (dir_ / "s").string())
          .rc,
      0);
  const double tilt = metric_of(dir_ / "s" / "metrics.csv", "all,PEAK_TILT");
  EXPECT_LE(tilt, 0.2);
  EXPECT_GT(tilt, 0.2 - 1e-6);
  // Penalised (the default DIRECT + BOBYQA, small budget): feasible, below the boundary.
  ASSERT_EQ(run_tune_cmd(tune + " --budget 16 --out " + (dir_ / "d").string()).rc, 0);
  const auto m = nlohmann::json::parse(slurp(dir_ / "d" / "manifest.json"));
  EXPECT_TRUE(m["tune"]["feasible"].get<bool>());
  const double g = m["tune"]["constraints"][0]["train_best"].get<double>();
  EXPECT_LE(g, 0.2);
  EXPECT_GT(g, 0.18);
  EXPECT_LT(m["tune"]["parameters"][0]["best"].get<double>(), 0.52264);
}

TEST_F(ConstraintCli, NothingFeasibleExitsThreeAndSaysSoEverywhere) {
  const fs::path exp = one_seed_experiment(dir_);
  const CommandResult r = run_tune_cmd(
      "tune " + exp.string() + " --controller pid --budget 4 --quiet --constraint 'PEAK_TILT<=1e-6' --out " +
      (dir_ / "t").string());
  EXPECT_EQ(r.rc, 3) << r.err;
  EXPECT_NE(r.err.find("none of the 4 evaluated points met the constraints (PEAK_TILT:all <= 1e-06)"),
            std::string::npos)
      << r.err;
  EXPECT_EQ(slurp(dir_ / "t" / "best.toml").rfind("# NOT FEASIBLE: ", 0), 0u);
  EXPECT_NE(slurp(dir_ / "t" / "report.md").find("**NOT FEASIBLE:**"), std::string::npos);
  const auto m = nlohmann::json::parse(slurp(dir_ / "t" / "manifest.json"));
  EXPECT_FALSE(m["tune"]["feasible"].get<bool>());
}

TEST_F(ConstraintCli, BadConstraintsExitTwoNamingTheTextAndWriteNothing) {
  struct Case {
    std::string args, must;
  };
  const std::vector<Case> cases = {
      {"--constraint PEAK_TILTT\\<=0.3", "--constraint \"PEAK_TILTT<=0.3\": unknown metric"},
      {"--constraint PEAK\\<=0.3", "PEAK needs a channel"},
      {"--constraint SAT\\<0.3", "no <= or >="},
      {"--constraint RISE:x\\<=1",
       "--constraint \"RISE:x<=1\": RISE:x exists for step and hover trajectories only"},
  };
  const fs::path exp = one_seed_experiment(dir_);
  for (const auto& c : cases) {
    const fs::path out = dir_ / "out";
    const CommandResult r = run_tune_cmd(
        "tune " + exp.string() + " --controller pid --budget 2 --quiet --out " + out.string() + " " + c.args);
    EXPECT_EQ(r.rc, 2) << c.args << ": " << r.err;
    EXPECT_NE(r.err.find(c.must), std::string::npos) << c.args << ": " << r.err;
    EXPECT_FALSE(fs::exists(out)) << c.args;
  }
  // The [tune] form names the file and line.
  const fs::path bad = one_seed_experiment(dir_, "constraints = [\"MIN_ALT>=0.5\", \"SAT:q<=0.1\"]\n");
  const CommandResult r =
      run_tune_cmd("tune " + bad.string() + " --controller pid --quiet --out " + (dir_ / "o").string());
  EXPECT_EQ(r.rc, 2) << r.err;
  EXPECT_NE(r.err.find("one.toml:7"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("tune.constraints \"SAT:q<=0.1\": unknown channel"), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(dir_ / "o"));
}

}  // namespace quadtune::constraint_tests

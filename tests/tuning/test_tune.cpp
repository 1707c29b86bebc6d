// Tuning: the objective and its divergence penalty, aggregation, parameter resolution, a real
// tuning run lowering a cost on held-out scenarios, and the `tune` command end to end
// (determinism across threads and runs, bad input, SIGINT, best.toml replayed by simulate).
#include <cmath>
#include <csignal>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <thread>

#include <sys/wait.h>
#include <unistd.h>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "experiments/io/config.h"
#include "experiments/workflows/settings.h"
#include "tuning/tune.h"

#include "tests/scenarios.h"
#include "tests/support.h"

namespace quadtune {
namespace {

namespace fs = std::filesystem;
using namespace quadtune::test_support;
const fs::path kSource = QUADTUNE_SOURCE_DIR;
const std::string kConical = (kSource / "experiments" / "conical.toml").string();

using CmdResult = CommandResult;
CmdResult run(const std::string& args) {
  return run_shell(std::string(QUADTUNE_BIN) + " " + args,
                   fs::temp_directory_path() / ("qt_tune_out_" + std::to_string(::getpid())));
}

using TempDir = TempDirTest;

Scenario hover(double duration) { return test_support::hover_scenario(duration); }

TEST(Objective, ADivergedFlightCostsMoreThanAnyCompletedOneAndLessTheLongerItFlew) {
  const Scenario s = hover(10.0);
  const ObjectiveOptions o;
  const double b = divergence_penalty_scale(s, o);
  // The worst completed flight: every metric at its bound (position error 10 m, ...).
  RunResult worst;
  for (int c = 0; c < kNumChannels; ++c) {
    const double e = c <= kChZ     ? s.divergence.max_position_error_m
                     : c == kChPsi ? s.divergence.max_yaw_error_rad
                                   : s.limits.tilt_max_rad + s.divergence.max_tilt_rad;
    worst.metrics.channel[c].rmse = e;
  }
  EXPECT_LE(flight_cost(s, worst, o), b);
  RunResult early, late;
  early.status = late.status = RunStatus::kDiverged;
  early.t_end = 1.0;
  late.t_end = 9.0;
  early.metrics = late.metrics = Metrics::undefined(0);
  const double ce = flight_cost(s, early, o), cl = flight_cost(s, late, o);
  EXPECT_GT(cl, flight_cost(s, worst, o));
  EXPECT_GT(ce, cl);
  EXPECT_DOUBLE_EQ(ce, b * (2.0 - 0.1));
  EXPECT_DOUBLE_EQ(cl, b * (2.0 - 0.9));
  EXPECT_DOUBLE_EQ(invalid_candidate_cost(s, o), 2.0 * b);
  EXPECT_TRUE(std::isfinite(ce));
}

TEST(Objective, AggregatesByMeanMeanStdCvarAndMax) {
  const std::vector<double> c = {1.0, 2.0, 3.0, 4.0};
  ObjectiveOptions o;
  EXPECT_DOUBLE_EQ(aggregate(c, o), 2.5);
  o.aggregation = Aggregation::kMeanStd;
  o.std_weight = 2.0;
  EXPECT_DOUBLE_EQ(aggregate(c, o), 2.5 + 2.0 * std::sqrt(5.0 / 3.0));
  o.aggregation = Aggregation::kCvar;
  o.cvar_level = 0.5;  // the worst half
  EXPECT_DOUBLE_EQ(aggregate(c, o), 3.5);
  o.cvar_level = 0.9;  // ceil(0.1 * 4) = 1: the worst one
  EXPECT_DOUBLE_EQ(aggregate(c, o), 4.0);
  o.aggregation = Aggregation::kMax;
  EXPECT_DOUBLE_EQ(aggregate(c, o), 4.0);
}

TEST(Objective, FlightCostIsTheWeightedSumOfTheChosenMetrics) {
  const Scenario s = hover(2.0);
  const RunResult r = simulate(s);
  ASSERT_EQ(r.status, RunStatus::kOk);
  ObjectiveOptions o;
  o.terms = {{kChZ, 3, 2.0}, {kChPhi, 6, 0.5}};  // 2 ISE(z) + 0.5 IAC(phi)
  EXPECT_DOUBLE_EQ(flight_cost(s, r, o),
                   2.0 * r.metrics.channel[kChZ].ise + 0.5 * r.metrics.channel[kChPhi].iac);
  o.terms = {{kChX, 6, 1.0}};
  std::string err;
  EXPECT_FALSE(o.IsValid(&err));
  EXPECT_NE(err.find("IAC"), std::string::npos) << err;
}

TEST(Parameters, SpacesAndExplicitKeysResolveWithTheirBoundsAndRefuseWhatCannotBeTuned) {
  const Scenario base = load_checked_experiment(kConical).scenario;
  TuneSettings t;
  t.spaces = {"position"};
  auto p = resolve_parameters(t, ControllerKind::kPid, base);
  ASSERT_EQ(p.size(), 6u);
  EXPECT_EQ(p[4].key.name(), "position_controller.k5");
  EXPECT_EQ(p[4].start, base.position_gains.k5);
  EXPECT_TRUE(p[4].log);
  t.spaces = {"fel+pid"};
  EXPECT_EQ(resolve_parameters(t, ControllerKind::kFel, base).size(), 14u);
  t.spaces.clear();
  EXPECT_EQ(resolve_parameters(t, ControllerKind::kFuzzyPid, base).size(),
            18u);  // the controller's own space
  auto refuse = [&](ParamSetting s, const std::string& must) {
    TuneSettings u;
    u.params = {s};
    try {
      resolve_parameters(u, ControllerKind::kPid, base);
      ADD_FAILURE() << "accepted " << s.key;
    } catch (const std::invalid_argument& e) {
      EXPECT_NE(std::string(e.what()).find(must), std::string::npos) << e.what();
    }
  };
  refuse({"plant.masss", {}, {}, {}, {}, "--param"}, "plant.masss");
  refuse({"experiment.seed", 1.0, 5.0, {}, {}, "--param"}, "not tunable");
  refuse({"noise.position_std", {}, {}, {}, {}, "--param"}, "LO:HI");
  refuse({"attitude.pid.phi.kp", 0.5, 0.1, {}, {}, "--param"}, "LO < HI");
  refuse({"attitude.pid.phi.ki", 0.0, 0.1, {}, true, "--param"}, "LO > 0");
  refuse({"attitude.pid.phi.kp", 0.1, 0.5, {}, {}, "--param"}, "outside the bounds");
  refuse({"plant.mass", -1.0, 1.0, {}, {}, "--param"}, "allowed values");
  TuneSettings overlap;
  overlap.validation_seed_first = 110;
  std::string err;
  EXPECT_FALSE(overlap.IsValid(&err));
  EXPECT_NE(err.find("overlap"), std::string::npos) << err;
}

// Tuning k5, k6 on a step in altitude lowers the z ISE against weak starting gains, on the
// training set and on the held-out validation set.
TEST(Tuning, TuningTheAltitudeGainsLowersTheZIseOnHeldOutSeeds) {
  Scenario s = hover(6.0);
  s.trajectory_spec.type = TrajectoryType::kStep;
  s.trajectory_spec.step.from = {0, 0, 2};
  s.trajectory_spec.step.to = {0, 0, 3};
  s.trajectory = make_trajectory(s.trajectory_spec);
  s.initial_state.segment<3>(kX) = s.trajectory_spec.step.from;
  s.disturbances_enabled = false;
  s.weight_change.enabled = false;
  s.position_gains.k5 = s.position_gains.k6 = 0.4;
  TuneSettings t;
  t.params = {{"position_controller.k5", {}, {}, {}, {}, "test"},
              {"position_controller.k6", {}, {}, {}, {}, "test"}};
  TuneProblem p;
  p.params = resolve_parameters(t, ControllerKind::kPid, s);
  p.training = scenario_set({s}, 101, 4, {1.0});
  p.validation = scenario_set({s}, 201, 8, {1.0});
  p.objective.terms = {{kChZ, 3, 1.0}};  // ISE(z)
  p.search.algorithm = "LN_BOBYQA";
  p.search.budget = 40;
  p.search.evaluate_start = true;
  p.threads = 2;
  long calls = 0;
  const TuneResult r = run_tuning(p, [&](const EvaluationRecord&) { ++calls; });
  EXPECT_EQ(calls, r.search.evaluations);
  EXPECT_LE(r.search.evaluations, 40);
  EXPECT_LT(r.train_best.cost, 0.8 * r.train_start.cost);
  EXPECT_LT(r.validation_best.cost, 0.8 * r.validation_start.cost);
  EXPECT_LT(r.validation_best.mean_metrics[kChZ][3], r.validation_start.mean_metrics[kChZ][3]);
  EXPECT_EQ(r.validation_best.n_diverged, 0);
}

// The replay of tune --resume (run_tuning's `replay`): a record answers the evaluations that ask
// for its points bit for bit and flies nothing for them; a point one ulp off is flown, and so is
// everything after it; either way the sequence, the costs and the new bests' validation costs are
// those of the search without a record.
TEST(Tuning, AReplayedRecordAnswersTheSearchUpToItsFirstMismatch) {
  Scenario s = hover(1.0);
  s.disturbances_enabled = false;
  TuneSettings t;
  t.params = {{"position_controller.k5", {}, {}, {}, {}, "test"},
              {"position_controller.k6", {}, {}, {}, {}, "test"}};
  TuneProblem p;
  p.params = resolve_parameters(t, ControllerKind::kPid, s);
  p.training = scenario_set({s}, 101, 1, {1.0});
  p.validation = scenario_set({s}, 201, 2, {1.0});
  p.objective.terms = {{kChZ, 0, 1.0}, {kChX, 0, 1.0}};
  p.search.algorithm = "LN_BOBYQA";
  p.search.budget = 10;
  p.search.evaluate_start = true;
  p.validate_bests = true;
  std::vector<RecordedEvaluation> record;
  long replayed = 0;
  const TuneObserver keep = [&](const TuneEvaluation& e) {
    record.push_back({{e.search.x.begin(), e.search.x.end()},
                      e.search.eval,
                      {e.terms.begin(), e.terms.end()},
                      e.validation_cost});
    replayed += e.replayed;
  };
  const TuneResult first = run_tuning(p, keep, {});
  ASSERT_EQ(record.size(), 10u);
  EXPECT_EQ(replayed, 0);
  ASSERT_GE(first.bests.size(), 2u);
  EXPECT_EQ(first.bests.front().validation_cost, first.validation_start.cost);
  EXPECT_EQ(first.validation_flights, static_cast<long>(2 * first.bests.size()));
  for (const auto& b : first.bests) EXPECT_TRUE(record[static_cast<std::size_t>(b.index)].validation_cost);
  auto again = [&](const std::vector<RecordedEvaluation> r) {  // a copy: `record` is refilled
    const std::vector<RecordedEvaluation> before = record;
    record.clear();
    replayed = 0;
    const TuneResult out = run_tuning(p, keep, r);
    EXPECT_EQ(out.replayed, replayed);
    EXPECT_EQ(record.size(), before.size());
    for (std::size_t k = 0; k < std::min(record.size(), before.size()); ++k) {
      EXPECT_EQ(record[k].x, before[k].x) << k;
      EXPECT_EQ(record[k].eval.cost, before[k].eval.cost) << k;
      EXPECT_EQ(record[k].terms, before[k].terms) << k;
      EXPECT_EQ(record[k].validation_cost, before[k].validation_cost) << k;
    }
    EXPECT_EQ(out.best, first.best);
    return out;
  };
  EXPECT_EQ(again(record).replayed, 10);
  // Evaluation 5 recorded one ulp off: answered up to it, flown from it on.
  std::vector<RecordedEvaluation> off = record;
  off[4].x[1] = std::nextafter(off[4].x[1], 1e9);
  EXPECT_EQ(again(off).replayed, 4);
}

// --- the command ------------------------------------------------------------------------------

const std::string kShort = " --set experiment.duration=3";

TEST_F(TempDir, HistoryIsIdenticalForOneAndTwoThreadsAndForTwoRuns) {
  const std::string base = "tune " + kConical + " --controller pid --budget 6 --seed 3 --quiet" + kShort;
  ASSERT_EQ(run(base + " --threads 1 --out " + (dir_ / "a").string()).rc, 0);
  ASSERT_EQ(run(base + " --threads 2 --out " + (dir_ / "b").string()).rc, 0);
  ASSERT_EQ(run(base + " --threads 2 --out " + (dir_ / "c").string()).rc, 0);
  for (const char* f : {"history.csv", "best.toml"}) {
    EXPECT_EQ(slurp(dir_ / "a" / f), slurp(dir_ / "b" / f)) << f;
    EXPECT_EQ(slurp(dir_ / "b" / f), slurp(dir_ / "c" / f)) << f;
  }
  // history.csv: header, one row per evaluation, the parameter columns named by their keys.
  std::istringstream h(slurp(dir_ / "a" / "history.csv"));
  std::string line;
  std::getline(h, line);
  EXPECT_EQ(line.rfind("evaluation,stage,attitude.pid.phi.kp,", 0), 0u) << line;
  EXPECT_NE(line.find(",cost,best_cost,n_diverged"), std::string::npos) << line;
  int rows = 0;
  while (std::getline(h, line)) ++rows;
  EXPECT_EQ(rows, 6);
  for (const char* f : {"report.md", "manifest.json", "convergence.png"})
    EXPECT_TRUE(fs::exists(dir_ / "a" / f)) << f;
  const auto m = nlohmann::json::parse(slurp(dir_ / "a" / "manifest.json"));
  EXPECT_EQ(m["tune"]["evaluations"], 6);
  EXPECT_EQ(m["tune"]["algorithm"], "GN_DIRECT_L");
  EXPECT_FALSE(m["tune"]["interrupted"].get<bool>());
  EXPECT_TRUE(m["sha256"].contains("history.csv"));
}

TEST_F(TempDir, BestTomlReplayedBySimulateReproducesTheTunersCost) {
  // One training scenario (seed 101), the default objective: the best cost is the sum of the six
  // RMSEs of that one flight, which `simulate --seed 101 --params best.toml` must give exactly.
  const fs::path exp = dir_ / "one.toml";
  std::ofstream(exp)
      << "extends = \"" << kConical
      << "\"\n[experiment]\nduration = 3.0\n[tune]\ntrain_seed_count = 1\nvalidation_seed_count = 2\n";
  ASSERT_EQ(
      run("tune " + exp.string() + " --controller pid --budget 5 --quiet --out " + (dir_ / "t").string()).rc,
      0);
  const auto m = nlohmann::json::parse(slurp(dir_ / "t" / "manifest.json"));
  const double best = m["tune"]["train_best"]["cost"].get<double>();
  const CmdResult s = run("simulate " + exp.string() + " --controller pid --seed 101 --quiet --params " +
                          (dir_ / "t" / "best.toml").string() + " --out " + (dir_ / "s").string());
  ASSERT_EQ(s.rc, 0) << s.err;
  std::istringstream in(slurp(dir_ / "s" / "metrics.csv"));
  std::string line;
  double sum = 0.0;
  std::getline(in, line);
  while (std::getline(in, line))
    if (line.find(",RMSE,") != std::string::npos) sum += std::stod(line.substr(line.rfind(',') + 1));
  EXPECT_NEAR(sum, best, 1e-12 * best);
}

TEST_F(TempDir, BadInputExitsTwoNamingTheProblemAndWritesNothing) {
  struct Case {
    std::string args, must;
  };
  const std::vector<Case> cases = {
      {"--param plant.masss=0:1", "plant.masss"},
      {"--param experiment.name=0:1", "experiment.name"},
      {"--param attitude.pid.phi.kp=0.5:0.1", "LO < HI"},
      {"--param attitude.pid.phi.ki=0:0.1:log", "LO > 0"},
      {"--param attitude.pid.phi.kp=0.1:0.5", "outside the bounds"},
      {"--param attitude.pid.phi.kp=abc:1", "finite number"},
      {"--param attitude.pid.phi.kp", "KEY=LO:HI"},
      {"--algorithm GN_NOPE", "GN_NOPE"},
      {"--algorithm LD_LBFGS", "LD_LBFGS"},
      {"--budget 0", "--budget"},
      {"--space nothing", "nothing"},
      {"--set plant.mass=-1", "plant.mass"},
  };
  for (const auto& c : cases) {
    const fs::path out = dir_ / "out";
    const CmdResult r =
        run("tune " + kConical + " --controller pid --quiet --out " + out.string() + " " + c.args + kShort);
    EXPECT_EQ(r.rc, 2) << c.args << ": " << r.err;
    EXPECT_NE(r.err.find(c.must), std::string::npos) << c.args << ": " << r.err;
    EXPECT_FALSE(fs::exists(out)) << c.args;
  }
  // Overlapping training and validation seeds, an empty scenario set, from the [tune] section.
  const fs::path exp = dir_ / "bad.toml";
  std::ofstream(exp) << "extends = \"" << kConical << "\"\n[tune]\nvalidation_seed_first = 110\n";
  CmdResult r = run("tune " + exp.string() + " --controller pid --quiet --out " + (dir_ / "o").string());
  EXPECT_EQ(r.rc, 2);
  EXPECT_NE(r.err.find("overlap"), std::string::npos) << r.err;
  std::ofstream(exp) << "extends = \"" << kConical << "\"\n[tune]\nmass_factors = []\n";
  r = run("tune " + exp.string() + " --controller pid --quiet --out " + (dir_ / "o").string());
  EXPECT_EQ(r.rc, 2);
  EXPECT_NE(r.err.find("mass_factors"), std::string::npos) << r.err;
  std::ofstream(exp) << "extends = \"" << kConical << "\"\n[tune]\nbudgett = 3\n";
  r = run("tune " + exp.string() + " --controller pid --quiet --out " + (dir_ / "o").string());
  EXPECT_EQ(r.rc, 2);
  EXPECT_NE(r.err.find("tune.budgett"), std::string::npos) << r.err;
}

TEST_F(TempDir, SigintStopsTheSearchAndLeavesCompleteFilesMarkedInterrupted) {
  const fs::path out = dir_ / "int";
  const pid_t pid = ::fork();
  if (pid == 0) {
    const std::string bin = QUADTUNE_BIN;
    const std::string o = out.string();
    ::execl(bin.c_str(), bin.c_str(), "tune", kConical.c_str(), "--controller", "pid", "--budget", "100000",
            "--quiet", "--threads", "2", "--set", "experiment.duration=3", "--out", o.c_str(),
            static_cast<char*>(nullptr));
    ::_exit(127);
  }
  std::this_thread::sleep_for(std::chrono::milliseconds(2500));
  ::kill(pid, SIGINT);
  int st = 0;
  ::waitpid(pid, &st, 0);
  ASSERT_TRUE(WIFEXITED(st));
  EXPECT_EQ(WEXITSTATUS(st), 130);
  ASSERT_TRUE(fs::exists(out / "manifest.json"));
  const auto m = nlohmann::json::parse(slurp(out / "manifest.json"));
  EXPECT_TRUE(m["tune"]["interrupted"].get<bool>());
  EXPECT_EQ(m["status"], "interrupted");
  EXPECT_LT(m["tune"]["evaluations"].get<long>(), 100000);
  EXPECT_GE(m["tune"]["evaluations"].get<long>(), 1);
  for (const char* f : {"history.csv", "best.toml", "report.md"}) EXPECT_TRUE(fs::exists(out / f)) << f;
  EXPECT_NE(slurp(out / "report.md").find("Interrupted"), std::string::npos);
}

}  // namespace
}  // namespace quadtune

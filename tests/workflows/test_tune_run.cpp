// The tune run's files (experiments/workflows/tune_run.h, docs/outputs.md "tune") from hand-built
// results, no search: history.csv's header and rows (1-based evaluation, shortest round-trip
// numbers), best.toml (comments with the command minus --threads/--out/--quiet, the costs and the
// seeds; each tuned key once, a vector key whole) read back as an override file, and the
// convergence script's columns.
#include <filesystem>
#include <fstream>
#include <limits>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "experiments/io/config.h"
#include "experiments/workflows/tune_run.h"
#include "sim/keys.h"
#include "tests/support.h"

namespace quadtune {
namespace {

namespace fs = std::filesystem;
using test_support::lines;
const fs::path kConical = fs::path(QUADTUNE_SOURCE_DIR) / "experiments" / "conical.toml";

// k5 on a linear scale; elements 0 and 2 of FEL's learning rate on a log scale.
std::vector<TuneParameter> three_params() {
  return {{parse_key_ref("position_controller.k5"), 0.5, 4.0, 2.0, false},
          {parse_key_ref("attitude.fel.learning_rate[0]"), 1e-4, 1.0, 0.01, true},
          {parse_key_ref("attitude.fel.learning_rate[2]"), 1e-4, 1.0, 0.01, true}};
}

TEST(TuneRunHistory, TheHeaderNamesEveryParameterBetweenStageAndCost) {
  EXPECT_EQ(history_header(three_params()),
            "evaluation,stage,position_controller.k5,attitude.fel.learning_rate[0],attitude.fel.learning_"
            "rate[2],cost,best_cost,"
            "n_diverged\n");
  EXPECT_EQ(history_header({}), "evaluation,stage,cost,best_cost,n_diverged\n");
}

TEST(TuneRunHistory, RowsAreOneBasedWithShortestRoundTripNumbers) {
  std::string out;
  Evaluation first;
  first.cost = 0.1;
  const std::vector<double> x1 = {2.0, 0.01, 1.0 / 3.0};
  append_history_row(out, EvaluationRecord{0, "GN_DIRECT_L", x1, first, 0.1});
  Evaluation diverged;
  diverged.cost = std::numeric_limits<double>::infinity();
  diverged.n_diverged = 16;
  const std::vector<double> x2 = {1e-300, 2.5e-5, 1.0};
  append_history_row(out, EvaluationRecord{41, "LN_BOBYQA", x2, diverged, 0.1});
  EXPECT_EQ(out,
            "1,GN_DIRECT_L,2,0.01,0.3333333333333333,0.1,0.1,0\n"
            "42,LN_BOBYQA,1e-300,2.5e-05,1,inf,0.1,16\n");
  // As many fields as the header has columns.
  for (const auto& l : lines(out)) EXPECT_EQ(test_support::split(l).size(), 8u) << l;
}

TEST(TuneRunHistory, TheConvergenceScriptPlotsTheCostAndBestCostColumns) {
  // 3 parameters: evaluation=1, stage=2, parameters 3..5, cost=6, best_cost=7.
  const std::string script = convergence_plot_script(three_params());
  EXPECT_NE(script.find("using 1:6 "), std::string::npos) << script;
  EXPECT_NE(script.find("using 1:7 "), std::string::npos) << script;
  EXPECT_NE(script.find("convergence.png"), std::string::npos) << script;
}

// The warning of a best point that is worse on the held-out scenarios than the start (issue 15,
// item 6): only then, naming both validation costs and both training costs; equal is no warning.
TEST(TuneRunValidation, AWorseValidationCostThanTheStartsIsAWarningAndOnlyThen) {
  TuneResult r;
  r.train_start.cost = 2.0;
  r.train_best.cost = 0.5;
  r.validation_start.cost = 1.0;
  r.validation_best.cost = 1.25;
  const std::string w = validation_warning(r);
  EXPECT_NE(w.find("validation cost (1.25) is worse than the start's (1)"), std::string::npos) << w;
  EXPECT_NE(w.find("from 2 to 0.5"), std::string::npos) << w;
  r.validation_best.cost = 1.0;
  EXPECT_EQ(validation_warning(r), "");
  r.validation_best.cost = 0.75;
  EXPECT_EQ(validation_warning(r), "");
  TuneSetup s;
  s.experiments = {load_experiment(kConical)};
  r.validation_best.cost = 1.25;
  EXPECT_NE(
      tune_report(s, r, "quadtune tune x", false, "").find("**Warning:** the best point's validation cost"),
      std::string::npos);
  EXPECT_TRUE(tune_manifest(s, r, false)["tune"]["validation_worse"].get<bool>());
  r.validation_best.cost = 0.75;
  EXPECT_EQ(tune_report(s, r, "quadtune tune x", false, "").find("**Warning:**"), std::string::npos);
  EXPECT_FALSE(tune_manifest(s, r, false)["tune"]["validation_worse"].get<bool>());
}

class TuneRunBest : public test_support::TempDirTest {};

TEST_F(TuneRunBest, BestTomlHoldsTheCostsOnceEachKeyAndReadsBackAsAnOverrideFile) {
  TuneSetup s;
  s.controller = ControllerKind::kFel;
  s.experiments = {load_experiment(kConical)};
  s.problem.params = three_params();
  s.settings.train_seed_first = 101;
  s.settings.train_seed_count = 4;
  s.settings.validation_seed_first = 201;
  s.settings.validation_seed_count = 8;
  TuneResult r;
  r.start = {2.0, 0.01, 0.01};
  r.best = {2.75, 0.125, 0.5};
  r.train_start.cost = 3.5;
  r.train_best.cost = 1.25;
  r.train_best.costs.assign(4, 1.25);
  r.validation_start.cost = 4.0;
  r.validation_best.cost = 1.5;
  r.validation_best.costs.assign(8, 1.5);
  r.search.evaluations = 60;
  r.search.stop_reason = "budget";
  const std::string lr1 =
      format_value(s.experiments.front().scenario, *parse_key_ref("attitude.fel.learning_rate[0]").spec);
  const std::string toml = best_toml(
      s, r, "quadtune tune conical.toml --controller fel --threads 2 --out results/x --quiet --budget 60");
  const std::vector<std::string> l = lines(toml);
  ASSERT_EQ(l.size(), 8u) << toml;
  EXPECT_EQ(l[1], "# command: quadtune tune conical.toml --controller fel --budget 60");
  EXPECT_EQ(l[2], "# controller: fel; objective: " + s.problem.objective.describe());
  EXPECT_EQ(l[3], "# training cost (4 scenarios, seeds 101..104): start 3.5, best 1.25");
  EXPECT_EQ(l[4], "# validation cost (8 scenarios, seeds 201..208): start 4, best 1.5");
  EXPECT_EQ(l[5], "# evaluations: 60, stop: budget");
  EXPECT_EQ(l[6], "position_controller.k5 = 2.75");
  // The vector key once and whole: element 1 keeps the experiment's value.
  EXPECT_EQ(l[7].rfind("attitude.fel.learning_rate = [0.125, ", 0), 0u) << l[7];
  EXPECT_EQ(l[7].substr(l[7].size() - 6), ", 0.5]") << l[7];
  EXPECT_NE(lr1, l[7].substr(l[7].find('=') + 2)) << "the experiment's learning rates differ from the best";
  // Laid over the experiment, best.toml gives exactly the best parameters.
  const fs::path best = write("best.toml", toml);
  const Scenario replay = load_experiment(kConical, {}, {best}).scenario;
  const std::vector<TuneParameter> p = three_params();
  EXPECT_EQ(get_number(replay, p[0].key), 2.75);
  EXPECT_EQ(get_number(replay, p[1].key), 0.125);
  EXPECT_EQ(get_number(replay, p[2].key), 0.5);
  EXPECT_EQ(get_number(replay, parse_key_ref("attitude.fel.learning_rate[1]")),
            get_number(s.experiments.front().scenario, parse_key_ref("attitude.fel.learning_rate[1]")));
  // Deterministic: no date, no wall time; the same bytes for another --threads and --out.
  EXPECT_EQ(
      best_toml(s, r, "quadtune tune conical.toml --controller fel --budget 60 --out=elsewhere --threads=8"),
      toml);
}

}  // namespace
}  // namespace quadtune

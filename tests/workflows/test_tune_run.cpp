// The tune run's files (experiments/workflows/tune_run.h, docs/outputs.md "tune") from hand-built
// results, no search: history.csv's header and rows (1-based evaluation, shortest round-trip
// numbers), best.toml (comments with the command minus --threads/--out/--quiet, the costs and the
// seeds; each tuned key once, a vector key whole) read back as an override file, and the
// convergence script's columns.
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "experiments/io/config.h"
#include "experiments/io/config_error.h"
#include "experiments/workflows/settings.h"
#include "experiments/workflows/tune_record.h"
#include "experiments/workflows/tune_run.h"
#include "sim/keys.h"
#include "tests/support.h"

namespace quadtune {
namespace {

namespace fs = std::filesystem;
using test_support::lines;
using test_support::kConical;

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
  // With constraints, after the term columns and validation_cost; one metric twice gets "#2".
  ObjectiveOptions o;
  o.terms = {{kChPhi, 0, 1.0}};
  const std::vector<Constraint> c = {parse_constraint("PEAK_TILT<=0.3", "--constraint"),
                                     parse_constraint("PEAK_TILT>=0.01", "--constraint")};
  EXPECT_EQ(history_header({}, o, c),
            "evaluation,stage,cost,best_cost,n_diverged,term:RMSE:phi,validation_cost,violation:PEAK_TILT:all,"
            "violation:PEAK_TILT:all#2,feasible\n");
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

// The extension columns (issue 15, item 6): a term column per objective term after n_diverged
// (a term given twice numbered), then validation_cost, empty on a row that is not a new best.
TEST(TuneRunHistory, TermAndValidationColumnsFollowTheOriginalOnes) {
  ObjectiveOptions o;
  o.terms = {{kChX, 0, 1.0}, {kChPsi, 3, 2.0}, {kChX, 0, 0.5}};
  EXPECT_EQ(history_header(three_params(), o),
            "evaluation,stage,position_controller.k5,attitude.fel.learning_rate[0],attitude.fel.learning_"
            "rate[2],cost,best_cost,n_diverged,term:RMSE:x,term:ISE:psi,term:RMSE:x#2,validation_cost\n");
  Evaluation e;
  e.cost = 0.75;
  const std::vector<double> x = {2.0, 0.01, 0.5}, terms = {0.25, 0.375, 0.125};
  const EvaluationRecord rec{4, "LN_BOBYQA", x, e, 0.5, false};
  std::string out, timing = timing_header();
  append_history_row(out, TuneEvaluation{rec, terms, std::nullopt, false, 0.5, 0.0});
  const EvaluationRecord best{5, "LN_BOBYQA", x, e, 0.75, true};
  append_history_row(out, TuneEvaluation{best, terms, 1.5, true, 0.0, 0.0});
  EXPECT_EQ(out,
            "5,LN_BOBYQA,2,0.01,0.5,0.75,0.5,0,0.25,0.375,0.125,\n"
            "6,LN_BOBYQA,2,0.01,0.5,0.75,0.75,0,0.25,0.375,0.125,1.5\n");
  append_timing_row(timing, TuneEvaluation{rec, terms, std::nullopt, false, 0.5, 0.25});
  append_timing_row(timing, TuneEvaluation{best, terms, 1.5, true, 0.0, 0.0});
  EXPECT_EQ(timing, "evaluation,wall_seconds,validation_seconds,replayed\n5,0.5,0.25,0\n6,0,0,1\n");
}

// The resume record holds every double bit for bit (hex floats: the awkward ones too), checks
// each line, drops a last line a kill cut short only where that may happen (a checkpoint), and
// refuses an altered line or a foreign header naming the file and the line.
TEST(TuneRunRecord, LinesRoundTripBitExactAndAlteredOnesAreRefused) {
  const double tiny = std::numeric_limits<double>::denorm_min();
  const std::vector<double> x = {1.0 / 3.0, -0.0, tiny};
  const std::vector<double> terms = {0.1, std::numeric_limits<double>::infinity()};
  Evaluation e;
  e.cost = std::nextafter(0.3, 1.0);
  e.n_diverged = 2;
  e.residuals = {1e-300, -2.5};
  const std::string sha(64, 'a');
  std::string text = record_header(sha);
  text +=
      record_line(TuneEvaluation{EvaluationRecord{0, "start", x, e, e.cost, true}, terms, 0.7, false}, true);
  text +=
      record_line(TuneEvaluation{EvaluationRecord{1, "ceres", x, e, e.cost, false}, terms, {}, false}, true);
  const auto r = parse_record(text, sha, 3, 2, true, "rec.txt", false);
  ASSERT_EQ(r.size(), 2u);
  for (std::size_t j = 0; j < 3; ++j) EXPECT_EQ(std::memcmp(&r[0].x[j], &x[j], sizeof(double)), 0) << j;
  EXPECT_EQ(r[0].eval.cost, e.cost);
  EXPECT_EQ(r[0].eval.n_diverged, 2);
  EXPECT_EQ(r[0].eval.residuals, e.residuals);
  EXPECT_EQ(r[0].terms, terms);
  EXPECT_EQ(r[0].validation_cost, 0.7);
  EXPECT_FALSE(r[1].validation_cost.has_value());
  // Cut short: dropped in a checkpoint, refused in a result.
  const std::string torn = text.substr(0, text.size() - 9);
  std::size_t complete = 0;
  EXPECT_EQ(parse_record(torn, sha, 3, 2, true, "rec.txt", true, &complete).size(), 1u);
  EXPECT_EQ(complete, text.find('\n', record_header(sha).size()) + 1);
  EXPECT_THROW(parse_record(torn, sha, 3, 2, true, "rec.txt", false), ConfigError);
  // One digit of the first line changed: its check fails; refused even in a checkpoint.
  std::string altered = text;
  altered[record_header(sha).size() + 3] ^= 1;
  try {
    parse_record(altered, sha, 3, 2, true, "rec.txt", true);
    ADD_FAILURE() << "an altered line was read";
  } catch (const ConfigError& err) {
    EXPECT_NE(std::string(err.what()).find("rec.txt: line 2: its check does not match"), std::string::npos)
        << err.what();
  }
  EXPECT_THROW(parse_record(text, std::string(64, 'b'), 3, 2, true, "rec.txt", false), ConfigError);
  EXPECT_THROW(parse_record(text, sha, 4, 2, true, "rec.txt", false), ConfigError);  // another space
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
  // The start itself, mapped through the search's box: worse in the last bits only, no warning.
  r.validation_best.cost = std::nextafter(std::nextafter(1.0, 2.0), 2.0);
  EXPECT_EQ(validation_warning(r), "");
  r.validation_best.cost = 1.0 + 1e-6;
  EXPECT_NE(validation_warning(r), "");
  // A best that costs more on training than the start (bought for feasibility under constraints)
  // is no overfitting.
  r.train_best.cost = 2.5;
  EXPECT_EQ(validation_warning(r), "");
  r.train_best.cost = 0.5;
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

// With every new best scored on validation, the warning also names the one that did best there
// (1-based evaluation, its training cost), unless that is the final best.
TEST(TuneRunValidation, TheWarningNamesTheNewBestWithTheLowestValidationCost) {
  TuneResult r;
  r.train_start.cost = 2.0;
  r.train_best.cost = 0.5;
  r.validation_start.cost = 1.0;
  r.validation_best.cost = 1.25;
  r.bests = {{0, 2.0, 1.0}, {3, 1.5, 0.875}, {7, 0.5, 1.25}};
  const std::string w = validation_warning(r);
  EXPECT_NE(w.find("is worse than the start's (1)"), std::string::npos) << w;
  EXPECT_NE(w.find("Of the 3 new bests scored on the validation scenarios, evaluation 4 (training cost 1.5) "
                   "had the lowest validation cost, 0.875"),
            std::string::npos)
      << w;
  r.bests[1].validation_cost = 1.5;  // the start did best on validation: named too
  EXPECT_NE(validation_warning(r).find("evaluation 1 (training cost 2)"), std::string::npos);
  r.bests = {{0, 2.0, 1.0}, {7, 0.5, 1.25}};
  r.bests[0].validation_cost = 1.25;  // the final best ties: nothing more to say
  EXPECT_EQ(validation_warning(r).find("Of the"), std::string::npos);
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

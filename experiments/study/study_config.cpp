// paper.toml, the study's configuration: load_study_config (experiments/study/reproduce.h).
#include <cmath>

#include <toml++/toml.h>

#include "experiments/io/toml_guard.h"
#include "experiments/io/toml_section.h"
#include "experiments/study/study_internal.h"
#include "tuning/search.h"

namespace quadtune {
namespace fs = std::filesystem;
namespace {

using study_detail::kTableChannels;
using study_detail::num;

// paper.toml is read like an experiment file (experiments/toml_section.h): unknown keys and bad
// values are "file:line: key: found X, expected Y".
using toml_section::Section;

const auto kPositive = [](double v) { return v > 0.0; };
const auto kNonNegative = [](double v) { return v >= 0.0; };
const auto kAny = [](double) { return true; };
constexpr long kMaxCount = 1000000;
// The study's verify tables: at most the campaign's bounds (verification/campaign.h); at least 2
// runs, because every table cell is a mean with an interval.
constexpr long kMinStudyRuns = 2;
constexpr long kMaxSeed = 4000000000000000000L;

StudySettings read_study(Section r, StudySettings d, const fs::path& dir, bool allow_files) {
  if (allow_files) {
    std::vector<std::string> files;
    for (const auto& p : d.experiments) files.push_back(p.string());
    files = r.texts("experiments", files);
    d.experiments.clear();
    for (const auto& f : files) d.experiments.push_back(dir / f);
    d.position_experiment = dir / r.text("position_experiment", d.position_experiment.string());
  }
  d.confidence = r.number("confidence", d.confidence,
                          {[](double v) { return v > 0.0 && v < 1.0; }, "a number in (0, 1)"});
  d.bootstrap_resamples =
      static_cast<int>(r.integer("bootstrap_resamples", d.bootstrap_resamples, 100, 1000000));
  d.bootstrap_seed = static_cast<std::uint64_t>(
      r.integer("bootstrap_seed", static_cast<long>(d.bootstrap_seed), 0, kMaxSeed));
  d.figure_run = r.integer("figure_run", d.figure_run, 0, kMaxCount);
  d.keep_timeseries = r.boolean("keep_timeseries", d.keep_timeseries);
  r.finish();
  return d;
}

StudyTuneSettings read_tune(Section r, StudyTuneSettings d) {
  std::vector<std::string> algorithms = known_algorithms();
  d.algorithm = r.text("algorithm", d.algorithm, algorithms);
  algorithms.push_back("none");
  d.local_algorithm = r.text("local_algorithm", d.local_algorithm, algorithms);
  d.budget = r.integer("budget", d.budget, 1, kMaxCount);
  d.position_budget = r.integer("position_budget", d.position_budget, 1, kMaxCount);
  d.seed = static_cast<std::uint64_t>(r.integer("seed", static_cast<long>(d.seed), 0, kMaxSeed));
  d.train_seed_first = r.integer("train_seed_first", d.train_seed_first, 0, kMaxSeed);
  d.train_seed_count = r.integer("train_seed_count", d.train_seed_count, 1, kMaxCount);
  d.validation_seed_first = r.integer("validation_seed_first", d.validation_seed_first, 0, kMaxSeed);
  d.validation_seed_count = r.integer("validation_seed_count", d.validation_seed_count, 1, kMaxCount);
  d.mass_factors =
      r.numbers("mass_factors", d.mass_factors, {kPositive, "numbers > 0 (true mass / nominal)"});
  d.fuzzy_near_pid = r.boolean("fuzzy_near_pid", d.fuzzy_near_pid);
  d.fuzzy_start_spread = r.number("fuzzy_start_spread", d.fuzzy_start_spread,
                                  {[](double v) { return v > 0.0 && v < 0.5; }, "a number in (0, 0.5)"});
  d.fuzzy_box = r.number("fuzzy_box", d.fuzzy_box,
                         {[](double v) { return v > 1.0 && std::isfinite(v); }, "a finite number > 1"});
  r.finish();
  return d;
}

StudyVerifySettings read_verify(Section r, StudyVerifySettings d) {
  d.runs = r.integer("runs", d.runs, kMinStudyRuns, kMaxRuns);
  d.seed = static_cast<std::uint64_t>(r.integer("seed", static_cast<long>(d.seed), 0, kMaxSeed));
  const std::string kind = r.text(
      "mass", d.mass.kind == MassDistribution::Kind::kUniform ? "uniform" : "list", {"list", "uniform"});
  d.mass.kind = kind == "uniform" ? MassDistribution::Kind::kUniform : MassDistribution::Kind::kList;
  d.mass.list = r.numbers("mass_factors", d.mass.list, {kPositive, "numbers > 0 (true mass / nominal)"});
  d.mass.lo = r.number("mass_lo", d.mass.lo, {kPositive, "a number > 0"});
  d.mass.hi = r.number("mass_hi", d.mass.hi, {kPositive, "a number > 0"});
  if (d.mass.kind == MassDistribution::Kind::kUniform && !(d.mass.lo < d.mass.hi))
    r.fail(nullptr, "mass_hi", num(d.mass.hi), "a number > mass_lo (" + num(d.mass.lo) + ")");
  d.batch = r.integer("batch", d.batch, kMinBatch, kMaxBatch);
  r.finish();
  return d;
}

// The counts of `key` (whole numbers in [lo, hi]) as doubles.
std::vector<double> whole_numbers(Section& r, const std::string& key, const std::vector<double>& def, long lo,
                                  long hi) {
  const std::string what = "whole numbers in [" + std::to_string(lo) + ", " + std::to_string(hi) + "]";
  return r.numbers(key, def,
                   {[lo, hi](double v) {
                      return v == std::floor(v) && v >= static_cast<double>(lo) &&
                             v <= static_cast<double>(hi);
                    },
                    what});
}

// The model-error factors of [conditions] (issue 13 §4) and FEL's learning arm.
void read_model_error(Section& r, StudyConditionSettings& d) {
  d.model_error_runs = r.integer("model_error_runs", d.model_error_runs, kMinStudyRuns, kMaxRuns);
  d.actuator_lags = r.numbers("actuator_lags", d.actuator_lags, {kNonNegative, "numbers >= 0 (s)"});
  d.actuator_delay_steps =
      static_cast<int>(r.integer("actuator_delay_steps", d.actuator_delay_steps, 0, 100000));
  d.inertia_factors =
      r.numbers("inertia_factors", d.inertia_factors, {kPositive, "numbers > 0 (x the plant's Ix, Iy, Iz)"});
  d.disturbance_units = r.texts("disturbance_units", d.disturbance_units);
  for (const auto& u : d.disturbance_units)
    if (u != "acceleration" && u != "torque")
      r.fail(r.node("disturbance_units"), "disturbance_units", "\"" + u + "\"", "acceleration or torque");
  d.prior_flight_counts = whole_numbers(r, "prior_flight_counts", d.prior_flight_counts, 0, kMaxPriorFlights);
  d.prior_runs = r.integer("prior_runs", d.prior_runs, kMinStudyRuns, kMaxRuns);
  d.prior_actuator_lag =
      r.number("prior_actuator_lag", d.prior_actuator_lag, {kNonNegative, "a number >= 0 (s)"});
  d.prior_inertia_factor =
      r.number("prior_inertia_factor", d.prior_inertia_factor, {kPositive, "a number > 0"});
  d.derivative_sources = r.texts("derivative_sources", d.derivative_sources);
  for (const auto& u : d.derivative_sources)
    if (u != "difference" && u != "gyro" && u != "filtered")
      r.fail(r.node("derivative_sources"), "derivative_sources", "\"" + u + "\"",
             "difference, gyro or filtered");
  d.derivative_noise_levels =
      r.numbers("derivative_noise_levels", d.derivative_noise_levels, {kNonNegative, "numbers >= 0 (std)"});
  d.derivative_retune_budget =
      r.integer("derivative_retune_budget", d.derivative_retune_budget, 1, kMaxCount);
  d.derivative_train_seed_count =
      r.integer("derivative_train_seed_count", d.derivative_train_seed_count, 1, kMaxCount);
  d.derivative_validation_seed_count =
      r.integer("derivative_validation_seed_count", d.derivative_validation_seed_count, 1, kMaxCount);
  d.learning_hidden = r.integer("learning_hidden", d.learning_hidden, 1, 100000);
  d.learning_rate = r.number("learning_rate", d.learning_rate,
                             {[](double v) { return v >= 0.0 && v <= 1.0; }, "a number in [0, 1] (eta)"});
  d.learning_output_scale =
      r.number("learning_output_scale", d.learning_output_scale, {kPositive, "a number > 0"});
  d.learning_init_range =
      r.number("learning_init_range", d.learning_init_range, {kNonNegative, "a number >= 0"});
  d.learning_init_output_range =
      r.number("learning_init_output_range", d.learning_init_output_range, {kNonNegative, "a number >= 0"});
}

StudyConditionSettings read_conditions(Section r, StudyConditionSettings d) {
  d.runs = r.integer("runs", d.runs, kMinStudyRuns, kMaxRuns);
  d.noise_levels = r.numbers("noise_levels", d.noise_levels,
                             {kNonNegative, "numbers >= 0 (std: rad on the angles, m on the position)"});
  d.gain_scales = r.numbers("gain_scales", d.gain_scales, {kPositive, "numbers > 0 (x the tuned PID gains)"});
  d.shipped_gain_scales = r.numbers("shipped_gain_scales", d.shipped_gain_scales,
                                    {kPositive, "numbers > 0 (x the experiment files' PID gains)"});
  d.gain_stop_failure_rate = r.number("gain_stop_failure_rate", d.gain_stop_failure_rate,
                                      {[](double v) { return v > 0.0 && v <= 1.0; }, "a number in (0, 1]"});
  d.learning_rate_multipliers = r.numbers("learning_rate_multipliers", d.learning_rate_multipliers,
                                          {kPositive, "numbers > 0 (x the tuned learning rates)"});
  d.retune_noise_levels =
      r.numbers("retune_noise_levels", d.retune_noise_levels, {kNonNegative, "numbers >= 0 (std)"});
  d.retune_budget = r.integer("retune_budget", d.retune_budget, 1, kMaxCount);
  d.runs_csv = r.boolean("runs_csv", d.runs_csv);
  read_model_error(r, d);
  r.finish();
  return d;
}

PaperTable read_paper_table(Section r) {
  if (!r.present())
    r.fail(nullptr, "", "nothing", "a table with roll, pitch, yaw (7 numbers each) and source");
  PaperTable p;
  for (std::size_t c = 0; c < 3; ++c) {
    if (!r.has(kTableChannels[c]))
      r.fail(nullptr, kTableChannels[c], "nothing",
             "an array of 7 numbers (RMSE MAE IAE ISE ITAE ITSE IAC, %)");
    const auto v = r.numbers(kTableChannels[c], {}, {kAny, "numbers (%)"}, 7);
    for (std::size_t m = 0; m < 7; ++m) p.pct[c][m] = v[m];
  }
  p.source = r.text("source", "");
  r.finish();
  return p;
}

}  // namespace

bool is_study_config(const fs::path& file) {
  try {
    const toml::table t = parse_toml_text(read_text_file(file, "study configuration"), file.string());
    return t.contains("study") && t["study"].is_table();
  } catch (const std::exception&) {
    return false;
  }
}

StudyConfig load_study_config(const fs::path& file, bool quick) {
  const std::string text = read_text_file(file, "study configuration");
  toml::table root_table;
  try {
    root_table = parse_toml_text(text, file.string());
  } catch (const toml::parse_error& e) {
    throw ConfigError(file.string() + ":" + std::to_string(e.source().begin.line) + ": " +
                      std::string(e.description()) + " (expected a TOML file)");
  }
  StudyConfig c;
  c.file = file;
  c.sha256 = sha256_hex(text);
  c.quick = quick;
  const fs::path dir = file.parent_path();
  Section root(&root_table, "", file.string());
  StudySettings base_study;
  base_study.experiments = {"conical.toml", "square.toml", "spiral.toml"};
  base_study.position_experiment = "conical.toml";
  c.study = read_study(root.sub("study"), base_study, dir, true);
  c.tune = read_tune(root.sub("tune"), c.tune);
  c.verify = read_verify(root.sub("verify"), c.verify);
  c.conditions = read_conditions(root.sub("conditions"), c.conditions);
  {
    Section v = root.sub("verdict");
    c.sign_cells_min = static_cast<int>(v.integer("sign_cells_min", c.sign_cells_min, 0, 18));
    c.size_cells_min = static_cast<int>(v.integer("size_cells_min", c.size_cells_min, 0, 18));
    v.finish();
  }
  {
    Section p = root.sub("paper");
    c.table1 = read_paper_table(p.sub("table1"));
    c.table2 = read_paper_table(p.sub("table2"));
    p.finish();
  }
  // [quick]: the same keys (experiment files excepted), read and checked whether or not --quick.
  Section q = root.sub("quick");
  const StudySettings qs = read_study(q.sub("study"), c.study, dir, false);
  const StudyTuneSettings qt = read_tune(q.sub("tune"), c.tune);
  const StudyVerifySettings qv = read_verify(q.sub("verify"), c.verify);
  const StudyConditionSettings qc = read_conditions(q.sub("conditions"), c.conditions);
  q.finish();
  root.finish();
  if (quick) {
    c.study = qs;
    c.tune = qt;
    c.verify = qv;
    c.conditions = qc;
  }
  const std::string where = file.string() + (quick ? " (with [quick])" : "");
  if (c.study.figure_run >= c.verify.runs)
    throw ConfigError(where + ": study.figure_run: found " + std::to_string(c.study.figure_run) +
                      ", expected a run index below verify.runs (" + std::to_string(c.verify.runs) + ")");
  if (c.study.experiments.empty())
    throw ConfigError(where + ": study.experiments: found an empty list, expected the trajectories' files");
  return c;
}

}  // namespace quadtune

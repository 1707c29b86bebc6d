// `quadtune tune` above the tuning library: the problem built from experiment files and settings,
// and the files of docs/outputs.md ("tune"): history.csv, best.toml, report.md, convergence.png and
// the manifest's tuning part.
#pragma once

#include <cstdint>
#include <filesystem>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "experiments/io/config.h"
#include "tuning/tune.h"

namespace quadtune {

struct TuneSetup {
  TuneSettings settings;
  ControllerKind controller = ControllerKind::kPid;
  std::vector<Experiment> experiments;  // the experiment, then the [tune] experiments (other trajectories)
  TuneProblem problem;
};

// Loads the further experiment files of `settings.experiments` with the same `params_files` and
// `overrides`, resolves the parameters and builds the training and validation sets. Throws
// ConfigError naming the key, flag or file.
TuneSetup make_tune_setup(const Experiment& ex, const TuneSettings& settings,
                          const std::vector<std::string>& overrides,
                          const std::vector<std::filesystem::path>& params_files, int threads);

// What the command line (or the Python module) asked for; each field that is set overrides the
// [tune] section of the experiment file.
struct TuneRequest {
  std::filesystem::path experiment;
  std::string controller;                     // --controller (required): experiment.controller
  std::vector<std::string> spaces;            // --space NAME (replace the section's)
  std::vector<std::string> params;            // --param KEY=LO:HI[:log] (alone: exactly these)
  std::vector<std::string> set;               // --set k=v
  std::vector<std::filesystem::path> params_files;  // --params FILE
  std::vector<std::string> constraints;       // --constraint (replace the section's)
  std::optional<std::string> algorithm, local_algorithm;
  std::optional<long> budget;
  std::optional<double> max_time;
  std::optional<std::int64_t> seed;
  int threads = 0;
};

// The experiment as tune loads it (--set plus experiment.controller, --params) and the setup.
struct TuneStart {
  Experiment experiment;
  TuneSetup setup;
};
// Loads and checks everything before anything runs. Throws ConfigError naming the flag, key or
// file (exit 2).
TuneStart make_tune_start(const TuneRequest& request);
// --param KEY=LO:HI[:log|:linear]. Throws ConfigError.
ParamSetting parse_param_flag(const std::string& text);

// history.csv's first columns: evaluation,stage,<parameter keys>,cost,best_cost,n_diverged (no
// wall times).
std::string history_header(const std::vector<TuneParameter>& params);
void append_history_row(std::string& out, const EvaluationRecord& r);

// history.csv as `tune` writes it (docs/outputs.md "tune"): the columns above, then one
// `term:<metric>:<channel>` column per objective term (aggregate_terms: the weighted term,
// aggregated over the training scenarios like the cost; a term given twice gets "#2", ...), then
// `validation_cost` (a new best's cost on the validation set; empty on the other rows), then with
// constraints violation:<METRIC>:<channel> per constraint (c of tuning/constraint.h) and feasible
// (1 or 0).
std::vector<std::string> term_columns(const ObjectiveOptions& objective);
std::string history_header(const std::vector<TuneParameter>& params, const ObjectiveOptions& objective,
                           std::span<const Constraint> constraints = {});
void append_history_row(std::string& out, const TuneEvaluation& e);

// timing.csv, the one file of a tune result that differs from run to run:
// evaluation,wall_seconds,validation_seconds,replayed (s; replayed = 1 for an evaluation answered
// from the record by --resume, whose times are 0).
std::string timing_header();
void append_timing_row(std::string& out, const TuneEvaluation& e);
// "" when the search found a feasible point (or had no constraints); else the sentence saying that
// none of the evaluated points met the constraints, for the terminal, report.md and best.toml.
std::string infeasible_warning(const TuneSetup& s, const TuneResult& r);

// best.toml: the best parameters as an override file (every tuned key, a vector key whole), headed
// by comments with the command and the costs. Deterministic: no dates, no wall times.
std::string best_toml(const TuneSetup& s, const TuneResult& r, const std::string& command);

// "" unless the best point's validation cost is worse than the start's (issue 15, item 6): then
// a sentence saying so, with both costs, for the terminal, report.md and the manifest.
std::string validation_warning(const TuneResult& r);

std::string tune_report(const TuneSetup& s, const TuneResult& r, const std::string& command, bool interrupted,
                        const std::string& plot_error);

// gnuplot script drawing convergence.png from history.csv.
std::string convergence_plot_script(const std::vector<TuneParameter>& params);

// The manifest's tuning part: space, objective, scenario sets, algorithm, stopping reason, costs.
nlohmann::json tune_manifest(const TuneSetup& s, const TuneResult& r, bool interrupted);

}  // namespace quadtune

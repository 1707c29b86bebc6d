// `quadtune tune`: NLopt / Ceres search over experiment keys on a training set, scored on a held-out
// validation set (tuning/tune.h); files of docs/outputs.md ("tune").
#include <charconv>
#include <cmath>
#include <cstdio>
#include <memory>
#include <optional>

#include <CLI/CLI.hpp>

#include "experiments/cli/commands.h"
#include "experiments/cli/common.h"
#include "experiments/io/config.h"
#include "experiments/io/output_folder.h"
#include "experiments/io/plot.h"
#include "experiments/io/provenance.h"
#include "experiments/workflows/settings.h"
#include "experiments/workflows/tune_ranks.h"
#include "experiments/workflows/tune_record.h"
#include "experiments/workflows/tune_run.h"

namespace quadtune::cli {
namespace fs = std::filesystem;
namespace {

struct TuneArgs {
  std::string experiment;
  std::string controller;
  std::vector<std::string> spaces, params_flags, set, params, constraints;
  std::optional<std::string> algorithm, local_algorithm;
  std::optional<long> budget;
  std::optional<double> max_time;
  std::optional<std::int64_t> seed;
  int threads = 0;
  std::string out;
  bool quiet = false, resume = false;
  ProgressOptions progress;
};

// The search (replaying `resume`'s record first), then the result's files (docs/outputs.md "tune").
int search_and_write(TuneSetup& setup, TuneResume& resume, OutputFolder& folder, const TuneArgs& a,
                     const Experiment& ex, const std::string& command_line, int ranks) {
  const std::string ctrl(to_string(setup.controller));
  const fs::path& out = folder.dir();
  std::string history =
      history_header(setup.problem.params, setup.problem.objective, setup.problem.constraints);
  std::string timing = timing_header(), record = record_header(resume.fingerprint_sha256);
  const bool residuals = record_residuals(setup);
  Progress progress(a.progress, !a.quiet, "tune " + ctrl);
  setup.problem.search.stop = &stop_flag();
  const long budget = setup.settings.budget;
  const TuneObserver observe = [&](const TuneEvaluation& e) {
    const std::string line = record_line(e, residuals);
    if (!e.replayed) resume.checkpoint->put(e.search.index, line);
    record += line;
    append_history_row(history, e);
    append_timing_row(timing, e);
    char best[64];
    std::snprintf(best, sizeof best, "best %.6g (%s)", e.search.best_cost,
                  std::string(e.search.stage).c_str());
    progress.update(e.search.index + 1, budget, best);
  };
  const TuneResult r = run_tuning(setup.problem, observe, resume.replay);
  progress.finish();
  const bool interrupted = r.search.interrupted;
  folder.write("history.csv", history);
  folder.write("timing.csv", timing);
  folder.write(kTuneRecordFile, record);
  folder.write("best.toml", best_toml(setup, r, command_line));
  const std::string plot_error = run_gnuplot(folder.path(""), convergence_plot_script(setup.problem.params));
  if (plot_error.empty()) folder.add("convergence.png");
  folder.write("report.md", tune_report(setup, r, command_line, interrupted, plot_error));
  nlohmann::json m = command_provenance(command_line);
  m.update(experiment_provenance(ex));
  m["params_files"] = a.params;
  m.update(tune_manifest(setup, r, interrupted));
  m["tune"].update(tune_record_manifest(resume, r));
  m["mpi_ranks"] = ranks;
  folder.commit(std::move(m));
  resume.checkpoint->remove();  // the result's evaluations.txt is the record from here on
  if (!a.quiet) {
    std::printf("%s  controller=%s  %ld evaluations (%s)%s\n", ex.name.c_str(), ctrl.c_str(),
                r.search.evaluations, r.search.stop_reason.c_str(), interrupted ? "  INTERRUPTED" : "");
    if (r.replayed > 0) std::printf("%ld of them replayed from the record (--resume)\n", r.replayed);
    std::printf("training cost   %.6g -> %.6g  (%zu scenarios)\n", r.train_start.cost, r.train_best.cost,
                r.train_best.costs.size());
    std::printf("validation cost %.6g -> %.6g  (%zu scenarios; %zu new bests scored, %ld extra flights)\n",
                r.validation_start.cost, r.validation_best.cost, r.validation_best.costs.size(),
                r.bests.size(), r.validation_flights);
    if (!plot_error.empty()) std::printf("note: convergence.png not drawn: %s\n", plot_error.c_str());
    std::printf("wrote %s (%.1f s)\n", out.string().c_str(), r.wall_seconds);
  }
  if (const std::string w = validation_warning(r); !w.empty()) error("tune", "warning: " + w);
  const std::string infeasible = infeasible_warning(setup, r);
  if (!infeasible.empty()) error("tune", "warning: " + infeasible);
  if (interrupted) {
    error("tune", "interrupted: " + out.string() +
                      " holds the best so far (marked interrupted); continue with " +
                      "--resume (and the same settings)");
    return stop_exit_code();
  }
  return infeasible.empty() ? kExitOk : kExitInfeasible;
}

int run_tune(const TuneArgs& a, const std::string& command_line) {
  std::unique_ptr<CampaignComm> comm;
  try {
    comm = make_comm();
  } catch (const std::exception& e) {
    error("tune", e.what());
    return kExitIoError;
  }
  TuneRequest request;
  request.experiment = a.experiment;
  request.controller = a.controller;
  request.spaces = a.spaces;
  request.params = a.params_flags;
  request.set = a.set;
  request.params_files.assign(a.params.begin(), a.params.end());
  request.constraints = a.constraints;
  request.algorithm = a.algorithm;
  request.local_algorithm = a.local_algorithm;
  request.budget = a.budget;
  request.max_time = a.max_time;
  request.seed = a.seed;
  request.threads = a.threads;
  TuneStart start;
  int code = kExitOk;
  std::string setup_error;
  try {
    start = make_tune_start(request);
  } catch (const ConfigError& e) {
    setup_error = e.what();
    code = kExitBadInput;
  }
  // Under mpirun every rank builds the same problem from the files; rank 0 searches and writes,
  // the others fly their shares of each candidate (experiments/workflows/tune_ranks.h).
  if (const int worst = agree_on_setup(*comm, "tune", code, setup_error); worst != kExitOk) return worst;
  if (comm->rank() != 0) {
    try {
      serve_tune_ranks(start.setup.problem, *comm);
    } catch (...) {
      return exit_code_of_current_exception("tune");
    }
    return kExitOk;
  }
  RankFlier flier(*comm);  // releases the other ranks however rank 0 ends
  if (comm->size() > 1) start.setup.problem.flier = &flier;
  TuneSetup& setup = start.setup;
  const Experiment& ex = start.experiment;
  const std::string ctrl(to_string(setup.controller));
  const fs::path out = a.out.empty()
                           ? fs::path("results") / "tune" /
                                 (ex.name + "-" + ctrl + "-seed" + std::to_string(setup.settings.seed))
                           : fs::path(a.out);
  try {
    OutputFolder folder(out);
    std::optional<TuneResume> resume;
    try {
      resume.emplace(prepare_tune_resume(setup, out, a.resume, a.budget.has_value()));
    } catch (const ConfigError& e) {
      error("tune", e.what());
      return kExitBadInput;
    }
    if (!a.quiet && !resume->note.empty()) error("tune", resume->note);
    if (resume->already_complete) return kExitOk;
    return search_and_write(setup, *resume, folder, a, ex, command_line, comm->size());
  } catch (...) {
    return exit_code_of_current_exception("tune");
  }
}

}  // namespace

Runner add_tune(CLI::App& app, const std::string& command_line) {
  auto a = std::make_shared<TuneArgs>();
  auto* t = app.add_subcommand(
      "tune",
      "Tune controller parameters (NLopt / Ceres) on training scenarios, check them on held-out ones");
  t->add_option("experiment", a->experiment,
                "Experiment file (TOML); its [tune] section sets the defaults below")
      ->required();
  t->add_option("--controller", a->controller, "Attitude controller to tune")
      ->required()
      ->check(CLI::IsMember(controller_names()));
  t->add_option("--space", a->spaces,
                "Named parameter space (repeatable): position, pid, fuzzy_pid, fel, fel+pid (default: the "
                "controller's; `quadtune keys --spaces`)")
      ->allow_extra_args(false);
  t->add_option("--param", a->params_flags,
                "Tune a key in [LO, HI], e.g. --param attitude.pid.phi.kp=0.001:0.5:log (repeatable; "
                "replaces [tune] params)")
      ->allow_extra_args(false);
  t->add_option(
      "--algorithm", a->algorithm,
      "Global stage: GN_DIRECT_L (default), GN_CRS2_LM, GN_ISRES, GN_ESCH, G_MLSL_LDS, AUGLAG (around "
      "the local algorithm, for --constraint), or a local one alone: LN_BOBYQA, LN_SBPLX, "
      "LN_NELDERMEAD, LN_COBYLA, ceres");
  t->add_option(
      "--local-algorithm", a->local_algorithm,
      "Polish from the global best: LN_BOBYQA (default), LN_SBPLX, LN_NELDERMEAD, LN_COBYLA, ceres, none");
  t->add_option("--budget", a->budget,
                "Objective evaluations over all stages (default 200; each flies every training scenario)")
      ->check(DecimalInteger(1, 100000000));
  t->add_option("--max-time", a->max_time,
                "Wall-clock limit in seconds (0: none; a run it stops is not reproducible)")
      ->check(CLI::NonNegativeNumber);
  t->add_option("--seed", a->seed, "Search seed (nlopt::srand before every stage), default 1")
      ->check(DecimalInteger(0, std::numeric_limits<std::int64_t>::max()));
  t->add_option(
       "--threads", a->threads,
       "Threads for the scenarios of one candidate (default: all cores); results do not depend on it")
      ->check(DecimalInteger(0, 1024));
  t->add_option("--constraint", a->constraints,
                "METRIC[:CHANNEL]<=VALUE or >=VALUE on the training set, aggregated like the objective, e.g. "
                "PEAK_TILT<=0.3, SAT:phi<=0.01, MIN_ALT>=0.5 (repeatable; replaces [tune] constraints)")
      ->allow_extra_args(false);
  t->add_option("--params", a->params,
                "Override file laid over the experiment (repeatable; e.g. identified.toml)")
      ->allow_extra_args(false);
  t->add_option("--set", a->set, "Override a key, as for simulate (repeatable)")->allow_extra_args(false);
  t->add_option("--out", a->out, "Output directory (default results/tune/<name>-<controller>-seed<N>)")
      ->check(NonEmptyPath());
  t->add_flag("--resume", a->resume,
              "Continue the search recorded for --out (interrupted, killed or finished): the recorded "
              "evaluations are replayed, then it goes on to --budget (default: the recorded budget); the "
              "result is that of one uninterrupted search. Refused when the settings differ");
  t->add_flag("--quiet", a->quiet, "No progress line and no summary");
  add_progress_options(t, a->progress);
  return [a, command_line] { return run_tune(*a, command_line); };
}

}  // namespace quadtune::cli

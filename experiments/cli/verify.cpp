// `quadtune verify`: Monte Carlo campaign with confidence intervals and paired comparisons
// (experiments/workflows/verify_run.h); files of docs/outputs.md ("verify"). Under mpirun the ranks
// share every batch and rank 0 writes (experiments/cli/mpi_comm.h).
#include <algorithm>
#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <future>
#include <memory>
#include <mutex>
#include <optional>
#include <thread>

#include <CLI/CLI.hpp>

#include "experiments/cli/commands.h"
#include "experiments/cli/common.h"
#include "experiments/io/config.h"
#include "experiments/io/output_folder.h"
#include "experiments/io/provenance.h"
#include "experiments/workflows/settings.h"
#include "experiments/workflows/verify_run.h"

namespace quadtune::cli {
namespace fs = std::filesystem;
namespace {

struct VerifyArgs {
  std::string experiment;
  std::vector<std::string> controllers, variants, draws, params, params_for, set;
  std::optional<long> runs, batch, max_runs;
  std::optional<std::int64_t> seed;
  std::optional<std::string> ci;
  std::optional<double> confidence, until_halfwidth;
  std::optional<long> prior_flights;
  std::optional<std::string> prior_learning;
  std::vector<long> save_timeseries;
  int threads = 0;
  std::string out;
  bool resume = false, quiet = false;
  ProgressOptions progress;
};

VerifyRequest request_of(const VerifyArgs& a) {
  VerifyRequest r;
  r.experiment = a.experiment;
  if (!a.controllers.empty()) r.controllers = a.controllers;
  r.variants = a.variants;
  r.draws = a.draws;
  r.runs = a.runs;
  r.batch = a.batch;
  r.max_runs = a.max_runs;
  r.seed = a.seed;
  r.ci = a.ci;
  r.confidence = a.confidence;
  r.until_halfwidth = a.until_halfwidth;
  r.prior_flights = a.prior_flights;
  r.prior_learning = a.prior_learning;
  r.save_timeseries = a.save_timeseries;
  r.set = a.set;
  r.params.assign(a.params.begin(), a.params.end());
  r.params_for = a.params_for;
  r.out = a.out;
  return r;
}

constexpr int kAlreadyComplete = -1;

// A resumed or extended campaign may grow, never shrink: its records beyond --runs (--max-runs)
// would be lost with the folder replaced.
void check_not_larger(const VerifySetup& s, std::size_t recorded, const fs::path& where) {
  if (static_cast<long>(recorded) > s.max_runs())
    throw ConfigError(
        "--resume: " + where.string() + " holds " + std::to_string(recorded) + " runs, more than the " +
        std::to_string(s.max_runs()) +
        " asked for now (--runs, --max-runs); a campaign is extended, never cut: ask for at least " +
        std::to_string(recorded) + " runs, or write elsewhere with --out");
}

// Rank 0, under the output folder's lock: what --resume continues from (or a fresh checkpoint).
// The checkpoint's records stay on disk (run_campaign reads its opened() tally).
int prepare(const VerifySetup& s, bool resume, bool quiet, std::unique_ptr<OutputFolder>& folder,
            std::optional<Checkpoint>& ckpt) {
  if (!resume) {
    folder = std::make_unique<OutputFolder>(s.out);
    if (!quiet && fs::exists(Checkpoint::dir_for(s.out)))
      std::fprintf(stderr,
                   "quadtune verify: starting afresh; discarding the checkpoint %s of an interrupted "
                   "campaign (--resume continues one)\n",
                   Checkpoint::dir_for(s.out).string().c_str());
    ckpt = Checkpoint::create(s.out, s.identity, s.identity_sha256, resolved_configs(s));
    return kExitOk;
  }
  // The checkpoint beside --out decides, whatever --out holds: the command printed when a
  // campaign was interrupted must work even where the campaign was replacing another command's
  // result (issue 19, item 5). Without a checkpoint, --out must be a verify result (or absent),
  // checked before the lock is taken, so that a wrong --out leaves no trace.
  nlohmann::json manifest;
  std::string foreign;
  if (std::ifstream in(s.out / "manifest.json"); in) {
    try {
      manifest = nlohmann::json::parse(in);
    } catch (const nlohmann::json::exception&) {}
    if (!manifest.is_object() || !manifest.contains("verify"))
      foreign = "--resume: " + s.out.string() + " holds the result of another command (" +
                (manifest.is_object() ? manifest.value("command", std::string("unknown"))
                                      : std::string("no readable manifest")) +
                "), not of quadtune verify, and no checkpoint is beside it; allowed: the --out of an "
                "interrupted verify campaign";
  }
  if (!foreign.empty() && !fs::exists(Checkpoint::dir_for(s.out))) throw ConfigError(foreign);
  folder = std::make_unique<OutputFolder>(s.out);
  const std::size_t nc = s.settings.controllers.size(), nd = s.settings.draws.size();
  ckpt = Checkpoint::open(s.out, s.identity, s.identity_sha256, resolved_configs(s), nc, nd, nullptr);
  if (!ckpt && !foreign.empty()) throw ConfigError(foreign);
  if (ckpt) {
    check_not_larger(s, static_cast<std::size_t>(ckpt->opened().runs), ckpt->dir());
    if (!quiet) std::fprintf(stderr, "quadtune verify: resuming after run %ld\n", ckpt->opened().runs);
    return kExitOk;
  }
  if (manifest.is_object() && manifest.contains("verify")) {
    const auto& v = manifest["verify"];
    if (v.value("fingerprint_sha256", std::string()) == s.fingerprint_sha256) {
      if (!quiet)
        std::printf("%s: already complete (%s); nothing to resume\n", folder->dir().string().c_str(),
                    v.value("stop_reason", std::string()).c_str());
      return kAlreadyComplete;
    }
    // The same campaign with other run counts: extended from the result's records.
    if (sha256_hex(identity_of(v.value("fingerprint", nlohmann::json::object())).dump()) ==
        s.identity_sha256) {
      check_not_larger(s, static_cast<std::size_t>(std::max(0L, v.value("runs", 0L))), s.out);
      ckpt =
          Checkpoint::from_result(s.out, s.identity, s.identity_sha256, resolved_configs(s), nc, nd, nullptr);
      if (!ckpt)
        throw ConfigError("--resume: " + s.out.string() +
                          " holds this campaign without its records.bin (written by an earlier quadtune, or "
                          "removed), so it cannot be extended; run without --resume to fly it afresh");
      if (!quiet)
        std::fprintf(stderr, "quadtune verify: extending the finished campaign of %ld runs in %s\n",
                     ckpt->opened().runs, s.out.string().c_str());
      return kExitOk;
    }
    throw ConfigError(
        "--resume: " + folder->dir().string() + " holds a verify campaign with different settings: " +
        fingerprint_difference(v.value("fingerprint", nlohmann::json::object()), s.fingerprint) +
        "; run without --resume to replace it");
  }
  if (!quiet)
    std::fprintf(stderr, "quadtune verify: --resume: no checkpoint for %s; starting at run 0\n",
                 folder->dir().string().c_str());
  ckpt = Checkpoint::create(s.out, s.identity, s.identity_sha256, resolved_configs(s));
  return kExitOk;
}

int write_results(const VerifySetup& s, const CampaignOutcome& o, OutputFolder& folder, int threads,
                  int ranks, const std::string& command_line, std::string* table) {
  using clock = std::chrono::steady_clock;
  auto since = [](clock::time_point t) { return std::chrono::duration<double>(clock::now() - t).count(); };
  auto t = clock::now();
  // The records are read back from the checkpoint's file by every writer (outcome_records): memory
  // holds a block of records and the columns being reduced, never the campaign.
  const RecordPass records = outcome_records(s, o);
  const auto summary = summarize(s.settings, records, o.runs, threads);
  const auto comparisons = compare_controllers(s.settings, records, o.runs, threads);
  const double t_stats = since(t);
  *table = paired_rmse_table(s, comparisons);
  t = clock::now();
  // gnuplot draws in its own process while this one writes the CSV files and the time series.
  auto figures = std::async(std::launch::async, [&] {
    return draw_verify_figures(folder.path(""), s, records, o.runs, comparisons);
  });
  write_runs_csv(folder.path("runs.csv"), s, records, o.runs);
  folder.add("runs.csv");
  write_records_bin(folder.path("records.bin"), s, records, o.runs);
  folder.add("records.bin");
  folder.write("summary.csv", summary_csv(s, summary));
  folder.write("comparison.csv", comparison_csv(s, comparisons));
  const double t_files = since(t);
  t = clock::now();
  write_timeseries(folder, s, records, threads);
  const double t_series = since(t);
  t = clock::now();
  const FiguresResult drawn = figures.get();
  const double t_figures = since(t);
  for (const auto& f : drawn.files) folder.add(f);
  const std::string& plot_error = drawn.error;
  folder.write("report.md", verify_report(s, o, summary, comparisons, command_line, plot_error));
  nlohmann::json m = command_provenance(command_line);
  m.update(verify_manifest(s, o, summary));
  m["wall_seconds"] = o.wall_seconds;
  m["seconds"] = {{"batches", o.wall_seconds}, {"checkpoints", o.checkpoint_seconds},
                  {"statistics", t_stats},     {"csv_files", t_files},
                  {"timeseries", t_series},    {"waiting_for_figures", t_figures}};
  m["threads"] = threads;
  m["mpi_ranks"] = ranks;
  folder.commit(std::move(m));
  return plot_error.empty() ? kExitOk : -2;
}

// Rank 0 after the loop: an interrupted campaign says how to resume; a finished one writes its
// files, removes its checkpoint and says what it did. Returns the exit code.
int finish(const VerifySetup& s, const CampaignOutcome& o, OutputFolder& folder, Checkpoint& ckpt,
           const VerifyArgs& a, int ranks, const std::string& command_line) {
  int code = kExitOk;
  if (o.interrupted) {
    std::string resume_cmd = command_line;
    if (!a.resume) resume_cmd += " --resume";
    error("verify", "interrupted after " + std::to_string(o.runs) + " of " + std::to_string(s.max_runs()) +
                        " runs; " + s.out.string() +
                        (fs::exists(s.out) ? " keeps its previous result" : " was not written") +
                        ". The finished runs are checkpointed in " + ckpt.dir().string() +
                        "; continue with:\n  " + resume_cmd);
    code = stop_exit_code();
  } else {
    try {
      std::string table;
      const int w = write_results(s, o, folder, a.threads, ranks, command_line, &table);
      ckpt.remove();
      if (!a.quiet) {
        // A resumed campaign counts all its runs, and times only those flown by this process.
        const long now = o.runs - o.resumed_runs;
        const double rate = static_cast<double>(now * static_cast<long>(s.settings.controllers.size())) /
                            std::max(o.wall_seconds, 1e-9);
        const std::string resumed = o.resumed_runs > 0
                                        ? " (" + std::to_string(o.resumed_runs) + " from the checkpoint, " +
                                              std::to_string(now) + " flown now)"
                                        : "";
        std::printf("%s: %ld runs x %zu controllers%s in %.2f s (%.1f flights/s); %s\n",
                    s.experiments.front().name.c_str(), o.runs, s.settings.controllers.size(),
                    resumed.c_str(), o.wall_seconds, rate, o.stop_reason.c_str());
        std::printf("%s", table.c_str());
        if (w != kExitOk) std::printf("note: some figures were not drawn (see report.md)\n");
        std::printf("wrote %s\n", s.out.string().c_str());
      }
    } catch (...) {
      code = exit_code_of_current_exception("verify");
    }
  }
  return code;
}

// verify's progress per run, not per batch: counts the flights as they land (rank 0's own between
// two batches; every rank's at each batch's end) and redraws every 0.1 s on a thread of its own,
// stopped at once when it goes out of scope.
class RunTicker {
 public:
  RunTicker(Progress& progress, CampaignHooks& hooks, long n_controllers, long initial_records, long total,
            bool enabled)
      : progress_(progress),
        hooks_(hooks),
        nc_(n_controllers),
        at_batch_(initial_records / n_controllers),
        total_(total) {
    hooks.flights = &flights_;
    hooks.progress = [this](long done, long t) {
      flights_at_batch_ = flights_.load();
      at_batch_ = done;
      total_ = t;
      progress_.update(done, t);
    };
    if (enabled) thread_ = std::thread([this] { tick(); });
  }
  ~RunTicker() {
    {
      const std::lock_guard<std::mutex> lock(m_);
      flying_ = false;
    }
    landed_.notify_all();
    if (thread_.joinable()) thread_.join();
    hooks_.flights = nullptr;  // the hooks outlive this object
    hooks_.progress = nullptr;
  }
  RunTicker(const RunTicker&) = delete;
  RunTicker& operator=(const RunTicker&) = delete;

 private:
  void tick() {
    long shown = 0;
    std::unique_lock<std::mutex> lock(m_);
    while (!landed_.wait_for(lock, std::chrono::milliseconds(100), [this] { return !flying_; })) {
      shown = std::max(shown, std::min(total_.load(), at_batch_ + (flights_ - flights_at_batch_) / nc_));
      progress_.update(shown, total_);
    }
  }

  Progress& progress_;
  CampaignHooks& hooks_;
  const long nc_;
  std::atomic<long> flights_{0}, at_batch_, flights_at_batch_{0}, total_;
  bool flying_ = true;
  std::mutex m_;
  std::condition_variable landed_;  // the campaign ended
  std::thread thread_;
};

int run_verify(const VerifyArgs& a, const std::string& command_line) {
  std::unique_ptr<CampaignComm> comm;
  try {
    comm = make_comm();
  } catch (const std::exception& e) {
    error("verify", e.what());
    return kExitIoError;
  }
  const bool root = comm->rank() == 0;

  VerifySetup s;
  int code = kExitOk;
  std::string setup_error;
  try {
    s = make_verify_setup(request_of(a));
  } catch (const ConfigError& e) {
    setup_error = e.what();
    code = kExitBadInput;
  }
  const int worst = agree_on_setup(*comm, "verify", code, setup_error);
  if (worst != kExitOk) return worst;

  std::unique_ptr<OutputFolder> folder;
  std::optional<Checkpoint> ckpt;
  if (root) {
    try {
      code = prepare(s, a.resume, a.quiet, folder, ckpt);
    } catch (...) {
      code = exit_code_of_current_exception("verify");
    }
  }
  code = broadcast_int(*comm, code);
  if (code == kAlreadyComplete) return kExitOk;
  if (code != kExitOk) return code;

  Progress progress(a.progress, root && !a.quiet, "verify " + s.experiments.front().name + ", runs");
  CampaignHooks hooks;
  hooks.threads = a.threads;
  hooks.stop = &stop_flag();
  CampaignOutcome o;
  {
    RunTicker ticker(progress, hooks, static_cast<long>(s.settings.controllers.size()),
                     ckpt ? ckpt->opened().runs * static_cast<long>(s.settings.controllers.size()) : 0,
                     s.max_runs(), root && !a.quiet);
    try {
      o = run_campaign(s, {}, ckpt ? &*ckpt : nullptr, *comm, hooks);
    } catch (...) {
      code = exit_code_of_current_exception("verify", root);  // rank 0 reports
    }
  }
  progress.finish();

  if (root && code == kExitOk) code = finish(s, o, *folder, *ckpt, a, comm->size(), command_line);
  return broadcast_int(*comm, code);
}

}  // namespace

Runner add_verify(CLI::App& app, const std::string& command_line) {
  auto a = std::make_shared<VerifyArgs>();
  auto* v = app.add_subcommand("verify",
                               "Monte Carlo campaign: every controller on the same drawn runs; intervals, "
                               "failure rates, paired comparisons");
  v->add_option("experiment", a->experiment,
                "Experiment file (TOML); its [verify] section sets the defaults below")
      ->required();
  v->add_option("--controllers", a->controllers,
                "Comma-separated controllers, in comparison order (earlier = baseline): " +
                    controller_names_text(",") + " (each a variant named after it)")
      ->allow_extra_args(false);
  v->add_option(
       "--variant", a->variants,
       "NAME=CONTROLLER[:FILE[,FILE...]]: a variant, the controller with override files laid over the "
       "experiment, e.g. tuned=pid:best.toml (repeatable; after the --controllers given, compared in "
       "order)")
      ->allow_extra_args(false);
  v->add_option("--draw", a->draws,
                "KEY=SPEC: draw an experiment key per run, SPEC uniform:LO:HI, normal:MEAN:STD[:LO:HI] or "
                "list:A,B,... (repeatable; [verify.draw])")
      ->allow_extra_args(false);
  v->add_option("--runs", a->runs,
                "Runs per controller (default 100; with --until-halfwidth: the first runs)")
      ->check(DecimalInteger(kMinRuns, kMaxRuns));
  v->add_option("--seed", a->seed, "Campaign seed: run i flies seed derive_seed(seed, i) (default 1)")
      ->check(DecimalInteger(0, std::numeric_limits<std::int64_t>::max()));
  v->add_option("--threads", a->threads,
                "Threads (per MPI rank; default: all cores); results do not depend on it")
      ->check(DecimalInteger(0, 1024));
  v->add_option("--ci", a->ci, "Interval on each mean: t, bca or both (default both)")
      ->check(CLI::IsMember({"t", "bca", "both"}));
  v->add_option("--confidence", a->confidence,
                "Confidence level of every interval, in (0, 1) (default 0.95)");
  v->add_option(
      "--until-halfwidth", a->until_halfwidth,
      "Add batches until every interval's half-width < X |mean| (failure rate excluded); needs --max-runs");
  v->add_option("--max-runs", a->max_runs, "Upper bound on the runs with --until-halfwidth")
      ->check(DecimalInteger(kMinRuns, kMaxRuns));
  v->add_option("--batch", a->batch, "Runs per batch: checkpoint and stopping granularity (default 50)")
      ->check(DecimalInteger(kMinBatch, kMaxBatch));
  v->add_option("--prior-flights", a->prior_flights,
                "FEL: K training flights (weights carried over) before each held-out flight, 0.." +
                    std::to_string(kMaxPriorFlights) + " (default 0; [verify] prior_flights)")
      ->check(DecimalInteger(0, kMaxPriorFlights));
  v->add_option("--prior-learning", a->prior_learning,
                "FEL's learning during the held-out flight after prior flights: on or frozen (default on)")
      ->check(CLI::IsMember({"on", "frozen"}));
  v->add_option("--save-timeseries", a->save_timeseries,
                "Runs whose time series to write, e.g. 0,5 -> runs/<run>-<controller>/timeseries.csv")
      ->delimiter(',')
      ->check(DecimalInteger(0, std::numeric_limits<std::int64_t>::max()))
      ->allow_extra_args(false);
  v->add_option("--params", a->params,
                "Override file laid over the experiment for every controller (repeatable)")
      ->allow_extra_args(false);
  v->add_option(
       "--params-for", a->params_for,
       "VARIANT=FILE: an override file for one variant (a controller's name without --variant), e.g. "
       "fel=best.toml (repeatable)")
      ->allow_extra_args(false);
  v->add_option("--set", a->set, "Override a key for every controller, as for simulate (repeatable)")
      ->allow_extra_args(false);
  v->add_flag("--resume", a->resume,
              "Continue an interrupted campaign with the same command (its checkpoint beside --out)");
  v->add_option("--out", a->out, "Output directory (default results/verify/<name>-seed<N>)")
      ->check(NonEmptyPath());
  v->add_flag("--quiet", a->quiet, "No progress line and no summary");
  add_progress_options(v, a->progress);
  return [a, command_line] { return run_verify(*a, command_line); };
}

}  // namespace quadtune::cli

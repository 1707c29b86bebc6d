// `quadtune reproduce`: the paper's study end to end (experiments/study/reproduce.h); files of
// docs/outputs.md ("reproduce"). Configuration: experiments/paper.toml.
#include <cstdio>
#include <memory>

#include <CLI/CLI.hpp>

#include "experiments/cli/commands.h"
#include "experiments/cli/common.h"
#include "experiments/io/output_folder.h"
#include "experiments/study/reproduce.h"
#include "experiments/workflows/verify_run.h"

namespace quadtune::cli {
namespace fs = std::filesystem;
namespace {

struct ReproduceArgs {
  std::string config = "experiments/paper.toml";
  std::string out;
  bool quick = false, quiet = false;
  ProgressOptions progress;
  int threads = 0;
};

int run_reproduce_command(const ReproduceArgs& a, const std::string& command_line) {
  std::unique_ptr<CampaignComm> comm;
  try {
    comm = make_comm();
  } catch (const std::exception& e) {
    error("reproduce", e.what());
    return kExitIoError;
  }
  const bool root = comm->rank() == 0;
  ReproduceOptions o;
  int code = kExitOk;
  std::string setup_error;
  try {
    o.config = load_study_config(a.config, a.quick);
  } catch (const ConfigError& e) {
    setup_error = e.what();
    code = kExitBadInput;
  }
  // Under mpirun every rank reads the configuration and walks the study; rank 0 writes
  // (experiments/study/reproduce.h, "MPI ranks").
  if (const int worst = agree_on_setup(*comm, "reproduce", code, setup_error); worst != kExitOk) return worst;
  o.out = !a.out.empty() ? fs::path(a.out) : fs::path("results") / (a.quick ? "paper-quick" : "paper");
  o.threads = a.threads;
  o.command_line = command_line;
  o.stop = &stop_flag();
  o.comm = comm.get();
  Progress progress(a.progress, root && !a.quiet,
                    std::string("reproduce") + (a.quick ? " --quick" : "") + " (per mille)");
  // Per mille of the estimated work (flights weighted by their cost), so that the ETA covers the
  // whole study, not the current step.
  o.progress = [&](long done, long total, const std::string& what) {
    progress.update(
        total > 0 ? static_cast<long>(1000.0 * static_cast<double>(done) / static_cast<double>(total)) : 0,
        1000, what);
  };
  ReproduceOutcome r;
  try {
    r = run_reproduce(o);
  } catch (...) {
    progress.finish();
    code = exit_code_of_current_exception("reproduce", root);  // rank 0 reports, also another rank's error
  }
  progress.finish();
  if (root && code == kExitOk) {
    if (r.interrupted) {
      error("reproduce", "interrupted; " + o.out.string() + " keeps its previous result (nothing was written)");
      code = stop_exit_code();
    } else if (!a.quiet) {
      std::printf("%s", r.table1_md.c_str());
      std::printf(
          "\nwrote %s in %.1f s: README.md, table1.md, table2.md, conditions.md (and their .csv), figures/\n",
          o.out.string().c_str(), r.wall_seconds);
      for (const auto& e : r.figure_errors) std::printf("note: figure not drawn: %s\n", e.c_str());
    }
  }
  return broadcast_int(*comm, code);  // every rank ends with rank 0's status
}

}  // namespace

Runner add_reproduce(CLI::App& app, const std::string& command_line) {
  auto a = std::make_shared<ReproduceArgs>();
  auto* r = app.add_subcommand(
      "reproduce",
      "The paper's study end to end: tune every controller alike, verify on held-out seeds, Tables 1-2 with "
      "intervals, the conditions under which FEL wins, Figures 2-17 (configuration: experiments/paper.toml)");
  r->add_flag("--quick", a->quick,
              "Small budgets and run counts (the [quick] values of the configuration), the same steps; "
              "default --out results/paper-quick");
  r->add_option("--out", a->out, "Output folder (default results/paper, or results/paper-quick with --quick)")
      ->check(NonEmptyPath());
  r->add_option("--config", a->config, "Study configuration (default experiments/paper.toml)");
  r->add_option("--threads", a->threads, "Threads (default: all cores); results do not depend on it")
      ->check(DecimalInteger(0, 1024));
  r->add_flag("--quiet", a->quiet, "No progress line and no summary");
  add_progress_options(r, a->progress);
  return [a, command_line] { return run_reproduce_command(*a, command_line); };
}

}  // namespace quadtune::cli

// `quadtune reproduce` (issue 9; docs/outputs.md, "reproduce"): the paper's study end to end, as
// one command, into one crash-consistent output folder.
//
//   1. tune the backstepping gains k1..k6 once (PID attitude loop, the position experiment), then
//      per trajectory and attitude controller (pid, fuzzy_pid, fel) tune that controller's space
//      with the same algorithm, budget and training scenarios (noise, disturbances, the weight
//      change, a mass-factor spread); FEL's feedback gains are that trajectory's tuned PID gains;
//      every stage starts from the values in the experiment files;
//   2. verify every controller on held-out seeds with common random numbers (verify's campaign:
//      run i flies seed derive_seed(S, i); no run seed equals a training or validation seed);
//   3. Tables 1 and 2: FEL against PID and against fuzzy PID (Table 3: fuzzy PID against PID), each cell the
//   average over the
//      trajectories of the paired improvement 100 (1 - mean(candidate) / mean(baseline)) with a
//      percentile interval from a joint paired bootstrap (averaged_improvement below);
//   4. conditions: FEL's paired improvement over the same PID against the noise std, a scaled
//      baseline PID, FEL's learning rate, the noise std with both re-tuned, and the experiment
//      files' hand-set gains scaled; and (issue 13) an actuator lag, an inertia error, the
//      disturbance reading, K prior flights (learning on, frozen) and the derivative source, each
//      level with two FEL arms (tuned, learning);
//   5. the paper's figures per trajectory from the first held-out flight of every controller;
//   6. README.md, manifest.json.
// The configuration (experiment files, budgets, seeds, run counts, condition levels, quick-mode
// values, the paper's Tables 1-2) is experiments/paper.toml, every value with its source.
//
// Determinism: every table and CSV is a function of the configuration only (not of --threads, of
// the clock, of the output folder or of the number of MPI ranks): the searches and campaigns are
// (tuning/tune.h, verification/campaign.h), and every bootstrap draws from a stream named by its
// table.
//
// MPI ranks (ReproduceOptions::comm, `mpirun -np K quadtune reproduce`): every rank walks the same
// steps in the same order, each from its own reading of the same files, and takes part in each
// stage in turn: in a tuning stage rank 0 drives the search and the others fly their shares of
// every candidate (experiments/workflows/tune_ranks.h), then rank 0 sends the stage's best to all;
// in a campaign each batch of runs is cut into K contiguous shares and the records are gathered
// to rank 0 and sent back to every rank, so that the later steps (a gain sweep's stop, the
// flights reused between campaigns) decide alike everywhere. Only rank 0 writes, draws the
// figures and computes the tables. The protocol and its error handling: study_ranks.cpp.
#pragma once

#include <array>
#include <atomic>
#include <cstdint>
#include <filesystem>
#include <functional>
#include <limits>
#include <span>
#include <stdexcept>
#include <string>
#include <vector>

#include "experiments/io/config.h"
#include "verification/campaign.h"

namespace quadtune {

class CampaignComm;  // experiments/workflows/verify_run.h

// The paper's Tables 1-2: [channel roll, pitch, yaw][metric RMSE .. IAC], percent, positive =
// FEL better.
struct PaperTable {
  std::array<std::array<double, 7>, 3> pct{};
  std::string source;
};

struct StudySettings {
  std::vector<std::filesystem::path> experiments;  // one per trajectory (absolute or relative to the cwd)
  std::filesystem::path position_experiment;       // where k1..k6 are tuned
  double confidence = 0.95;
  int bootstrap_resamples = 2000;
  std::uint64_t bootstrap_seed = 1;
  long figure_run = 0;           // the held-out run whose flights the figures show
  bool keep_timeseries = false;  // keep the figures' timeseries.csv files in the result
};

struct StudyTuneSettings {
  std::string algorithm = "GN_DIRECT_L";
  std::string local_algorithm = "LN_BOBYQA";
  long budget = 200;           // evaluations per attitude stage
  long position_budget = 150;  // evaluations of the k1..k6 stage
  std::uint64_t seed = 1;
  std::int64_t train_seed_first = 101;
  long train_seed_count = 8;
  std::int64_t validation_seed_first = 201;
  long validation_seed_count = 16;
  std::vector<double> mass_factors{0.9, 1.0, 1.1};
  // The fuzzy PID's search starts at the fuzzy controller closest to the tuned PID (issue 13 §3).
  bool fuzzy_near_pid = true;
  double fuzzy_start_spread = 0.05;  // Kp, Kd ranges at the start: the PID's +- this fraction
  double fuzzy_box = 2.0;  // the search box: kp_min in [kp / box, ...], kp_max in [..., kp box] (same for kd)
};

struct StudyVerifySettings {
  long runs = 100;
  std::uint64_t seed = 1;
  MassDistribution mass{};
  long batch = 25;  // runs between stop-flag checks and progress updates (results do not depend on it)
};

struct StudyConditionSettings {
  long runs = 100;
  std::vector<double> noise_levels{0.0, 0.01, 0.03, 0.1};
  std::vector<double> gain_scales{1.0, 0.9, 0.8, 0.7, 0.6, 0.5};  // x this study's tuned PID gains
  std::vector<double> shipped_gain_scales{1.0, 0.9, 0.8,
                                          0.7, 0.6, 0.5};  // x the experiment files' hand-set gains
  double gain_stop_failure_rate = 0.5;  // a gain sweep stops after the level where the PID fails this often
  std::vector<double> learning_rate_multipliers{0.1, 0.316, 1.0, 3.16, 10.0};
  std::vector<double> retune_noise_levels{0.0, 0.01, 0.03, 0.1};
  long retune_budget = 200;
  bool runs_csv = false;  // write runs.csv for every condition campaign (large)
  // Model error and sensing in the attitude loop (issue 13 §4), each factor alone, gains tuned on
  // the nominal plant unless the factor re-tunes; FEL flown as two arms (tuned, learning).
  long model_error_runs = 50;                          // held-out runs per controller, trajectory and level
  std::vector<double> actuator_lags{0.0, 0.03, 0.08};  // time constant of T and the torques (s)
  int actuator_delay_steps = 1;                        // with every lag > 0 (control periods)
  std::vector<double> inertia_factors{1.0, 1.5, 2.0};  // the plant's Ix, Iy, Iz x level
  std::vector<std::string> disturbance_units{"acceleration", "torque"};
  std::vector<double> prior_flight_counts{0, 1, 3, 10};  // K, learning on and frozen
  long prior_runs = 30;  // held-out runs of the prior-flight levels (each costs K + 1 FEL flights)
  double prior_actuator_lag = 0.08;  // the plant the prior-flight levels fly (s; 0 = nominal)
  double prior_inertia_factor = 2.0;
  std::vector<std::string> derivative_sources{"difference", "gyro", "filtered"};
  std::vector<double> derivative_noise_levels{0.1, 0.03,
                                              0.01};  // attitude, position (rad, m) and gyro (rad/s) std
  long derivative_retune_budget = 30;    // evaluations per re-tuning stage (PID, then FEL) in each cell
  long derivative_train_seed_count = 2;  // training seeds of those stages (x mass_factors)
  long derivative_validation_seed_count = 2;
  // FEL's learning arm: fixed hyperparameters shown to learn by tests/test_fel.cpp.
  long learning_hidden = 100;
  double learning_rate = 0.003, learning_output_scale = 1.0, learning_init_range = 1.0,
         learning_init_output_range = 0.0;
};

struct StudyConfig {
  std::filesystem::path file;  // paper.toml
  std::string sha256;          // of its bytes
  bool quick = false;          // the [quick] values are in effect
  StudySettings study;
  StudyTuneSettings tune;
  StudyVerifySettings verify;
  StudyConditionSettings conditions;
  int sign_cells_min = 18;  // error cells (of 18) whose interval must have the paper's sign
  int size_cells_min = 9;   // error cells (of 18) whose interval must hold the paper's value
  PaperTable table1, table2;
};

// Reads and validates paper.toml; with `quick` its [quick] tables replace the values they name.
// Unknown keys and bad values throw ConfigError "file:line: key: found X, expected Y".
StudyConfig load_study_config(const std::filesystem::path& file, bool quick);

// True when `file` is a TOML file with a [study] table: a study configuration (paper.toml), not an
// experiment. False for anything else, including a file that cannot be read or parsed (the
// experiment loader then says why).
bool is_study_config(const std::filesystem::path& file);

// One stratum (a trajectory) of paired runs: values[pair * n_cells + cell].
struct PairedStratum {
  std::vector<double> baseline, candidate;
};

struct AveragedCell {
  long n_pairs = 0;  // over all strata
  double improvement_pct = std::numeric_limits<double>::quiet_NaN();
  double ci_low = std::numeric_limits<double>::quiet_NaN(),
         ci_high = std::numeric_limits<double>::quiet_NaN();
};

// The paper's "average percentage change over the trajectories" with a joint paired bootstrap:
//   I_t = 100 (1 - sum_i c_ti / sum_i b_ti)       stratum t's paired improvement (as comparison.csv)
//   I   = (1 / T) sum_t I_t
//   replicate: in every stratum draw n_t pair indices uniformly with replacement (the same draws
//   for every cell, so the cells of one replicate stay jointly resampled), recompute I;
//   interval: the (1 -+ confidence)/2 type-7 quantiles of the `resamples` replicates (percentile).
// Indices come from Rng::for_stream(seed, "bootstrap") (Lemire's exact method), strata in order,
// so the result is the same bits everywhere. A stratum with no pair makes the cell NaN; one with
// fewer than 2 pairs (or a replicate with a zero baseline sum) makes the interval NaN.
std::vector<AveragedCell> averaged_improvement(std::span<const PairedStratum> strata, std::size_t n_cells,
                                               double confidence, int resamples, std::uint64_t seed);

struct ReproduceOptions {
  StudyConfig config;
  std::filesystem::path out;                // the study's output folder
  int threads = 0;                          // 0: all cores
  std::string command_line;                 // for the manifest and the README
  const std::atomic<bool>* stop = nullptr;  // polled between evaluations and batches
  // Progress in work units (estimated single-thread flight milliseconds): done, total, what.
  std::function<void(long done, long total, const std::string& what)> progress;
  // The ranks (null: one process). Every rank calls run_reproduce with the same configuration;
  // `stop` and `progress` are read on rank 0 only.
  CampaignComm* comm = nullptr;
};

struct ReproduceOutcome {
  bool interrupted = false;  // nothing was committed: the folder keeps its previous result
  double wall_seconds = 0.0;
  std::vector<std::string> figure_errors;
  std::string table1_md, table2_md;  // as written
};

// Runs the whole study into options.out (one OutputFolder). Throws ConfigError (bad experiment
// files or settings), OutputFolderError (the folder is locked or not quadtune's), or
// std::runtime_error (I/O). Interrupted (options.stop): returns with interrupted = true.
// Under ranks: rank 0 throws its own error or that of another rank ("rank R: ..."); the other
// ranks then throw StudyRanksEnded (rank 0 reports, they need not), or the error that ended
// them; every rank returns, none is left waiting.
ReproduceOutcome run_reproduce(const ReproduceOptions& options);

// Thrown on a rank other than 0 when rank 0 ended the study with an error (it reports it).
struct StudyRanksEnded : std::runtime_error {
  StudyRanksEnded() : std::runtime_error("rank 0 ended the study with an error") {}
};

}  // namespace quadtune

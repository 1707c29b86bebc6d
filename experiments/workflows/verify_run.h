// `quadtune verify` above the verification library: the campaign built from the experiment file
// and the flags, the batch loop (checkpoint, resume, sequential stopping, MPI ranks), and the files
// of docs/outputs.md ("verify"): runs.csv, summary.csv, comparison.csv, report.md,
// metrics.png, improvements.png, runs/<run>-<controller>/timeseries.csv and the manifest's part.
//
// The loop, in order, for every batch (runs [first, last), `batch` runs, in run order):
//   1. rank 0 decides: fly the next batch, or stop (runs reached; with --until-halfwidth every
//      half-width below X |mean| or max_runs reached; a stop signal);
//   2. every rank flies its share of the batch (rank r: runs [first + r L / K, first + (r+1) L / K)
//      of the L runs, K ranks), every controller, with fly_runs (OpenMP);
//   3. the records are gathered to rank 0 bit-exactly (serialize_records) and appended, with
//      fsync, to the checkpoint (on a helper thread while the next batch flies; the loop waits for
//      every write before it returns, also when interrupted).
//   4. with a checkpoint (rank 0 of the command), the batch is then dropped: the checkpoint's
//      records.bin is the campaign's only copy of its records, read back a block at a time by
//      everything that needs them (records_in_file: the sequential-stopping test, then every file
//      of the result), so memory never holds the campaign (README, "verify", Memory).
// Every decision is a function of the records so far, so the run count, the records and so every
// byte of runs.csv, summary.csv and comparison.csv are the same for any --threads, any number of
// ranks, and a campaign interrupted and resumed.
//
// Checkpoint (the resume state): the folder `<parent>/.<name>.resume/` beside --out (outside the
// staging folder, so a kill leaves it), under the output folder's lock:
//   fingerprint.json  the campaign's identity (identity_of: the fingerprint without the run
//                     counts, what changes the record of a run) and its SHA-256, written once
//                     (atomically) when the campaign starts;
//   records.bin       "quadtune-verify-checkpoint 3\n" <identity sha256> "\n", then one block
//                     per batch: u64 magic "QTBATCH2", i64 first, i64 last, i64 n_records,
//                     n_records x record_bytes(n_draws) (serialize_records), the payload's SHA-256
//                     (64 hex characters); integers little-endian. A block is appended and fsync'd after
//                     its batch; one cut short by a kill fails its length or hash and is dropped
//                     (and the file truncated) on --resume. A complete block is then range-checked
//                     record by record (run and controller in fly_runs' order, status 0 or 1,
//                     finite draws); one that fails is refused (ConfigError), never read.
// After a successful commit the folder is removed; the result keeps the records as records.bin
// (the same format, one block per `batch` runs), which is what extends a finished campaign:
// `--resume` with a larger --runs (or --until-halfwidth/--max-runs) and the same identity starts a
// checkpoint from it and flies only the runs beyond. A run's record depends on the identity alone,
// never on the run count or the batch size, so the extended result is byte-identical to a campaign
// of that size from the start.
#pragma once

#include <atomic>
#include <cstdint>
#include <filesystem>
#include <functional>
#include <optional>
#include <span>
#include <string>
#include <utility>
#include <vector>

#include <nlohmann/json.hpp>

#include "experiments/io/config.h"
#include "experiments/io/output_folder.h"
#include "verification/campaign.h"
#include "verification/summary.h"

namespace quadtune {

// What the command line asked for; each flag that is set overrides the [verify] section.
struct VerifyRequest {
  std::filesystem::path experiment;
  std::optional<std::vector<std::string>> controllers;  // --controllers a,b,c
  std::vector<std::string> variants;                    // --variant NAME=CONTROLLER[:FILE[,FILE...]]
  std::vector<std::string> draws;                       // --draw KEY=SPEC
  std::optional<long> runs, batch, max_runs;
  std::optional<std::int64_t> seed;
  std::optional<std::string> ci;  // t | bca | both
  std::optional<double> confidence, until_halfwidth;
  std::optional<long> prior_flights;          // --prior-flights K (verification/prior_flights.h)
  std::optional<std::string> prior_learning;  // --prior-learning on | frozen
  std::vector<long> save_timeseries;          // run indices
  std::vector<std::string> set;               // --set k=v (every controller)
  std::vector<std::filesystem::path> params;  // --params FILE (every controller)
  std::vector<std::string> params_for;        // --params-for CONTROLLER=FILE
  std::filesystem::path out;                  // empty: results/verify/<name>-seed<N>
};

// With drawn keys, the runs whose scenarios make_verify_setup checks before anything is written.
inline constexpr long kDrawnRunsChecked = 1000;

struct VerifySetup {
  CampaignSettings settings;
  // One entry per variant, in settings.controllers order.
  std::vector<Experiment> experiments;
  std::vector<Scenario> bases;                                     // experiments[j].scenario
  std::vector<std::vector<std::filesystem::path>> variant_params;  // --variant's files
  std::vector<std::filesystem::path> params_for;                   // --params-for's file; empty: none
  std::vector<long> save_timeseries;  // sorted, unique, each in [0, settings.runs)
  std::filesystem::path out;
  nlohmann::json fingerprint;  // fingerprint_of(*this)
  std::string fingerprint_sha256;
  nlohmann::json identity;  // identity_of(fingerprint): the checkpoint's
  std::string identity_sha256;
  long max_runs() const { return settings.until_halfwidth > 0.0 ? settings.max_runs : settings.runs; }
};

// Loads the experiment once per variant (--set plus experiment.controller; --params, then the
// variant's files, then its --params-for file), applies the flags over the [verify] section and
// validates everything before anything runs. Throws ConfigError naming the flag, the value and
// what is allowed (exit 2).
//
// Variants: with --variant, the campaign's variants are the --controllers given (each named after
// its controller, none when the flag is absent: the [verify] controllers are not used), then
// each --variant in the order given. --draw KEY=SPEC replaces a [verify.draw] of the same key.
VerifySetup make_verify_setup(const VerifyRequest& request);

// Everything that changes the results: the tool (version, git commit), each controller's resolved
// configuration hash (experiment file, --params, --params-for, --set), and the campaign settings
// (controllers, runs, seed, mass and weight-change-time draws, noise, disturbances, confidence,
// ci, bootstrap_resamples, batch, until_halfwidth, max_runs). Not --threads, --quiet, --out,
// --save-timeseries (time series are re-flown from the records' draws at the end).
nlohmann::json fingerprint_of(const VerifySetup& s);
// The fingerprint without campaign.runs, max_runs, until_halfwidth and batch: what a checkpoint
// must match to be continued (the records of runs 0..n-1 do not depend on them).
nlohmann::json identity_of(const nlohmann::json& fingerprint);

// RunRecords <-> bytes, bit-exact (memcpy of every field, little-endian), for the checkpoint and
// the MPI gather: kRecordBytes, then the record's drawn key values (8 bytes each, n_draws =
// CampaignSettings::draws.size()). deserialize_records throws std::runtime_error for a size that
// is not a whole number of records and for a status other than 0 (ok) or 1 (diverged).
inline constexpr std::size_t kRecordBytes = 8 * 4 + 4 * 2 + 8 + 4 + 8 + 8 * kNumChannels * 7;
inline constexpr std::size_t record_bytes(std::size_t n_draws) { return kRecordBytes + 8 * n_draws; }
std::string serialize_records(std::span<const RunRecord> records);
std::vector<RunRecord> deserialize_records(const std::string& bytes, std::size_t n_draws = 0);

// What a records.bin held when it was read: its complete runs and, summed over their records, the
// prior flights that diverged (the manifest's prior_flights.diverged).
struct RecordTally {
  long runs = 0;
  long prior_diverged = 0;
};

// The checkpoint of a campaign (see the file comment). Used on rank 0 only, under the output
// folder's lock.
class Checkpoint {
 public:
  static std::filesystem::path dir_for(const std::filesystem::path& out);
  // Starts afresh: removes an earlier state, writes fingerprint.json (the fingerprint, its
  // SHA-256 and `resolved`: each controller's resolved configuration, resolved_configs(), which
  // names the keys that changed when a resume is refused) and the header of records.bin.
  static Checkpoint create(const std::filesystem::path& out, const nlohmann::json& fingerprint,
                           const std::string& sha256, const nlohmann::json& resolved);
  // Opens an existing state and reads its complete batches, one block in memory at a time, into
  // `records` (in run order; nullptr: checked and tallied in opened() only, what run_campaign
  // needs); an incomplete trailing block is dropped. nullopt when there is none. Throws ConfigError when its
  // fingerprint differs from `fingerprint`, naming the parts that differ, and when a complete
  // block holds a record out of place or out of range (an altered or foreign checkpoint).
  static std::optional<Checkpoint> open(const std::filesystem::path& out, const nlohmann::json& fingerprint,
                                        const std::string& sha256, const nlohmann::json& resolved,
                                        std::size_t n_controllers, std::size_t n_draws,
                                        std::vector<RunRecord>* records);
  // A finished campaign's records.bin in `out` (the result of an earlier campaign of this
  // identity) as a new checkpoint holding its complete blocks, read into `records` (nullptr: as
  // for open) and copied a piece at a time: the extension
  // of a finished campaign. nullopt when `out` holds no records.bin of this identity; ConfigError
  // (and no checkpoint) when its records are out of place.
  static std::optional<Checkpoint> from_result(const std::filesystem::path& out,
                                               const nlohmann::json& identity, const std::string& sha256,
                                               const nlohmann::json& resolved, std::size_t n_controllers,
                                               std::size_t n_draws, std::vector<RunRecord>* records);
  // Appends the batch [first, last) (write, fsync).
  void append(std::span<const RunRecord> records, long first, long last);
  void remove();
  const std::filesystem::path& dir() const { return dir_; }
  std::filesystem::path records_file() const { return dir_ / "records.bin"; }
  // What records.bin held when the checkpoint was opened or made (appends do not change it).
  const RecordTally& opened() const { return opened_; }

 private:
  // Appends whole blocks to records.bin (write, fdatasync), through the file created or opened.
  void append_bytes(const std::string& blocks);
  std::filesystem::path dir_;
  // records.bin as created or opened: an append checks that the name still holds this file (a
  // link or another file swapped in meanwhile is refused, never written through).
  unsigned long long dev_ = 0, ino_ = 0;
  RecordTally opened_;
};

// The records of runs [0, runs) of a records.bin (a checkpoint's or a result's) as a RecordPass
// (verification/summary.h): each pass reads the file again, one block in memory at a time. The
// blocks' layout is checked, not their hashes (the file was checked when opened, or written by
// this process since). A pass throws std::runtime_error when the file holds fewer runs.
RecordPass records_in_file(const std::filesystem::path& path, std::size_t n_controllers, std::size_t n_draws,
                           long runs);

// Each controller's resolved configuration by name ({"pid": {...}, ...}): Experiment::resolved.
nlohmann::json resolved_configs(const VerifySetup& s);

// Which parts of two fingerprints differ ("campaign.runs: 12 then, 8 now; ..."), for messages.
// With both resolved configurations (resolved_configs) a changed experiment is named by its keys
// ("weight_change.factor: 1.1 then, 1.2 now (fel, fuzzy_pid, pid)", controllers in name order) instead of by
// its hash.
std::string fingerprint_difference(const nlohmann::json& then, const nlohmann::json& now,
                                   const nlohmann::json& resolved_then = nullptr,
                                   const nlohmann::json& resolved_now = nullptr);

// The ranks of a campaign. The default is one process; experiments/cli/mpi_comm.h has MPI's.
class CampaignComm {
 public:
  virtual ~CampaignComm() = default;
  virtual int rank() const { return 0; }
  virtual int size() const { return 1; }
  // Rank 0's `bytes` on every rank.
  virtual void broadcast(std::string& /*bytes*/) {}
  // Every rank's `mine`, concatenated in rank order, on rank 0; "" on the others.
  virtual std::string gather(const std::string& mine) { return mine; }
};
int broadcast_int(CampaignComm& comm, int value);  // rank 0's value on every rank

struct CampaignHooks {
  int threads = 0;                                      // per rank; 0: all cores
  const std::atomic<bool>* stop = nullptr;              // polled between batches (rank 0)
  std::function<void(long done, long total)> progress;  // after each batch (rank 0)
  std::atomic<long>* flights = nullptr;                 // flights landed on this rank, as they land
};

struct CampaignOutcome {
  long runs = 0;          // complete runs (every controller)
  long resumed_runs = 0;  // of which read from the checkpoint
  bool interrupted = false;
  std::string stop_reason;
  std::optional<HalfwidthCheck> last_check;  // --until-halfwidth: the last test
  // Rank 0: records[run * n_controllers + j], or empty with the records in records_file (a
  // campaign with a checkpoint: see run_campaign); outcome_records reads either.
  std::vector<RunRecord> records;
  std::filesystem::path records_file;
  long prior_diverged = 0;                   // rank 0: summed over every record
  double wall_seconds = 0.0;                 // the batch loop (flights, gathers, checkpoints)
  double checkpoint_seconds =
      0.0;  // of which waiting for checkpoint writes (rank 0; they overlap the flights)
};

// The batch loop. All ranks call it. `checkpoint` (rank 0; null on the others) is appended after
// each batch, and then holds the records: those it held when opened (its opened() runs are the
// resumed ones; `initial` must be empty) and each batch flown, which memory keeps only until
// written (the outcome's records_file is its records.bin, removed with the checkpoint). Without a
// checkpoint (the Python module) the records are kept in the outcome's `records`, after
// `initial` (a whole number of runs).
CampaignOutcome run_campaign(const VerifySetup& s, std::vector<RunRecord> initial, Checkpoint* checkpoint,
                             CampaignComm& comm, const CampaignHooks& hooks);
// Rank 0: the outcome's records, in memory or in its records_file; `o` must outlive the pass.
RecordPass outcome_records(const VerifySetup& s, const CampaignOutcome& o);

// records.bin of a result: the checkpoint's format, one block per `batch` runs (canonical: the same
// bytes however the campaign was interrupted, resumed or extended).
void write_records_bin(const std::filesystem::path& path, const VerifySetup& s,
                       std::span<const RunRecord> records, long runs);
void write_records_bin(const std::filesystem::path& path, const VerifySetup& s, const RecordPass& records,
                       long runs);

// runs.csv: run,controller,seed,mass_factor,status,channel,metric,value (outputs.md), then the
// extension columns weight_change_time,t_end,prior_flights,prior_learning,prior_diverged;
// streamed to `path` (atomic).
void write_runs_csv(const std::filesystem::path& path, const VerifySetup& s,
                    std::span<const RunRecord> records, long runs);
void write_runs_csv(const std::filesystem::path& path, const VerifySetup& s, const RecordPass& records,
                    long runs);
// The same text handed to `write` in blocks of about 1 MiB (the Python module reads it in memory).
void runs_csv(const VerifySetup& s, std::span<const RunRecord> records, long runs,
              const std::function<void(const std::string&)>& write);
void runs_csv(const VerifySetup& s, const RecordPass& records, long runs,
              const std::function<void(const std::string&)>& write);
// summary.csv: controller,channel,metric,n,mean,std,ci_low,ci_high,ci_method,confidence.
std::string summary_csv(const VerifySetup& s, std::span<const SummaryRow> rows);
// comparison.csv: baseline,candidate,channel,metric,n_pairs,improvement_pct,ci_low,ci_high,p_value.
std::string comparison_csv(const VerifySetup& s, std::span<const ComparisonRow> rows);

// Re-flies run `run` of controller j through simulate() with a TimeseriesCsvSink into
// folder.path("runs/<run>-<controller>/timeseries.csv") (its scenario is exactly the campaign's:
// the metrics must come out bit-equal to the record, else std::runtime_error).
void write_timeseries(OutputFolder& folder, const VerifySetup& s, const RecordPass& records, int threads);

// Draws metrics.png and improvements.png (one gnuplot process) in `dir`, the staging folder; its
// data files are written there and removed again. Touches nothing else, so it may run beside the
// other writers. `files`: the figures drawn (for OutputFolder::add); `error`: "" or what went
// wrong (a figure is never fatal).
struct FiguresResult {
  std::string error;
  std::vector<std::string> files;
};
FiguresResult draw_verify_figures(const std::filesystem::path& dir, const VerifySetup& s,
                                  const RecordPass& records, long runs,
                                  std::span<const ComparisonRow> comparisons);

// The paired RMSE comparisons as a text table for the terminal: one row per (baseline, candidate)
// pair, one column per channel, "improvement [low, high]" in %. "" with one variant.
std::string paired_rmse_table(const VerifySetup& s, std::span<const ComparisonRow> comparisons);

std::string verify_report(const VerifySetup& s, const CampaignOutcome& o, std::span<const SummaryRow> summary,
                          std::span<const ComparisonRow> comparisons, const std::string& command,
                          const std::string& plot_error);

// The manifest's verify part: settings, fingerprint, runs, stopping, failures, bootstrap seeding
// (prior flights diverged: the outcome's prior_diverged).
nlohmann::json verify_manifest(const VerifySetup& s, const CampaignOutcome& o,
                               std::span<const SummaryRow> summary);

}  // namespace quadtune

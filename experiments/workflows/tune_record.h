// The record of a tune search, what `tune --resume` continues from (docs/outputs.md "tune").
//
// Every evaluation is recorded exactly: its x (bit for bit, as the search asked for it), cost,
// diverged count, per-term costs, a new best's validation cost, and, when a Ceres stage may ask
// for them, the residuals. Replayed to the search (run_tuning's `replay`), the record answers the
// objective while the search asks for the same points, so a resumed search is byte-identical to
// an uninterrupted one of the same budget (tuning/search.h: the sequence is deterministic).
//
// Where it is kept, under the output folder's lock:
//   - while the search runs: the checkpoint folder `<parent>/.<name>.resume/` beside --out
//     (fingerprint.json: the fingerprint, its SHA-256, the budget and the resolved configurations;
//     evaluations.txt: appended after every evaluation, fdatasync'd at most once a second), so a
//     kill leaves it;
//   - in the result: --out/evaluations.txt (the same bytes), so that a finished or SIGINT-ed
//     search can be extended; the checkpoint is removed after the commit.
// --resume reads the checkpoint if there is one, else --out's evaluations.txt; a record whose
// fingerprint differs is refused (ConfigError, naming what changed).
#pragma once

#include <chrono>
#include <cstddef>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "experiments/workflows/tune_run.h"
#include "tuning/tune.h"

namespace quadtune {

inline constexpr const char* kTuneRecordFile = "evaluations.txt";

// Everything that decides the sequence of evaluations and their costs except the budget: the
// tool (version, git commit), each experiment's resolved configuration hash (experiment files,
// --params, --set), the parameters (key, bounds, scale, start), the objective, the constraints, the training
// and validation sets, the algorithms and the search seed. Not --budget, --max-time, --threads,
// --quiet, --out.
nlohmann::json tune_fingerprint(const TuneSetup& s);
// {experiment name: its resolved configuration}: names the changed keys when a resume is refused.
nlohmann::json tune_resolved(const TuneSetup& s);
// Residuals are recorded when a stage is Ceres (NLopt never reads them).
bool record_residuals(const TuneSetup& s);

// evaluations.txt: the header "quadtune-tune-record 1 <fingerprint SHA-256>\n", then one line per
// evaluation, in order:
//   <evaluation, 1-based>;<x>;<cost>;<n_diverged>;<terms>;<validation cost or empty>;<residuals or
//   empty>[;<constraint violations, with constraints only>];<check>
// lists comma-separated, every double as a hex float (std::to_chars hex: exact, "inf", "nan"),
// <check> the first 16 hex digits of the SHA-256 of the line before ";<check>".
std::string record_header(const std::string& sha256);
std::string record_line(const TuneEvaluation& e, bool with_residuals);
// The evaluations of a record's text. A last line cut short (no newline, or its check fails) is
// dropped when `torn_tail_ok` (a checkpoint a kill interrupted); any other malformed line throws
// ConfigError naming `file` and the line. `complete_bytes`: the length of the text read.
std::vector<RecordedEvaluation> parse_record(const std::string& text, const std::string& sha256,
                                             std::size_t n_params, std::size_t n_terms, bool residuals,
                                             const std::filesystem::path& file, bool torn_tail_ok,
                                             std::size_t* complete_bytes = nullptr,
                                             std::size_t n_constraints = 0);

// The checkpoint folder of a running search (see the file comment). Its evaluations.txt stays open
// for the search's lifetime: every write goes to the file created here.
class TuneCheckpoint {
 public:
  static std::filesystem::path dir_for(const std::filesystem::path& out);
  // Replaces an earlier checkpoint (only one of ours: a folder holding nothing but its two files)
  // with one holding `record` (the header and the lines of the evaluations so far), written
  // atomically, so a kill at any moment leaves the old record or the new one.
  static TuneCheckpoint create(const std::filesystem::path& out, const nlohmann::json& info,
                               const std::string& record, std::size_t lines);
  TuneCheckpoint(TuneCheckpoint&& o) noexcept;
  TuneCheckpoint& operator=(TuneCheckpoint&&) = delete;
  ~TuneCheckpoint();
  // Records evaluation `index` (0-based): a record that goes further (a resumed search that left
  // it) is cut to `index` lines first. write, and fdatasync when kSyncInterval has passed since
  // the last one: a kill loses nothing written (it is in the page cache), a power cut at most the
  // evaluations of that last interval, which --resume flies again (a torn last line is dropped);
  // syncing every evaluation would cost ~5 ms each on this project's disks.
  static constexpr std::chrono::milliseconds kSyncInterval{1000};
  void put(long index, const std::string& line);
  void remove();
  const std::filesystem::path& dir() const { return dir_; }

 private:
  TuneCheckpoint() = default;
  std::filesystem::path dir_;
  int fd_ = -1;
  std::vector<std::size_t> ends_;  // byte offset after the header (ends_[0]) and after each line
  std::chrono::steady_clock::time_point synced_;  // the last fdatasync (or the creation)
};

// What `tune` continues from, decided under the output folder's lock.
struct TuneResume {
  std::optional<TuneCheckpoint> checkpoint;  // created here, holding `replay`
  std::vector<RecordedEvaluation> replay;
  std::string source;             // "" (a fresh search), "checkpoint" or "output folder"
  bool already_complete = false;  // a finished search of this budget: nothing to do
  std::string note;               // for stderr ("" when there is nothing to say)
  nlohmann::json fingerprint;     // tune_fingerprint
  std::string fingerprint_sha256;
};

// Without `resume`: a fresh checkpoint (an earlier one is discarded, with a note). With it: the
// record of the checkpoint beside `out`, else of `out`'s own evaluations.txt (a tune result),
// else none (a fresh search, with a note). The budget: when `budget_given`, s's, which must be at
// least the record's evaluation count; otherwise the record's (set into s). Throws ConfigError
// (exit 2) for a record of another search (naming what changed), a foreign --out, a smaller
// budget or a malformed record.
TuneResume prepare_tune_resume(TuneSetup& s, const std::filesystem::path& out, bool resume,
                               bool budget_given);

// The manifest's part (under "tune"): fingerprint, its SHA-256, where the search resumed from.
nlohmann::json tune_record_manifest(const TuneResume& r, const TuneResult& result);

}  // namespace quadtune

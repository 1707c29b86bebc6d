// What every command shares: exit codes, the stop signals, the progress line, error reporting.
// Each command is a thin file (cli/<command>.cpp) that declares its options on a CLI11
// subcommand and calls a library; policy lives in the libraries.
#pragma once

#include <atomic>
#include <chrono>
#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <memory>
#include <mutex>
#include <string>

namespace CLI {
class App;
class Validator;
}  // namespace CLI

namespace quadtune {
class CampaignComm;
}  // namespace quadtune

namespace quadtune::cli {

// Exit codes of every command (README):
inline constexpr int kExitOk = 0;
inline constexpr int kExitIoError = 1;        // an I/O error (message says which file)
inline constexpr int kExitBadInput = 2;       // invalid input: file, line or key, found, expected
inline constexpr int kExitDiverged = 3;       // simulate: the flight diverged (files written)
inline constexpr int kExitInfeasible = 3;     // tune: no evaluated point met the constraints (files written)
inline constexpr int kExitInterrupted = 130;  // SIGINT (128 + 2)
inline constexpr int kExitTerminated = 143;   // SIGTERM (128 + 15)

// The check of every integer flag (simulate --seed, --timeseries every N; tune --seed, --budget,
// --threads; ...): plain decimal digits, a '-' only where lo < 0, nothing else -- no '+', no
// spaces, no leading zeros ("010" is not octal here), no "0x" -- and a value in [lo, hi] (a value
// beyond the 64-bit range is refused, never clamped). Use: add_option(...)->check(DecimalInteger(0, 100)).
// CLI11 shows a failure as "--seed: found "010", expected a decimal integer in [0, ...]".
CLI::Validator DecimalInteger(std::int64_t lo, std::int64_t hi);
// The same test on a string ("" when `text` is valid, else "found ..., expected ..."), for flags
// whose value is parsed by hand.
// A command-line argument as a message shows it: quoted, at most 40 characters, control
// characters as '?'.
std::string shown_argument(const std::string& text);

// Refuses an empty value ("--out \"\"" would otherwise mean the default folder).
CLI::Validator NonEmptyPath();

std::string check_decimal_integer(const std::string& text, std::int64_t lo, std::int64_t hi,
                                  std::int64_t* value = nullptr);

// SIGINT and SIGTERM set a flag instead of killing the process; long work polls it and stops
// cleanly. A second signal kills at once (the default action is restored by the first).
void install_stop_handlers();
const std::atomic<bool>& stop_flag();
bool stop_requested();
int stop_exit_code();  // 130 or 143, by the signal received
// A command stopped by SIGINT or SIGTERM before committing `out`: says so (the folder keeps its
// previous result) and returns stop_exit_code().
int interrupted(const std::string& command, const std::filesystem::path& out);

// Thrown by a sink or loop that saw the stop flag.
struct Interrupted {};

// How long work shows its progress on stderr (--progress, --progress-interval of tune, verify,
// identify and reproduce; docs in the README):
//   auto   a live line redrawn in place when stderr is a terminal, else as plain;
//   plain  one line "quadtune <what>: done/total, rate/s, ETA s[, detail]" every interval;
//   jsonl  one JSON object per line every interval: {"what", "done", "total", "elapsed_s",
//          "rate_per_s", "eta_s", "detail"} (total, eta_s null when unknown), for scripts;
//   none   nothing (as --quiet).
// plain writes a last line when the work ends after at least one line; jsonl always.
enum class ProgressMode { kAuto, kPlain, kJsonl, kNone };
struct ProgressOptions {
  ProgressMode mode = ProgressMode::kAuto;
  double interval_s = 10.0;  // plain and jsonl: seconds between lines
};
// Declares --progress and --progress-interval on a command, read into `o`.
void add_progress_options(CLI::App* command, ProgressOptions& o);

// The progress of one piece of work (ProgressOptions), silent when `enabled` is false (--quiet, or
// an MPI rank other than 0). Thread-safe: a ticker thread may call update() while another works.
class Progress {
 public:
  Progress(const ProgressOptions& o, bool enabled, std::string what);
  ~Progress();
  // done of total units (total 0: unknown); `detail` is appended.
  void update(long done, long total, const std::string& detail = "");
  void finish();

 private:
  void emit(long done, long total, const std::string& detail, bool last);

  ProgressMode mode_;  // kAuto resolved: terminal (kAuto), kPlain, kJsonl or kNone
  double interval_s_;
  std::string what_;
  std::chrono::steady_clock::time_point start_, last_;
  bool drawn_ = false;
  long done_ = 0, total_ = 0;
  std::string detail_;
  std::mutex m_;
};

// "quadtune <command>: <message>" on stderr.
void error(const std::string& command, const std::string& message);

// Call from a catch block: reports the exception being handled as "quadtune <command>: <what>"
// (when `report`) and returns its exit code -- kExitBadInput for invalid input (ConfigError,
// std::invalid_argument) and for an output folder that is locked or not quadtune's
// (OutputFolderError), kExitIoError for anything else.
int exit_code_of_current_exception(const std::string& command, bool report = true);

// The ranks of this process (verify, tune and reproduce under mpirun): MPI_COMM_WORLD when an
// MPI launcher started it (experiments/cli/mpi_comm.h, built when CMake finds MPI), else one process. Throws
// std::runtime_error when MPI cannot start.
std::unique_ptr<CampaignComm> make_comm();
// Every rank read the files itself: all go on only if all could (a file missing on one machine
// must not leave the others waiting). Rank 0 reports its own error; another rank reports its
// error when rank 0 had none. Returns the worst exit code of all ranks, on every rank.
int agree_on_setup(CampaignComm& comm, const std::string& command, int code, const std::string& setup_error);

// The command line as one shell-quoted string (for manifests).
std::string command_line(int argc, char** argv);

}  // namespace quadtune::cli

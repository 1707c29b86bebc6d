#include "experiments/cli/common.h"
#include "experiments/workflows/verify_run.h"
#ifdef QUADTUNE_HAVE_MPI
#include "experiments/cli/mpi_comm.h"
#endif

#include <charconv>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <cstring>
#include <cstdlib>
#include <stdexcept>
#include <string_view>
#include <utility>

#include <unistd.h>
#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include "experiments/io/config.h"
#include "experiments/io/output_folder.h"

namespace quadtune::cli {
namespace {
std::atomic<bool> g_stop{false};  // the one piece of process state: written by the signal handler
std::atomic<int> g_signal{0};

extern "C" void on_stop_signal(int sig) {
  g_signal.store(sig);
  g_stop.store(true);
  std::signal(sig, SIG_DFL);  // a second signal ends the process at once
}
}  // namespace

std::string shown_argument(const std::string& text) {
  std::string shown = "\"";
  for (char c : text.substr(0, 40)) shown += (static_cast<unsigned char>(c) < 0x20) ? '?' : c;
  return shown + (text.size() > 40 ? "...\"" : "\"");
}

std::string check_decimal_integer(const std::string& text, std::int64_t lo, std::int64_t hi,
                                  std::int64_t* value) {
  const std::string expected =
      "expected a decimal integer in [" + std::to_string(lo) + ", " + std::to_string(hi) + "]";
  const std::string shown = shown_argument(text);
  std::string_view d = text;
  const bool negative = !d.empty() && d.front() == '-';
  if (negative) d.remove_prefix(1);
  bool ok = !d.empty() && d.find_first_not_of("0123456789") == std::string_view::npos;
  if (ok && d.size() > 1 && d.front() == '0') ok = false;  // "010": not octal, not decimal either
  if (ok && negative && (d == "0" || lo >= 0)) ok = false;
  if (!ok) return "found " + shown + ", " + expected;
  std::int64_t v = 0;
  const auto r = std::from_chars(text.data(), text.data() + text.size(), v);
  if (r.ec == std::errc::result_out_of_range)
    return "found " + text + " (beyond the 64-bit integer range), " + expected;
  if (r.ec != std::errc() || r.ptr != text.data() + text.size()) return "found " + shown + ", " + expected;
  if (v < lo || v > hi) return "found " + text + ", " + expected;
  if (value) *value = v;
  return "";
}

CLI::Validator DecimalInteger(std::int64_t lo, std::int64_t hi) {
  return CLI::Validator([lo, hi](std::string& s) { return check_decimal_integer(s, lo, hi); },
                        "INT in [" + std::to_string(lo) + ", " + std::to_string(hi) + "]", "DecimalInteger");
}

CLI::Validator NonEmptyPath() {
  return CLI::Validator(
      [](std::string& s) { return s.empty() ? std::string("found \"\", expected a path") : std::string(); },
      "PATH", "NonEmptyPath");
}

void install_stop_handlers() {
  std::signal(SIGINT, on_stop_signal);
  std::signal(SIGTERM, on_stop_signal);
}

const std::atomic<bool>& stop_flag() { return g_stop; }
bool stop_requested() { return g_stop.load(); }
int stop_exit_code() { return g_signal.load() == SIGTERM ? kExitTerminated : kExitInterrupted; }

int interrupted(const std::string& command, const std::filesystem::path& out) {
  error(command, "interrupted; nothing written (" + out.string() + " keeps its previous result)");
  return stop_exit_code();
}

void add_progress_options(CLI::App* command, ProgressOptions& o) {
  static constexpr std::pair<const char*, ProgressMode> kModes[] = {{"auto", ProgressMode::kAuto},
                                                                    {"plain", ProgressMode::kPlain},
                                                                    {"jsonl", ProgressMode::kJsonl},
                                                                    {"none", ProgressMode::kNone}};
  command
      ->add_option_function<std::string>(
          "--progress",
          [&o](const std::string& v) {
            for (const auto& [name, mode] : kModes)
              if (v == name) o.mode = mode;
          },
          "auto (a live line on a terminal, else plain), plain (a line every --progress-interval), "
          "jsonl (a JSON object per line), none")
      ->check(CLI::Validator(
          [](const std::string& v) {
            for (const auto& [name, mode] : kModes)
              if (v == name) return std::string();
            return "found " + shown_argument(v) + ", expected one of auto, plain, jsonl, none";
          },
          "MODE", "ProgressMode"))
      ->default_str("auto");
  command
      ->add_option("--progress-interval", o.interval_s,
                   "Seconds between the lines of --progress plain and jsonl (default 10)")
      ->check(CLI::Validator(
          [](const std::string& s) {
            char* end = nullptr;
            const double v = std::strtod(s.c_str(), &end);
            return (end != s.c_str() && *end == '\0' && std::isfinite(v) && v >= 0.01 && v <= 86400.0)
                       ? std::string()
                       : "found " + shown_argument(s) + ", expected a number of seconds in [0.01, 86400]";
          },
          "SECONDS", "ProgressInterval"));
}

Progress::Progress(const ProgressOptions& o, bool enabled, std::string what)
    : mode_(!enabled                        ? ProgressMode::kNone
            : o.mode != ProgressMode::kAuto ? o.mode
            : ::isatty(STDERR_FILENO)       ? ProgressMode::kAuto
                                            : ProgressMode::kPlain),
      interval_s_(o.interval_s),
      what_(std::move(what)),
      start_(std::chrono::steady_clock::now()),
      last_(start_) {}

Progress::~Progress() { finish(); }

void Progress::update(long done, long total, const std::string& detail) {
  if (mode_ == ProgressMode::kNone) return;
  const std::lock_guard<std::mutex> lock(m_);
  done_ = done;
  total_ = total;
  detail_ = detail;
  const auto now = std::chrono::steady_clock::now();
  const auto wait = mode_ == ProgressMode::kAuto ? std::chrono::duration<double>(0.1)
                                                 : std::chrono::duration<double>(interval_s_);
  // The live line: at most 10 times a second, and at the end; the others: once per interval.
  if (mode_ == ProgressMode::kAuto ? (drawn_ && now - last_ < wait && done != total) : now - last_ < wait)
    return;
  last_ = now;
  emit(done, total, detail, false);
}

void Progress::emit(long done, long total, const std::string& detail, bool last) {
  const double el = std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
  const double rate = el > 0 ? static_cast<double>(done) / el : 0.0;
  const bool eta = total > 0 && rate > 0;
  if (mode_ == ProgressMode::kJsonl) {
    nlohmann::json j = {
        {"what", what_},
        {"done", done},
        {"total", total > 0 ? nlohmann::json(total) : nlohmann::json()},
        {"elapsed_s", el},
        {"rate_per_s", rate},
        {"eta_s", eta ? nlohmann::json(static_cast<double>(total - done) / rate) : nlohmann::json()},
        {"detail", detail}};
    if (last) j["finished"] = true;
    std::fprintf(stderr, "%s\n", j.dump().c_str());
    std::fflush(stderr);
    drawn_ = true;
    return;
  }
  std::string line = what_ + ": " + std::to_string(done);
  if (total > 0) line += "/" + std::to_string(total);
  char buf[64];
  std::snprintf(buf, sizeof buf, ", %.1f/s", rate);
  line += buf;
  if (eta && !last) {
    std::snprintf(buf, sizeof buf, ", ETA %.0f s", static_cast<double>(total - done) / rate);
    line += buf;
  }
  if (last) {
    std::snprintf(buf, sizeof buf, ", done in %.1f s", el);
    line += buf;
  }
  if (!detail.empty()) line += ", " + detail;
  if (mode_ == ProgressMode::kAuto)
    std::fprintf(stderr, "\r\033[K%s", line.c_str());
  else
    std::fprintf(stderr, "quadtune %s\n", line.c_str());
  std::fflush(stderr);
  drawn_ = true;
}

void Progress::finish() {
  if (mode_ == ProgressMode::kNone) return;
  const std::lock_guard<std::mutex> lock(m_);
  if (mode_ == ProgressMode::kAuto) {
    if (drawn_) std::fprintf(stderr, "\r\033[K");
  } else if (drawn_ || (mode_ == ProgressMode::kJsonl && done_ > 0)) {
    emit(done_, total_, detail_, true);  // plain: only after a line (a short run stays silent)
  }
  drawn_ = false;
  mode_ = ProgressMode::kNone;  // once
}

void error(const std::string& command, const std::string& message) {
  std::fprintf(stderr, "quadtune %s: %s\n", command.c_str(), message.c_str());
}

int exit_code_of_current_exception(const std::string& command, bool report) {
  std::string what = "unknown error";
  int code = kExitIoError;
  try {
    throw;
  } catch (const ConfigError& e) {
    what = e.what();
    code = kExitBadInput;
  } catch (const OutputFolderError& e) {
    what = e.what();
    code = kExitBadInput;
  } catch (const std::invalid_argument& e) {
    what = e.what();
    code = kExitBadInput;
  } catch (const std::exception& e) {
    what = e.what();
  } catch (...) {}
  what = readable_paths(std::move(what));  // files of a result are written through a descriptor
  if (report) error(command, what);
  return code;
}

std::string command_line(int argc, char** argv) {
  auto quote = [](const std::string& s) {
    if (!s.empty() &&
        s.find_first_not_of("abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789_-./=:,+") ==
            std::string::npos)
      return s;
    std::string q = "'";
    for (char c : s) q += (c == '\'') ? std::string("'\\''") : std::string(1, c);
    return q + "'";
  };
  std::string out;
  for (int i = 0; i < argc; ++i) out += (i ? " " : "") + quote(argv[i]);
  return out;
}

std::unique_ptr<CampaignComm> make_comm() {
#ifdef QUADTUNE_HAVE_MPI
  if (launched_by_mpi()) return make_mpi_comm();
#endif
  return std::make_unique<CampaignComm>();
}

int agree_on_setup(CampaignComm& comm, const std::string& command, int code, const std::string& setup_error) {
  const bool root = comm.rank() == 0;
  const std::string codes = comm.gather(std::string(reinterpret_cast<const char*>(&code), sizeof code));
  int worst = code;
  for (std::size_t i = 0; i + sizeof(int) <= codes.size(); i += sizeof(int)) {
    int c;
    std::memcpy(&c, codes.data() + i, sizeof c);
    if (c != kExitOk) worst = c;
  }
  const int root_code = broadcast_int(comm, code);
  worst = broadcast_int(comm, worst);
  if (code != kExitOk && (root || root_code == kExitOk))
    error(command, (root ? "" : "rank " + std::to_string(comm.rank()) + ": ") + setup_error);
  return worst;
}

}  // namespace quadtune::cli

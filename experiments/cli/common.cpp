#include "experiments/cli/common.h"

#include <charconv>
#include <csignal>
#include <cstdio>
#include <stdexcept>
#include <string_view>

#include <unistd.h>
#include <CLI/CLI.hpp>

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

Progress::Progress(bool enabled, std::string what)
    : enabled_(enabled && ::isatty(STDERR_FILENO)),
      what_(std::move(what)),
      start_(std::chrono::steady_clock::now()) {}

Progress::~Progress() { finish(); }

void Progress::update(long done, long total, const std::string& detail) {
  if (!enabled_) return;
  const auto now = std::chrono::steady_clock::now();
  if (drawn_ && now - last_ < std::chrono::milliseconds(100) && done != total) return;
  last_ = now;
  const double el = std::chrono::duration<double>(now - start_).count();
  const double rate = el > 0 ? static_cast<double>(done) / el : 0.0;
  std::string line = what_ + ": " + std::to_string(done);
  if (total > 0) line += "/" + std::to_string(total);
  char buf[64];
  std::snprintf(buf, sizeof buf, ", %.1f/s", rate);
  line += buf;
  if (total > 0 && rate > 0) {
    std::snprintf(buf, sizeof buf, ", ETA %.0f s", static_cast<double>(total - done) / rate);
    line += buf;
  }
  if (!detail.empty()) line += ", " + detail;
  std::fprintf(stderr, "\r\033[K%s", line.c_str());
  std::fflush(stderr);
  drawn_ = true;
}

void Progress::finish() {
  if (enabled_ && drawn_) std::fprintf(stderr, "\r\033[K");
  drawn_ = false;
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
  // Files of a result are written through the staging folder's descriptor (OutputFolder::path);
  // an I/O error names them by it.
  const std::string anchor = "/proc/self/fd/";
  for (std::size_t at = what.find(anchor); at != std::string::npos; at = what.find(anchor, at)) {
    std::size_t end = at + anchor.size();
    while (end < what.size() && what[end] >= '0' && what[end] <= '9') ++end;
    what.replace(at, end - at, "<the staging folder of --out>");
  }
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

}  // namespace quadtune::cli

#include "experiments/cli/common.h"

#include <csignal>
#include <cstdio>

#include <unistd.h>

namespace quadtune::cli {
namespace {
std::atomic<bool> g_stop{false};    // the one piece of process state: written by the signal handler
std::atomic<int> g_signal{0};

extern "C" void on_stop_signal(int sig) {
  g_signal.store(sig);
  g_stop.store(true);
  std::signal(sig, SIG_DFL);  // a second signal ends the process at once
}
}  // namespace

void install_stop_handlers() {
  std::signal(SIGINT, on_stop_signal);
  std::signal(SIGTERM, on_stop_signal);
}

const std::atomic<bool>& stop_flag() { return g_stop; }
bool stop_requested() { return g_stop.load(); }
int stop_exit_code() { return g_signal.load() == SIGTERM ? kExitTerminated : kExitInterrupted; }

Progress::Progress(bool enabled, std::string what)
    : enabled_(enabled && ::isatty(STDERR_FILENO)), what_(std::move(what)), start_(std::chrono::steady_clock::now()) {}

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

std::string command_line(int argc, char** argv) {
  auto quote = [](const std::string& s) {
    if (!s.empty() && s.find_first_not_of("abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789_-./=:,+") == std::string::npos)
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

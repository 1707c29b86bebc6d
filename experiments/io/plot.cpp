#include "experiments/io/plot.h"

#include <array>
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <string>
#include <vector>

#include <csignal>

#include <fcntl.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

extern char** environ;

namespace quadtune {

std::string png_terminal(const std::string& output, int width, int height) {
  return "set terminal pngcairo size " + std::to_string(width) + "," + std::to_string(height) +
         " font 'Sans,10'\nset output '" + output + "'\n";
}

std::string run_gnuplot(const std::filesystem::path& dir, const std::string& script) {
  const std::filesystem::path sfile = dir / ".plot.gp", efile = dir / ".plot.err";
  {
    std::ofstream s(sfile);
    s << script;
    if (!s) return "cannot write " + sfile.string();
  }
  // posix_spawn, not fork: the child runs no code of this process before exec. A forked child of
  // a multithreaded process runs the pthread_atfork handlers (LLVM's OpenMP runtime allocates in
  // its own), and under AddressSanitizer that allocation could wait forever on a lock another
  // thread held at the fork -- a child stuck with this process's output lock open, found by the
  // kill tests. gnuplot dies with us (a killed command must not leave it writing into its staging
  // folder, which the next run removes): util-linux's setpriv sets its parent-death signal (it
  // is sent when the thread that spawned it ends; that thread waits for it here).
  posix_spawn_file_actions_t fa;
  ::posix_spawn_file_actions_init(&fa);
  ::posix_spawn_file_actions_addchdir_np(&fa, dir.c_str());
  ::posix_spawn_file_actions_addopen(&fa, STDIN_FILENO, "/dev/null", O_RDONLY, 0);
  ::posix_spawn_file_actions_addopen(&fa, STDOUT_FILENO, "/dev/null", O_WRONLY, 0);
  ::posix_spawn_file_actions_addopen(&fa, STDERR_FILENO, ".plot.err", O_WRONLY | O_CREAT | O_TRUNC, 0644);
  const bool setpriv = ::access("/usr/bin/setpriv", X_OK) == 0;
  std::vector<std::string> args =
      setpriv ? std::vector<std::string>{"/usr/bin/setpriv", "--pdeathsig", "KILL", "gnuplot", ".plot.gp"}
              : std::vector<std::string>{"gnuplot", ".plot.gp"};
  std::vector<char*> argv;
  for (auto& a : args) argv.push_back(a.data());
  argv.push_back(nullptr);
  pid_t pid = -1;
  const int rc = ::posix_spawnp(&pid, argv[0], &fa, nullptr, argv.data(), environ);
  ::posix_spawn_file_actions_destroy(&fa);
  int status = 0;
  if (rc == 0)
    while (::waitpid(pid, &status, 0) < 0 && errno == EINTR) {}
  std::string msg;
  std::ifstream e(efile);
  std::string line;
  while (std::getline(e, line) && msg.size() < 400) msg += line + " ";
  std::error_code ec;
  std::filesystem::remove(sfile, ec);
  std::filesystem::remove(efile, ec);
  if (rc == ENOENT || (rc == 0 && WIFEXITED(status) && WEXITSTATUS(status) == 127))
    return "gnuplot not found (install gnuplot-nox: scripts/install-deps.sh)";
  if (rc != 0) return std::string("cannot start gnuplot: ") + std::strerror(rc);
  if (!WIFEXITED(status) || WEXITSTATUS(status) != 0) return "gnuplot failed: " + msg;
  return "";
}

std::vector<std::string> run_gnuplot_batch(const std::filesystem::path& dir,
                                           const std::vector<std::string>& scripts) {
  if (scripts.size() == 1) return {run_gnuplot(dir, scripts[0])};
  std::string all;
  for (const auto& s : scripts) all += "reset session\n" + s + "\nunset multiplot\nunset output\n";
  if (scripts.empty() || run_gnuplot(dir, all).empty()) return std::vector<std::string>(scripts.size());
  std::vector<std::string> errors;
  for (const auto& s : scripts) errors.push_back(run_gnuplot(dir, s));
  return errors;
}

}  // namespace quadtune

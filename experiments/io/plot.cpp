#include "experiments/io/plot.h"

#include <array>
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <fstream>

#include <csignal>

#include <fcntl.h>
#include <sys/prctl.h>
#include <sys/wait.h>
#include <unistd.h>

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
  const pid_t parent = ::getpid();
  const pid_t pid = ::fork();
  if (pid < 0) return std::string("fork failed: ") + std::strerror(errno);
  if (pid == 0) {
    // gnuplot dies with us: a killed command must not leave it writing into its staging folder
    // (which the next run of the command removes).
    if (::prctl(PR_SET_PDEATHSIG, SIGKILL) != 0 || ::getppid() != parent) ::_exit(125);
    if (::chdir(dir.c_str()) != 0) ::_exit(126);
    const int err = ::open(".plot.err", O_WRONLY | O_CREAT | O_TRUNC, 0644);
    const int null = ::open("/dev/null", O_RDWR);
    if (null >= 0) {
      ::dup2(null, STDIN_FILENO);
      ::dup2(null, STDOUT_FILENO);
    }
    if (err >= 0) ::dup2(err, STDERR_FILENO);
    ::execlp("gnuplot", "gnuplot", ".plot.gp", static_cast<char*>(nullptr));
    ::_exit(127);
  }
  int status = 0;
  while (::waitpid(pid, &status, 0) < 0 && errno == EINTR) {}
  std::string msg;
  std::ifstream e(efile);
  std::string line;
  while (std::getline(e, line) && msg.size() < 400) msg += line + " ";
  std::error_code ec;
  std::filesystem::remove(sfile, ec);
  std::filesystem::remove(efile, ec);
  if (WIFEXITED(status) && WEXITSTATUS(status) == 127)
    return "gnuplot not found (install gnuplot-nox: scripts/install-deps.sh)";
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

// Small helpers shared by the test files: whole files as bytes, shell quoting, CSV splitting,
// running a command with its output captured, a fresh folder per test.
#pragma once

#include <bit>
#include <cstdint>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include "experiments/io/config_error.h"

// Every test executable is built with QUADTUNE_SOURCE_DIR (tests/CMakeLists.txt): the shipped
// experiment files are read from there.
#ifndef QUADTUNE_SOURCE_DIR
#error "QUADTUNE_SOURCE_DIR must point at the source tree"
#endif

namespace quadtune::test_support {

// The shipped conical experiment (experiments/conical.toml), which most end-to-end tests fly.
inline const std::string kConical = std::string(QUADTUNE_SOURCE_DIR) + "/experiments/conical.toml";

// Whether two doubles are the same bits (a NaN equals only the same NaN; 0 and -0 differ): how
// the determinism tests compare numbers.
inline bool same_bits(double a, double b) {
  return std::bit_cast<std::uint64_t>(a) == std::bit_cast<std::uint64_t>(b);
}

// The whole file as bytes ("" when it cannot be opened).
inline std::string slurp(const std::filesystem::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::stringstream b;
  b << in.rdbuf();
  return b.str();
}

// The shipped study (experiments/paper.toml) on one 2-s conical flight instead of its three
// trajectories: every stage of `reproduce --quick` in a few seconds. Writes dir/short.toml (the
// flight) and returns the study's text, to be written into dir under any name.
inline std::string short_study(const std::filesystem::path& dir) {
  std::ofstream(dir / "short.toml") << "extends = \"" << kConical << "\"\n[experiment]\nduration = 2.0\n";
  std::string study = slurp(std::filesystem::path(QUADTUNE_SOURCE_DIR) / "experiments" / "paper.toml");
  for (const auto& [from, to] :
       {std::pair<std::string, std::string>{
            "experiments = [\"conical.toml\", \"square.toml\", \"spiral.toml\"]",
            "experiments = [\"short.toml\"]"},
        {"position_experiment = \"conical.toml\"", "position_experiment = \"short.toml\""}}) {
    const auto at = study.find(from);
    if (at == std::string::npos)
      throw std::runtime_error("short_study: experiments/paper.toml has no line " + from);
    study.replace(at, from.size(), to);
  }
  return study;
}

// s quoted for /bin/sh.
inline std::string quote(const std::string& s) {
  std::string q = "'";
  for (char c : s) q += (c == '\'') ? std::string("'\\''") : std::string(1, c);
  return q + "'";
}

// The fields of one line; a trailing separator gives a trailing empty field.
inline std::vector<std::string> split(const std::string& line, char sep = ',') {
  std::vector<std::string> f;
  std::string cur;
  std::istringstream in(line);
  while (std::getline(in, cur, sep)) f.push_back(cur);
  if (!line.empty() && line.back() == sep) f.push_back("");
  return f;
}

// The lines of a text, without their newlines.
inline std::vector<std::string> lines(const std::string& s) {
  std::vector<std::string> l;
  std::istringstream in(s);
  std::string x;
  while (std::getline(in, x)) l.push_back(x);
  return l;
}

// A shell command's exit code and its stdout and stderr (through the files `out` and `err`).
struct CommandResult {
  int rc = -1;
  std::string out, err;
};
inline CommandResult run_shell(const std::string& command, const std::filesystem::path& out,
                               const std::filesystem::path& err) {
  const int st = std::system((command + " > " + quote(out.string()) + " 2> " + quote(err.string())).c_str());
  CommandResult r;
  r.rc = WIFEXITED(st) ? WEXITSTATUS(st) : -1;
  r.out = slurp(out);
  r.err = slurp(err);
  return r;
}
// The same through `scratch`.1 and `scratch`.2.
inline CommandResult run_shell(const std::string& command, const std::filesystem::path& scratch) {
  return run_shell(command, scratch.string() + ".1", scratch.string() + ".2");
}

// `program args...` run in `dir` (every word quoted; `prefix`, e.g. an environment or an mpirun,
// goes unquoted before the program); stdout and stderr captured in dir/.stdout and dir/.stderr.
inline CommandResult run_in(const std::filesystem::path& dir, const std::string& program,
                            const std::vector<std::string>& args, const std::string& prefix = "") {
  std::string cmd = "cd " + quote(dir.string()) + " && " + prefix + quote(program);
  for (const auto& a : args) cmd += " " + quote(a);
  return run_shell(cmd, dir / ".stdout", dir / ".stderr");
}

// A fresh, empty folder per test (dir_, named by process, suite and test), removed afterwards.
// The message of the ConfigError that f() throws ("" and a test failure if none).
template <class F>
std::string config_error(F&& f) {
  try {
    f();
  } catch (const ConfigError& e) {
    return e.what();
  } catch (const std::exception& e) {
    ADD_FAILURE() << "expected ConfigError, got another exception: " << e.what();
    return e.what();
  }
  ADD_FAILURE() << "expected ConfigError, nothing thrown";
  return "";
}

class TempDirTest : public ::testing::Test {
 protected:
  void SetUp() override {
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    dir_ = std::filesystem::temp_directory_path() / ("quadtune_test_" + std::to_string(::getpid()) + "_" +
                                                     info->test_suite_name() + "_" + info->name());
    std::filesystem::remove_all(dir_);
    std::filesystem::create_directories(dir_);
  }
  void TearDown() override {
    std::error_code ec;
    std::filesystem::remove_all(dir_, ec);
  }
  // Writes `content` to dir_/name (creating its folders); returns the path.
  std::filesystem::path write(const std::string& name, const std::string& content) const {
    const std::filesystem::path p = dir_ / name;
    std::filesystem::create_directories(p.parent_path());
    std::ofstream(p, std::ios::binary) << content;
    return p;
  }
  std::filesystem::path dir_;
};

}  // namespace quadtune::test_support

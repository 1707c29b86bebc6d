// Small helpers shared by the test files: whole files as bytes, shell quoting, CSV splitting.
#pragma once

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include <sys/wait.h>

namespace quadtune::test_support {

// The whole file as bytes ("" when it cannot be opened).
inline std::string slurp(const std::filesystem::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::stringstream b;
  b << in.rdbuf();
  return b.str();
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

// A shell command's exit code and its stdout and stderr (through `scratch`.1 and `scratch`.2).
struct CommandResult {
  int rc = -1;
  std::string out, err;
};
inline CommandResult run_shell(const std::string& command, const std::filesystem::path& scratch) {
  const std::string o = scratch.string() + ".1", e = scratch.string() + ".2";
  const int st = std::system((command + " > " + quote(o) + " 2> " + quote(e)).c_str());
  CommandResult r;
  r.rc = WIFEXITED(st) ? WEXITSTATUS(st) : -1;
  r.out = slurp(o);
  r.err = slurp(e);
  return r;
}

}  // namespace quadtune::test_support

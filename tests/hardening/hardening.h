// What the files of tests/hardening/ share (issue 10, hostile input and faults): the conical
// experiment, message checks, a fresh folder per test that can also hold a FIFO, a watchdog for
// calls that must not block, and the quadtune binary run in a folder. One named namespace, so
// that every file's TEST_F(TempDir, ...) uses the same fixture class in the one executable.
#pragma once

#include <fcntl.h>
#include <signal.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <functional>
#include <future>
#include <regex>
#include <set>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "experiments/cli/common.h"
#include "experiments/io/config.h"
#include "experiments/io/output.h"
#include "experiments/io/output_folder.h"
#include "experiments/workflows/settings.h"
#include "sim/simulator.h"

#include "tests/support.h"

#ifndef QUADTUNE_BIN
#error "QUADTUNE_BIN must be the path of the quadtune executable"
#endif

namespace quadtune::hardening {

namespace fs = std::filesystem;
using namespace quadtune::test_support;
using nlohmann::json;
inline const fs::path kConical{test_support::kConical};  // as a path, for the hardening files

inline bool contains(const std::string& s, const std::string& sub) {
  return s.find(sub) != std::string::npos;
}

// "where: key: found X, expected Y" (where = file, file:line or "--set key=value").
inline bool has_message_form(const std::string& msg) {
  static const std::regex form(R"(^.+: [A-Za-z0-9_.\[\]]+: found .+, expected .+$)");
  return std::regex_match(msg, form);
}

class TempDir : public TempDirTest {
 protected:
  fs::path fifo(const std::string& name) const {
    const fs::path p = dir_ / name;
    EXPECT_EQ(::mkfifo(p.c_str(), 0600), 0);
    return p;
  }
};

// Runs f on a thread; fails (instead of hanging the suite) if it does not return within `limit`.
template <class F>
inline std::string within(std::chrono::seconds limit, F f) {
  auto task = std::make_shared<std::packaged_task<std::string()>>(std::move(f));
  std::future<std::string> done = task->get_future();
  std::thread([task] { (*task)(); }).detach();
  if (done.wait_for(limit) != std::future_status::ready) {
    ADD_FAILURE() << "did not return within " << limit.count() << " s (a FIFO read as a file blocks)";
    return "";
  }
  return done.get();
}

// The quadtune binary with `args`, run in `dir`.
using CliResult = CommandResult;
inline CliResult run_cli(const std::vector<std::string>& args, const fs::path& dir) {
  return run_in(dir, QUADTUNE_BIN, args);
}

}  // namespace quadtune::hardening

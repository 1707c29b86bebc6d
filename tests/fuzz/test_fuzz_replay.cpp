// Every file of the fuzz corpora (tests/fuzz/corpus/<target>/: the seeds, and every input a fuzzer
// once found to crash) replayed through its target function in the normal build, so a crash found
// once stays a regression test without libFuzzer. A target must return normally: a ConfigError is
// handled inside it; any other exception (FuzzFailure: a broken invariant) fails the test, and a
// crash or a sanitizer report fails it in the sanitizer build.
#include <algorithm>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "tests/fuzz/fuzz_targets.h"

#ifndef QUADTUNE_SOURCE_DIR
#error "QUADTUNE_SOURCE_DIR must point at the source tree"
#endif

namespace quadtune::fuzz {
namespace {

namespace fs = std::filesystem;
const fs::path kCorpus = fs::path(QUADTUNE_SOURCE_DIR) / "tests" / "fuzz" / "corpus";

using Target = int (*)(const std::uint8_t*, std::size_t);

// Replays every file of corpus/<name>; returns how many there were.
std::size_t replay(const std::string& name, Target target) {
  std::vector<fs::path> files;
  for (const auto& e : fs::directory_iterator(kCorpus / name))
    if (e.is_regular_file()) files.push_back(e.path());
  std::sort(files.begin(), files.end());
  for (const auto& f : files) {
    SCOPED_TRACE(f.string());
    std::ifstream in(f, std::ios::binary);
    const std::vector<char> bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    try {
      EXPECT_EQ(target(reinterpret_cast<const std::uint8_t*>(bytes.data()), bytes.size()), 0);
    } catch (const std::exception& e) {
      ADD_FAILURE() << f.filename() << ": " << e.what();
    }
  }
  return files.size();
}

TEST(FuzzReplay, Experiment) { EXPECT_GE(replay("experiment", quadtune_fuzz_experiment), 8u); }
TEST(FuzzReplay, Waypoints) { EXPECT_GE(replay("waypoints", quadtune_fuzz_waypoints), 6u); }
TEST(FuzzReplay, Weights) { EXPECT_GE(replay("weights", quadtune_fuzz_weights), 6u); }
TEST(FuzzReplay, FlightLog) { EXPECT_GE(replay("flight_log", quadtune_fuzz_flight_log), 14u); }

}  // namespace
}  // namespace quadtune::fuzz

// Command-line arguments the hostile pass found accepted or misreported (issue 19, items 7-9): a
// word that is not a command is named; --save-timeseries is decimal-only like every integer flag;
// an empty --out is refused instead of meaning the default folder. Each case failed before.
#include <filesystem>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "tests/support.h"

#ifndef QUADTUNE_BIN
#error "QUADTUNE_BIN must name the quadtune binary"
#endif

namespace quadtune {
namespace {

namespace fs = std::filesystem;
using test_support::run_in;
class CliArguments : public test_support::TempDirTest {};
using test_support::kConical;

// Nothing but the captured .stdout/.stderr in the test's folder: nothing was written.
bool wrote_nothing(const fs::path& dir) {
  for (const auto& e : fs::directory_iterator(dir)) {
    const std::string n = e.path().filename().string();
    if (n != ".stdout" && n != ".stderr") return false;
  }
  return true;
}

TEST_F(CliArguments, AWordThatIsNotACommandIsNamed) {
  const auto r = run_in(dir_, QUADTUNE_BIN, {"bogus", "--out", "x"});
  EXPECT_EQ(r.rc, 2);
  EXPECT_NE(
      r.err.find(
          "found \"bogus\", expected a command: simulate, validate, keys, tune, verify, identify, reproduce"),
      std::string::npos)
      << r.err;
  EXPECT_EQ(r.err.find("did you mean"), std::string::npos) << "nothing is close to bogus: " << r.err;
  EXPECT_TRUE(wrote_nothing(dir_));
  // A typo of a command: the closest one is suggested (issue 15, item 8).
  for (const auto& [typo, meant] : {std::pair<std::string, std::string>{"simulat", "simulate"},
                                    {"tuen", "tune"},
                                    {"verfiy", "verify"},
                                    {"reproduec", "reproduce"}}) {
    const auto t = run_in(dir_, QUADTUNE_BIN, {typo});
    EXPECT_EQ(t.rc, 2);
    EXPECT_NE(t.err.find("did you mean \"" + meant + "\"?"), std::string::npos) << t.err;
  }
}

TEST_F(CliArguments, SaveTimeseriesIsDecimalOnly) {
  for (const std::string v : {"010", "0x3", "+1", " 1", "-0", "", "99999999999999999999", "1,010", "1e1"}) {
    const auto r =
        run_in(dir_, QUADTUNE_BIN,
               {"verify", kConical, "--runs", "2", "--save-timeseries", v, "--out", "o", "--quiet"});
    EXPECT_EQ(r.rc, 2) << "--save-timeseries " << v << ": " << r.err;
    EXPECT_NE(r.err.find("--save-timeseries"), std::string::npos) << v << ": " << r.err;
    EXPECT_TRUE(wrote_nothing(dir_)) << v;
  }
  const auto ok =
      run_in(dir_, QUADTUNE_BIN,
             {"verify", kConical, "--runs", "2", "--save-timeseries", "0,1", "--out", "o", "--quiet"});
  EXPECT_EQ(ok.rc, 0) << ok.err;
  EXPECT_TRUE(fs::exists(dir_ / "o" / "runs" / "1-pid" / "timeseries.csv"));
}

TEST_F(CliArguments, AnEmptyOutIsRefusedByEveryCommand) {
  const std::vector<std::vector<std::string>> commands = {{"simulate", kConical},
                                                          {"tune", kConical},
                                                          {"verify", kConical},
                                                          {"identify", "none.csv", "--experiment", kConical},
                                                          {"reproduce"}};
  for (auto args : commands) {
    args.insert(args.end(), {"--out", ""});
    const auto r = run_in(dir_, QUADTUNE_BIN, args);
    EXPECT_EQ(r.rc, 2) << args[0] << ": " << r.err;
    EXPECT_NE(r.err.find("--out: found \"\", expected a path"), std::string::npos)
        << args[0] << ": " << r.err;
    EXPECT_TRUE(wrote_nothing(dir_)) << args[0];  // no results/<command>/... default folder
  }
}

// A legal final component of 240-255 bytes failed with exit 1 (its lock and staging siblings
// exceeded NAME_MAX); 256+ gave a raw filesystem error. Now: up to 255 work, beyond is exit 2.
TEST_F(CliArguments, OutNamesUpToNameMaxWorkLongerOnesAreRefused) {
  for (std::size_t n : {222u, 223u, 240u, 255u}) {
    const std::string name(n, 'o');
    const auto r = run_in(dir_, QUADTUNE_BIN, {"simulate", kConical, "--out", name, "--quiet"});
    EXPECT_EQ(r.rc, 0) << n << ": " << r.err;
    EXPECT_TRUE(fs::exists(dir_ / name / "manifest.json")) << n;
    const auto again =
        run_in(dir_, QUADTUNE_BIN, {"simulate", kConical, "--out", name, "--quiet"});  // replaces it
    EXPECT_EQ(again.rc, 0) << n << ": " << again.err;
  }
  for (const auto& e : fs::directory_iterator(dir_))  // no staging folder left, every sibling legal
    EXPECT_EQ(e.path().filename().string().find(".staging-"), std::string::npos) << e.path();
  const auto r =
      run_in(dir_, QUADTUNE_BIN, {"simulate", kConical, "--out", std::string(256, 'o'), "--quiet"});
  EXPECT_EQ(r.rc, 2) << r.err;
  EXPECT_NE(r.err.find("has 256 bytes, expected at most 255"), std::string::npos) << r.err;
}

}  // namespace
}  // namespace quadtune

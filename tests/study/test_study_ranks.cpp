// The study over ranks (experiments/study/study_ranks.cpp): two ranks on two threads (a
// CampaignComm in memory, tests/thread_ranks.h) write every file of one process, byte for byte but
// for the wall times; an error on either rank, and a stop, end both ranks, rank 0 writing nothing;
// and `mpirun -np 2 quadtune reproduce` writes the files of one process, and exits as it does on a
// bad folder.
#include <exception>
#include <filesystem>
#include <fstream>
#include <regex>
#include <set>
#include <string>
#include <thread>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "experiments/io/config_error.h"
#include "experiments/io/output_folder.h"
#include "experiments/study/reproduce.h"
#include "tests/support.h"
#include "tests/thread_ranks.h"

namespace quadtune {
namespace {

namespace fs = std::filesystem;
using test_support::slurp;

// What differs between any two runs of the same study: wall times, rates, the command line (its
// --out), the rank count; and so the hashes of the stages' report.md (their "Evaluations: N in
// X s (...)" line) in the manifest.
nlohmann::json without_timing(nlohmann::json j) {
  if (j.is_object()) {
    for (const char* k : {"wall_seconds", "evaluations_per_second", "command", "mpi_ranks"}) j.erase(k);
    for (auto& [k, v] : j.items()) v = without_timing(v);
  } else if (j.is_array()) {
    for (auto& v : j) v = without_timing(v);
  }
  return j;
}

std::string report_without_timing(const std::string& text) {
  static const std::regex timing(R"(Evaluations: (\d+) in [^ ]+ s \([^)]*\))");
  return std::regex_replace(text, timing, "Evaluations: $1");
}

std::set<std::string> files_of(const fs::path& dir) {
  std::set<std::string> out;
  for (const auto& e : fs::recursive_directory_iterator(dir))
    if (e.is_regular_file()) out.insert(fs::relative(e.path(), dir).string());
  return out;
}

// Every file of `a` and `b` the same bytes; report.md and manifest.json but for their timing.
void expect_same_study(const fs::path& a, const fs::path& b) {
  const std::set<std::string> fa = files_of(a);
  ASSERT_EQ(fa, files_of(b));
  long exact = 0;
  for (const std::string& f : fa) {
    const std::string x = slurp(a / f), y = slurp(b / f);
    if (x == y) {
      ++exact;
    } else if (fs::path(f).filename() == "report.md") {
      EXPECT_EQ(report_without_timing(x), report_without_timing(y)) << f;
    } else if (f == "manifest.json") {
      auto jx = nlohmann::json::parse(x), jy = nlohmann::json::parse(y);
      for (auto* j : {&jx, &jy})
        for (const std::string& r : fa)
          if (fs::path(r).filename() == "report.md") (*j)["sha256"].erase(r);
      EXPECT_EQ(without_timing(jx), without_timing(jy));
    } else {
      ADD_FAILURE() << f << " differs";
    }
  }
  EXPECT_GT(exact, 100);  // tables, CSVs, override files, the README, every figure
}

class StudyRanks : public test_support::TempDirTest {
 protected:
  void SetUp() override {
    TempDirTest::SetUp();
    std::ofstream(dir_ / "study.toml") << test_support::short_study(dir_);
  }
  ReproduceOptions options(const std::string& out) const {
    ReproduceOptions o;
    o.config = load_study_config(dir_ / "study.toml", true);
    o.out = dir_ / out;
    o.threads = 1;
    o.command_line = "quadtune reproduce --quick";
    return o;
  }
};

// Runs rank 1 on a thread and rank 0 here; each rank's outcome or exception.
struct TwoRuns {
  ReproduceOutcome outcome[2];
  std::exception_ptr error[2];
};
TwoRuns run_two_ranks(ReproduceOptions rank0, ReproduceOptions rank1) {
  test_support::TwoRankMailbox box;
  test_support::ThreadRank comm0(box, 0), comm1(box, 1);
  rank0.comm = &comm0;
  rank1.comm = &comm1;
  TwoRuns r;
  std::thread other([&] {
    try {
      r.outcome[1] = run_reproduce(rank1);
    } catch (...) {
      r.error[1] = std::current_exception();
    }
  });
  try {
    r.outcome[0] = run_reproduce(rank0);
  } catch (...) {
    r.error[0] = std::current_exception();
  }
  other.join();  // a rank left waiting would hang here
  return r;
}

std::string what_of(const std::exception_ptr& e) {
  try {
    if (e) std::rethrow_exception(e);
  } catch (const std::exception& x) {
    return x.what();
  }
  return "";
}

TEST_F(StudyRanks, TwoRanksWriteTheFilesOfOneProcess) {
  run_reproduce(options("one"));
  const TwoRuns r = run_two_ranks(options("two"), options("unused"));
  ASSERT_FALSE(r.error[0]) << what_of(r.error[0]);
  ASSERT_FALSE(r.error[1]) << what_of(r.error[1]);
  EXPECT_FALSE(fs::exists(dir_ / "unused"));  // rank 1 writes nothing, not even its own --out
  expect_same_study(dir_ / "one", dir_ / "two");
  EXPECT_EQ(nlohmann::json::parse(slurp(dir_ / "two" / "manifest.json"))["mpi_ranks"], 2);
  EXPECT_EQ(nlohmann::json::parse(slurp(dir_ / "one" / "manifest.json"))["mpi_ranks"], 1);
}

TEST_F(StudyRanks, AnErrorOnRankOneEndsBothAndRankZeroReportsIt) {
  ReproduceOptions other = options("unused");
  other.config.study.experiments.front() = dir_ / "missing.toml";  // a file missing on its machine only
  const TwoRuns r = run_two_ranks(options("two"), other);
  ASSERT_TRUE(r.error[0]);
  EXPECT_THROW(std::rethrow_exception(r.error[0]), ConfigError);  // exit 2, as one process
  EXPECT_EQ(what_of(r.error[0]).rfind("rank 1: ", 0), 0u) << what_of(r.error[0]);
  EXPECT_NE(what_of(r.error[0]).find("missing.toml"), std::string::npos) << what_of(r.error[0]);
  EXPECT_THROW(std::rethrow_exception(r.error[1]), ConfigError);
  EXPECT_FALSE(fs::exists(dir_ / "two"));
}

TEST_F(StudyRanks, AnErrorOnRankZeroEndsBoth) {
  fs::create_directories(dir_ / "two");
  std::ofstream(dir_ / "two" / "notes.txt") << "the user's\n";  // not a folder reproduce may replace
  const TwoRuns r = run_two_ranks(options("two"), options("unused"));
  EXPECT_THROW(std::rethrow_exception(r.error[0]), OutputFolderError);
  EXPECT_THROW(std::rethrow_exception(r.error[1]), StudyRanksEnded);
  EXPECT_EQ(slurp(dir_ / "two" / "notes.txt"), "the user's\n");
}

TEST_F(StudyRanks, AStopOnRankZeroStopsBothWritingNothing) {
  std::atomic<bool> stop{false};
  ReproduceOptions root = options("two");
  root.stop = &stop;
  long reports = 0;
  root.progress = [&](long, long, const std::string&) {
    if (++reports == 12) stop = true;  // inside a tuning stage or a campaign, mid-study
  };
  const TwoRuns r = run_two_ranks(root, options("unused"));
  ASSERT_FALSE(r.error[0]) << what_of(r.error[0]);
  ASSERT_FALSE(r.error[1]) << what_of(r.error[1]);
  EXPECT_TRUE(r.outcome[0].interrupted);
  EXPECT_TRUE(r.outcome[1].interrupted);
  EXPECT_FALSE(fs::exists(dir_ / "two"));
}

TEST_F(StudyRanks, MpirunWritesTheFilesOfOneProcessAndExitsAsItOnABadFolder) {
#ifndef QUADTUNE_HAVE_MPI
  GTEST_SKIP() << "quadtune was built without MPI (CMake found no MPI)";
#else
  if (test_support::run_in(dir_, "/bin/sh", {"-c", "command -v mpirun"}).rc != 0)
    GTEST_SKIP() << "mpirun is not on PATH";
  auto args = [&](const char* out) {
    return std::vector<std::string>{"reproduce", "--quick", "--quiet", "--config", (dir_ / "study.toml").string(),
                                    "--threads", "1", "--out", (dir_ / out).string()};
  };
  // Under the sanitizers, leak checking is off for the ranks only (Open MPI's own allocations, as
  // in TuneRanksCli).
  const std::string mpirun =
      "ASAN_OPTIONS=detect_leaks=0:abort_on_error=1 timeout 300 mpirun -x ASAN_OPTIONS --oversubscribe "
      "--allow-run-as-root -np 2 ";
  ASSERT_EQ(test_support::run_in(dir_, QUADTUNE_BIN, args("one")).rc, 0);
  const auto two = test_support::run_in(dir_, QUADTUNE_BIN, args("two"), mpirun);
  ASSERT_EQ(two.rc, 0) << two.err;
  expect_same_study(dir_ / "one", dir_ / "two");
  EXPECT_EQ(nlohmann::json::parse(slurp(dir_ / "two" / "manifest.json"))["mpi_ranks"], 2);
  // A folder of the user's: exit 2 and one message, as one process.
  fs::create_directories(dir_ / "mine");
  std::ofstream(dir_ / "mine" / "notes.txt") << "the user's\n";
  const auto alone = test_support::run_in(dir_, QUADTUNE_BIN, args("mine"));
  const auto ranked = test_support::run_in(dir_, QUADTUNE_BIN, args("mine"), mpirun);
  EXPECT_EQ(alone.rc, 2);
  EXPECT_EQ(ranked.rc, 2) << ranked.err;
  const std::string message = "holds no quadtune manifest.json";
  EXPECT_NE(ranked.err.find(message), std::string::npos) << ranked.err;
  EXPECT_EQ(ranked.err.find(message), ranked.err.rfind(message)) << "reported by one rank only: " << ranked.err;
#endif
}

}  // namespace
}  // namespace quadtune

// tune over ranks (experiments/workflows/tune_ranks.h): results as bytes round-trip bit for bit;
// a search whose candidates are flown by two ranks (rank 1 on a thread, the ranks talking through
// a CampaignComm in memory) gives every evaluation, best and validation score of one process,
// also with a Ceres stage and constraints; and `mpirun -np 2 quadtune tune` writes the files of
// one process byte for byte.
#include <cstring>
#include <filesystem>
#include <string>
#include <thread>
#include <vector>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "experiments/workflows/tune_ranks.h"
#include "experiments/workflows/tune_run.h"
#include "tests/support.h"
#include "tests/thread_ranks.h"

namespace quadtune {
namespace {

namespace fs = std::filesystem;

using test_support::kConical;
using test_support::same_bits;

TuneSetup small_setup(const std::vector<std::string>& more) {
  TuneRequest r;
  r.experiment = kConical;
  r.controller = "pid";
  r.set = {"experiment.duration=2.0", "tune.train_seed_count=5", "tune.validation_seed_count=3"};
  r.set.insert(r.set.end(), more.begin(), more.end());
  r.budget = 8;
  r.threads = 1;
  return make_tune_start(r).setup;
}

struct Run {
  std::vector<double> costs;
  TuneResult result;
};

Run search(const TuneProblem& p) {
  Run out;
  out.result = run_tuning(p, [&](const TuneEvaluation& e) { out.costs.push_back(e.search.eval.cost); }, {});
  return out;
}

void expect_same(const Run& a, const Run& b) {
  ASSERT_EQ(a.costs.size(), b.costs.size());
  for (std::size_t i = 0; i < a.costs.size(); ++i) EXPECT_TRUE(same_bits(a.costs[i], b.costs[i])) << i;
  ASSERT_EQ(a.result.best.size(), b.result.best.size());
  for (std::size_t i = 0; i < a.result.best.size(); ++i) EXPECT_TRUE(same_bits(a.result.best[i], b.result.best[i]));
  for (SetScore TuneResult::*s : {&TuneResult::train_start, &TuneResult::train_best, &TuneResult::validation_start,
                        &TuneResult::validation_best}) {
    EXPECT_TRUE(same_bits((a.result.*s).cost, (b.result.*s).cost));
    ASSERT_EQ((a.result.*s).costs.size(), (b.result.*s).costs.size());
    for (std::size_t i = 0; i < (a.result.*s).costs.size(); ++i)
      EXPECT_TRUE(same_bits((a.result.*s).costs[i], (b.result.*s).costs[i]));
  }
  ASSERT_EQ(a.result.bests.size(), b.result.bests.size());
  for (std::size_t i = 0; i < a.result.bests.size(); ++i)
    EXPECT_TRUE(same_bits(a.result.bests[i].validation_cost, b.result.bests[i].validation_cost));
}

// The search flown by two ranks equals the one of one process.
void expect_two_ranks_same(const std::vector<std::string>& more) {
  TuneSetup one = small_setup(more);
  const Run alone = search(one.problem);
  TuneSetup two = small_setup(more), other = small_setup(more);
  test_support::TwoRankMailbox box;
  test_support::ThreadRank rank0(box, 0), rank1(box, 1);
  std::thread server([&] { serve_tune_ranks(other.problem, rank1); });
  Run ranked;
  {
    RankFlier flier(rank0);
    two.problem.flier = &flier;
    ranked = search(two.problem);
  }  // the flier releases rank 1
  server.join();
  expect_same(alone, ranked);
}

TEST(TuneRanks, ResultsRoundTripAsBytesBitForBit) {
  TuneSetup s = small_setup({});
  std::vector<Scenario> sc = {s.problem.training[0], s.problem.training[1]};
  sc[1].divergence.max_position_error_m = 1e-9;  // diverges at once, with a reason
  const std::vector<RunResult> r = {simulate(sc[0]), simulate(sc[1])};
  ASSERT_EQ(r[1].status, RunStatus::kDiverged);
  const std::string bytes = serialize_results(r);
  const std::vector<RunResult> back = deserialize_results(bytes);
  ASSERT_EQ(back.size(), 2u);
  for (std::size_t i = 0; i < 2; ++i) {
    EXPECT_EQ(back[i].status, r[i].status);
    EXPECT_EQ(back[i].reason, r[i].reason);
    EXPECT_EQ(back[i].rows, r[i].rows);
    EXPECT_TRUE(same_bits(back[i].t_end, r[i].t_end));
    EXPECT_EQ(back[i].metrics.rows, r[i].metrics.rows);
    for (int c = 0; c < kNumChannels; ++c)
      for (int m = 0; m < 7; ++m) EXPECT_TRUE(same_bits(back[i].metrics.channel[c][m], r[i].metrics.channel[c][m]));
    for (std::size_t m = 0; m < r[i].requirements.value.size(); ++m)
      for (int c = 0; c <= kNumChannels; ++c)
        EXPECT_TRUE(same_bits(back[i].requirements.value[m][c], r[i].requirements.value[m][c]));
    EXPECT_EQ(back[i].requirements.stepped, r[i].requirements.stepped);
    EXPECT_EQ(std::memcmp(&back[i].saturation, &r[i].saturation, sizeof(SaturationCounts)), 0);
    for (int k = 0; k < 12; ++k) EXPECT_TRUE(same_bits(back[i].final_state[k], r[i].final_state[k]));
  }
  EXPECT_EQ(serialize_results(back), bytes);
  EXPECT_THROW(deserialize_results(bytes.substr(0, bytes.size() - 3)), std::runtime_error);
  EXPECT_TRUE(deserialize_results("").empty());
}

TEST(TuneRanks, TwoRanksGiveEveryEvaluationAndScoreOfOneProcess) { expect_two_ranks_same({}); }

TEST(TuneRanks, TwoRanksGiveTheSameCeresSearchWithConstraints) {
  expect_two_ranks_same({"tune.algorithm=\"ceres\"", "tune.constraints=[\"PEAK_TILT<=0.3\"]"});
}

class TuneRanksCli : public test_support::TempDirTest {};

TEST_F(TuneRanksCli, MpirunWritesTheFilesOfOneProcess) {
#ifndef QUADTUNE_HAVE_MPI
  GTEST_SKIP() << "quadtune was built without MPI (CMake found no MPI)";
#else
  const fs::path& dir = dir_;
  if (test_support::run_in(dir, "/bin/sh", {"-c", "command -v mpirun"}).rc != 0)
    GTEST_SKIP() << "mpirun is not on PATH";
  const std::vector<std::string> args = {"tune", kConical, "--controller", "pid", "--budget", "6",
                                         "--set", "experiment.duration=2.0", "--threads", "1", "--quiet"};
  auto with_out = [&](const char* out) {
    std::vector<std::string> a = args;
    a.insert(a.end(), {"--out", (dir / out).string()});
    return a;
  };
  ASSERT_EQ(test_support::run_in(dir, QUADTUNE_BIN, with_out("one")).rc, 0);
  // Under the sanitizers, leak checking is off for the ranks only (Open MPI's own allocations,
  // as in Verify.ByteIdenticalForOneAndTwoMpiRanks).
  const auto r = test_support::run_in(dir, QUADTUNE_BIN, with_out("two"),
                                      "ASAN_OPTIONS=detect_leaks=0:abort_on_error=1 timeout 120 mpirun -x "
                                      "ASAN_OPTIONS --oversubscribe --allow-run-as-root -np 2 ");
  ASSERT_EQ(r.rc, 0) << r.err;
  for (const char* f : {"history.csv", "best.toml", "evaluations.txt"})
    EXPECT_EQ(test_support::slurp(dir / "one" / f), test_support::slurp(dir / "two" / f)) << f;
  EXPECT_EQ(nlohmann::json::parse(test_support::slurp(dir / "two" / "manifest.json"))["mpi_ranks"], 2);
  EXPECT_EQ(nlohmann::json::parse(test_support::slurp(dir / "one" / "manifest.json"))["mpi_ranks"], 1);
#endif
}

}  // namespace
}  // namespace quadtune

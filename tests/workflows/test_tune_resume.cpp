// `quadtune tune` end to end for issue 15, items 3 and 6 (experiments/workflows/tune_record.h,
// docs/outputs.md "tune"): a search extended from budget B to 2B, killed with SIGKILL or stopped
// with SIGINT and resumed, writes history.csv, best.toml and evaluations.txt byte-identical to
// one uninterrupted search of 2B (1 and 2 threads mixed; a Ceres search too, from its recorded
// residuals); a changed setting or a smaller budget
// is refused naming it, with nothing written; the per-term columns sum to the cost (mean) and
// every new best carries its validation cost. Cheap: 2 training and 3 validation seeds, 2-s
// flights, budgets of 10 and 20 (8 and 16 for Ceres; about 10 ms an evaluation).
#include <fcntl.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <string>
#include <thread>
#include <vector>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "tests/support.h"

#ifndef QUADTUNE_BIN
#error "QUADTUNE_BIN must be the path of the quadtune executable"
#endif

namespace {

namespace fs = std::filesystem;
using namespace quadtune::test_support;

const std::string kTuneConical = (fs::path(QUADTUNE_SOURCE_DIR) / "experiments" / "conical.toml").string();

class TuneResume : public TempDirTest {
 protected:
  // The search of every test: its settings, then --budget and the test's flags.
  std::vector<std::string> args(const std::string& out, long budget, int threads,
                                std::vector<std::string> extra = {}) const {
    std::vector<std::string> a = {"tune",
                                  kTuneConical,
                                  "--controller",
                                  "pid",
                                  "--seed",
                                  "3",
                                  "--set",
                                  "experiment.duration=2",
                                  "--set",
                                  "tune.train_seed_count=2",
                                  "--set",
                                  "tune.validation_seed_count=3",
                                  "--quiet",
                                  "--budget",
                                  std::to_string(budget),
                                  "--threads",
                                  std::to_string(threads),
                                  "--out",
                                  out};
    a.insert(a.end(), extra.begin(), extra.end());
    return a;
  }
  // Without gnuplot on PATH: convergence.png is not what these tests check, and drawing it would
  // be a third of their time (tune writes its other files and says so).
  CommandResult run(const std::vector<std::string>& a) const {
    return run_in(dir_, QUADTUNE_BIN, a, "PATH=/nonexistent ");
  }
  std::string file(const std::string& out, const std::string& name) const { return slurp(dir_ / out / name); }
  fs::path record_of_checkpoint(const std::string& out) const {
    return dir_ / ("." + out + ".resume") / "evaluations.txt";
  }
  void expect_same_search(const std::string& a, const std::string& b) const {
    for (const char* f : {"history.csv", "best.toml", "evaluations.txt"}) {
      const std::string fa = file(a, f), fb = file(b, f);
      EXPECT_FALSE(fa.empty()) << a << "/" << f;
      EXPECT_TRUE(fa == fb) << f << " differs between " << a << " and " << b;
    }
  }
  // Starts the search in the background and sends `sig` once its checkpoint records `lines`
  // evaluations. Returns whether it was seen first (false: the search ended before) and the
  // wait status.
  std::pair<bool, int> signal_after(const std::string& out, const std::vector<std::string>& a, long lines,
                                    int sig) const {
    const pid_t pid = ::fork();
    if (pid == 0) {
      if (::chdir(dir_.c_str()) != 0) ::_exit(126);
      const int null = ::open("/dev/null", O_RDWR);
      ::dup2(null, STDOUT_FILENO);
      ::dup2(null, STDERR_FILENO);
      std::vector<std::string> v = a;
      v.insert(v.begin(), QUADTUNE_BIN);
      std::vector<char*> argv;
      for (auto& s : v) argv.push_back(s.data());
      argv.push_back(nullptr);
      ::setenv("PATH", "/nonexistent", 1);
      ::execv(QUADTUNE_BIN, argv.data());
      ::_exit(127);
    }
    const fs::path rec = record_of_checkpoint(out);
    bool seen = false;
    const auto t0 = std::chrono::steady_clock::now();
    while (!seen && std::chrono::steady_clock::now() - t0 < std::chrono::seconds(30)) {
      long n = -1;  // the header
      for (char c : slurp(rec)) n += c == '\n';
      if (n >= lines) seen = true;
      int st;
      if (!seen && ::waitpid(pid, &st, WNOHANG) == pid) return {false, st};
      if (!seen) std::this_thread::sleep_for(std::chrono::microseconds(200));
    }
    ::kill(pid, sig);
    int st = 0;
    ::waitpid(pid, &st, 0);
    return {seen, st};
  }
};

TEST_F(TuneResume, AFinishedSearchExtendedToTwiceItsBudgetIsTheLongerSearch) {
  ASSERT_EQ(run(args("full", 20, 1)).rc, 0);
  ASSERT_EQ(run(args("ext", 10, 2)).rc, 0);
  const CommandResult r = run(args("ext", 20, 1, {"--resume"}));
  ASSERT_EQ(r.rc, 0) << r.err;
  expect_same_search("full", "ext");
  // The first evaluations were answered from the record, not flown (timing.csv says which).
  const auto m = nlohmann::json::parse(file("ext", "manifest.json"));
  EXPECT_EQ(m["tune"]["resume"]["source"], "output folder");
  EXPECT_GE(m["tune"]["resume"]["replayed_evaluations"].get<long>(), 2);
  const auto timing = lines(file("ext", "timing.csv"));
  ASSERT_EQ(timing.size(), 21u);
  EXPECT_EQ(timing[0], "evaluation,wall_seconds,validation_seconds,replayed");
  EXPECT_EQ(timing[1], "1,0,0,1");
  EXPECT_EQ(timing[20].substr(timing[20].size() - 2), ",0") << "the last evaluation was flown";
  EXPECT_FALSE(fs::exists(dir_ / ".ext.resume")) << "the checkpoint is removed after the commit";
  // Resumed again with the same budget: already complete, nothing written.
  const std::string manifest = file("ext", "manifest.json");
  const CommandResult again = run(args("ext", 20, 2, {"--resume"}));
  EXPECT_EQ(again.rc, 0) << again.err;
  EXPECT_EQ(file("ext", "manifest.json"), manifest);
}

TEST_F(TuneResume, ASearchKilledOrInterruptedResumesToTheUninterruptedSearch) {
  ASSERT_EQ(run(args("full", 20, 2)).rc, 0);
  // SIGKILL after 5 evaluations: the checkpoint beside --out holds them; --resume (without
  // --budget: the recorded one) finishes the search.
  const auto [seen, st] = signal_after("killed", args("killed", 20, 2), 5, SIGKILL);
  ASSERT_TRUE(seen) << "the search ended before its checkpoint held 5 evaluations";
  ASSERT_TRUE(WIFSIGNALED(st));
  EXPECT_FALSE(fs::exists(dir_ / "killed"));
  ASSERT_TRUE(fs::exists(record_of_checkpoint("killed")));
  std::vector<std::string> resume = args("killed", 20, 1, {"--resume"});
  resume.erase(resume.begin() + 13, resume.begin() + 15);  // no --budget
  ASSERT_EQ(resume[13], "--threads");
  const CommandResult r = run(resume);
  ASSERT_EQ(r.rc, 0) << r.err;
  EXPECT_EQ(nlohmann::json::parse(file("killed", "manifest.json"))["tune"]["resume"]["source"], "checkpoint");
  for (const char* f : {"history.csv", "evaluations.txt"}) EXPECT_EQ(file("killed", f), file("full", f)) << f;
  // SIGINT: a result marked interrupted (exit 130) whose record --resume continues.
  const auto [seen2, st2] = signal_after("stopped", args("stopped", 20, 1), 4, SIGINT);
  ASSERT_TRUE(seen2);
  ASSERT_TRUE(WIFEXITED(st2));
  EXPECT_EQ(WEXITSTATUS(st2), 130);
  EXPECT_TRUE(nlohmann::json::parse(file("stopped", "manifest.json"))["tune"]["interrupted"].get<bool>());
  ASSERT_EQ(run(args("stopped", 20, 2, {"--resume"})).rc, 0);
  expect_same_search("full", "stopped");
}

// Ceres asks for residuals, not costs: the record keeps them, so a Ceres stage replays too.
TEST_F(TuneResume, ACeresSearchExtendedReplaysItsRecordedResiduals) {
  const std::vector<std::string> ceres = {"--algorithm", "ceres",
                                          "--param",     "attitude.pid.phi.kp=0.001:0.5:log",
                                          "--param",     "attitude.pid.theta.kp=0.001:0.5:log"};
  ASSERT_EQ(run(args("full", 16, 2, ceres)).rc, 0);
  ASSERT_EQ(run(args("ext", 8, 1, ceres)).rc, 0);
  std::vector<std::string> resume = ceres;
  resume.push_back("--resume");
  ASSERT_EQ(run(args("ext", 16, 2, resume)).rc, 0);
  expect_same_search("full", "ext");
  const auto m = nlohmann::json::parse(file("ext", "manifest.json"));
  EXPECT_GE(m["tune"]["resume"]["replayed_evaluations"].get<long>(), 4)
      << "into the Ceres stage (a Jacobian)";
  EXPECT_NE(file("full", "history.csv").find(",ceres,"), std::string::npos);
}

// A constrained search replays its recorded violations: natively constrained (COBYLA) and
// penalised (DIRECT then BOBYQA), each extended to the longer search; a changed constraint is
// another search.
TEST_F(TuneResume, AConstrainedSearchExtendedReplaysItsViolations) {
  const std::vector<std::string> cobyla = {"--algorithm",    "LN_COBYLA",    "--constraint",
                                           "PEAK_TILT<=0.3", "--constraint", "SAT:phi<=0.02"};
  const std::vector<std::string> direct = {"--constraint", "PEAK_TILT<=0.3", "--constraint", "SAT:phi<=0.02"};
  for (const auto* c : {&cobyla, &direct}) {
    ASSERT_EQ(run(args("full", 16, 2, *c)).rc, 0);
    ASSERT_EQ(run(args("ext", 8, 1, *c)).rc, 0);
    std::vector<std::string> resume = *c;
    resume.push_back("--resume");
    ASSERT_EQ(run(args("ext", 16, 2, resume)).rc, 0);
    expect_same_search("full", "ext");
    EXPECT_NE(file("ext", "history.csv").find(",violation:SAT:phi,feasible\n"), std::string::npos);
    EXPECT_GE(nlohmann::json::parse(file("ext", "manifest.json"))["tune"]["resume"]["replayed_evaluations"]
                  .get<long>(),
              2);
    fs::remove_all(dir_ / "full");
    fs::remove_all(dir_ / "ext");
  }
  ASSERT_EQ(run(args("c", 8, 1, direct)).rc, 0);
  std::vector<std::string> changed = {"--constraint", "PEAK_TILT<=0.25", "--constraint", "SAT:phi<=0.02",
                                      "--resume"};
  const CommandResult r = run(args("c", 16, 1, changed));
  EXPECT_EQ(r.rc, 2);
  EXPECT_NE(r.err.find("constraints"), std::string::npos) << r.err;
}

TEST_F(TuneResume, AChangedSettingOrASmallerBudgetIsRefusedNamingItAndNothingIsWritten) {
  ASSERT_EQ(run(args("t", 12, 2)).rc, 0);
  const std::string manifest = file("t", "manifest.json");
  struct Case {
    std::vector<std::string> extra;
    long budget;
    std::string must;
  };
  const std::vector<Case> cases = {
      {{"--seed", "4"}, 12, "search_seed: 3 then, 4 now"},
      {{"--algorithm", "GN_CRS2_LM"}, 12, "algorithm: \"GN_DIRECT_L\" then, \"GN_CRS2_LM\" now"},
      {{"--set", "plant.mass=0.9"}, 12, "plant.mass"},
      {{"--set", "tune.validation_seed_count=4"}, 12, "validation.seed_count: 3 then, 4 now"},
      {{"--param", "attitude.pid.phi.kp=0.001:0.5:log"}, 12, "parameters"},
      {{}, 11, "--budget 11: the record"},
  };
  for (const auto& c : cases) {
    std::vector<std::string> a = args("t", c.budget, 1, {"--resume"});
    if (!c.extra.empty() && c.extra[0] == "--seed")
      a[5] = c.extra[1];  // the search's own --seed, changed
    else
      a.insert(a.end(), c.extra.begin(), c.extra.end());
    const CommandResult r = run(a);
    EXPECT_EQ(r.rc, 2) << c.must << ": " << r.err;
    EXPECT_NE(r.err.find(c.must), std::string::npos) << r.err;
    EXPECT_EQ(file("t", "manifest.json"), manifest) << c.must;
    EXPECT_FALSE(fs::exists(dir_ / ".t.resume")) << c.must;
  }
  // A folder of another command is not a record.
  ASSERT_EQ(run({"simulate", kTuneConical, "--set", "experiment.duration=1", "--quiet", "--out", "s"}).rc, 0);
  const CommandResult r = run(args("s", 12, 1, {"--resume"}));
  EXPECT_EQ(r.rc, 2);
  EXPECT_NE(r.err.find("not of quadtune tune"), std::string::npos) << r.err;
  // A folder of the user's that has the checkpoint's name is refused, never replaced.
  write(".u.resume/notes.txt", "mine");
  const CommandResult u = run(args("u", 12, 1));
  EXPECT_EQ(u.rc, 2);
  EXPECT_NE(u.err.find("not a tune checkpoint"), std::string::npos) << u.err;
  EXPECT_EQ(slurp(dir_ / ".u.resume" / "notes.txt"), "mine");
  EXPECT_FALSE(fs::exists(dir_ / "u"));
}

// Two experiment files of one [experiment] name are told apart (the second is "sq#2"): a
// change to either refuses the resume (it was accepted, and replayed the old costs).
TEST_F(TuneResume, ExperimentsSharingANameAreEachPartOfTheFingerprint) {
  const std::string sq = "extends = \"" + kTuneConical + "\"\n[experiment]\nname = \"sq\"\n";
  for (const char* f : {"a.toml", "b.toml"}) write(f, sq);
  write("main.toml", "extends = \"" + kTuneConical + "\"\n[tune]\nexperiments = [\"a.toml\", \"b.toml\"]\n");
  std::vector<std::string> a = args("m", 4, 1);
  a[1] = (dir_ / "main.toml").string();
  ASSERT_EQ(run(a).rc, 0);
  write("a.toml", sq + "[plant]\nmass = 0.45\n");  // the first of the two: the one that was lost
  a = args("m", 6, 1, {"--resume"});
  a[1] = (dir_ / "main.toml").string();
  const CommandResult r = run(a);
  EXPECT_EQ(r.rc, 2) << r.err;
  EXPECT_NE(r.err.find("experiment.sq: "), std::string::npos) << r.err;
}

// history.csv's extension columns: the term columns of the mean aggregation sum to the cost,
// and validation_cost is set exactly on the rows of a new best, the last of them the reported
// validation cost of the best.
TEST_F(TuneResume, TermColumnsSumToTheCostAndEveryNewBestCarriesItsValidationCost) {
  ASSERT_EQ(run(args("t", 12, 2)).rc, 0);
  const auto h = lines(file("t", "history.csv"));
  ASSERT_EQ(h.size(), 13u);
  const auto head = split(h[0]);
  ASSERT_EQ(head.back(), "validation_cost");
  const std::size_t cost = 11, best = 12, first_term = 14;  // 9 PID gains from column 2
  ASSERT_EQ(head[cost], "cost");
  ASSERT_EQ(head[first_term], "term:RMSE:x");
  ASSERT_EQ(head[first_term + 5], "term:RMSE:psi");
  ASSERT_EQ(head.size(), first_term + 7);
  const auto m = nlohmann::json::parse(file("t", "manifest.json"));
  std::vector<double> validation;
  double best_so_far = INFINITY;
  for (std::size_t i = 1; i < h.size(); ++i) {
    const auto f = split(h[i]);
    ASSERT_EQ(f.size(), head.size()) << h[i];
    double sum = 0.0;
    for (std::size_t j = first_term; j < first_term + 6; ++j) sum += std::stod(f[j]);
    const double c = std::stod(f[cost]);
    EXPECT_NEAR(sum, c, 1e-12 * c) << h[i];
    const bool new_best = c < best_so_far;
    best_so_far = std::min(best_so_far, c);
    EXPECT_EQ(std::stod(f[best]), best_so_far);
    EXPECT_EQ(!f.back().empty(), new_best) << h[i];
    if (new_best) validation.push_back(std::stod(f.back()));
  }
  ASSERT_EQ(m["tune"]["bests"].size(), validation.size());
  EXPECT_EQ(m["tune"]["validation_flights"].get<long>(), static_cast<long>(3 * validation.size()));
  EXPECT_EQ(validation.front(), m["tune"]["validation_start"]["cost"].get<double>());
  EXPECT_EQ(validation.back(), m["tune"]["validation_best"]["cost"].get<double>());
  EXPECT_NE(file("t", "report.md").find("Every new best was scored on the validation scenarios"),
            std::string::npos);
}

}  // namespace

// `quadtune verify` end to end (experiments/workflows/verify_run.h, docs/outputs.md "verify"):
// summary.csv and comparison.csv recompute from runs.csv with stats::; the files are byte-identical
// for 1 and 2 threads, for 1 and 2 MPI ranks, and for a campaign killed with SIGKILL and resumed;
// a changed configuration refuses to resume; every bad input exits 2 naming the flag and writes
// nothing; --save-timeseries writes the runs' time series; sequential stopping meets its criterion.
// Flights are 5 s long (experiment.duration) to keep the file fast.
#include <fcntl.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <map>
#include <sstream>
#include <string>
#include <thread>
#include <tuple>
#include <vector>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "experiments/io/input_file.h"
#include "experiments/workflows/verify_run.h"
#include "verification/statistics.h"
#include "verification/summary.h"

#include "tests/support.h"

#ifndef QUADTUNE_BIN
#error "QUADTUNE_BIN must be the path of the quadtune executable"
#endif

namespace {

namespace fs = std::filesystem;
using namespace quadtune::test_support;
using quadtune::bootstrap_seed;
namespace stats = quadtune::stats;

const std::string kConical = (fs::path(QUADTUNE_SOURCE_DIR) / "experiments" / "conical.toml").string();

double num(const std::string& s) { return s == "nan" ? std::nan("") : std::strtod(s.c_str(), nullptr); }

// Equal as written: both NaN, or the same double (the files hold shortest round-trip text).
void expect_same(double expected, const std::string& written, const std::string& what) {
  if (std::isnan(expected))
    EXPECT_EQ(written, "nan") << what;
  else
    EXPECT_EQ(num(written), expected) << what << ": written " << written;
}

bool on_path(const std::string& prog) {
  const char* p = std::getenv("PATH");
  if (!p) return false;
  for (const auto& dir : split(p, ':'))
    if (!dir.empty() && ::access((fs::path(dir) / prog).c_str(), X_OK) == 0) return true;
  return false;
}

using Result = CommandResult;

class Verify : public TempDirTest {
 protected:
  void SetUp() override {
    TempDirTest::SetUp();
    // conical.toml with 5-s flights, drawn mass factors and weight-change times, batches of 4.
    std::ofstream(dir_ / "exp.toml")
        << "extends = \"" << kConical << "\"\n"
        << "[experiment]\nname = \"vtest\"\nduration = 5.0\n"
        << "[weight_change]\nfactor = 1.3\n"
        << "[verify]\ncontrollers = [\"pid\", \"fuzzy_pid\", \"fel\"]\nruns = 10\nbatch = 4\n"
        << "mass = \"uniform\"\nmass_lo = 0.85\nmass_hi = 1.15\nweight_change_time = [1.0, 4.0]\n"
        << "bootstrap_resamples = 400\n";
  }
  std::string exp() const { return (dir_ / "exp.toml").string(); }

  Result run(const std::vector<std::string>& args, const std::string& prefix = "") const {
    return run_in(dir_, QUADTUNE_BIN, args, prefix);
  }
  // verify on exp.toml into `out` with extra flags.
  Result verify(const std::string& out, std::vector<std::string> extra = {},
                const std::string& prefix = "") const {
    std::vector<std::string> a = {"verify", exp(), "--out", out, "--quiet"};
    a.insert(a.end(), extra.begin(), extra.end());
    return run(a, prefix);
  }
  // Starts verify in the background (fork/exec), its output discarded.
  pid_t spawn(const std::string& out, const std::vector<std::string>& extra) const {
    std::vector<std::string> a = {QUADTUNE_BIN, "verify", exp(), "--out", out, "--quiet"};
    a.insert(a.end(), extra.begin(), extra.end());
    const pid_t pid = ::fork();
    if (pid == 0) {
      if (::chdir(dir_.c_str()) != 0) ::_exit(126);
      const int null = ::open("/dev/null", O_RDWR);
      ::dup2(null, STDOUT_FILENO);
      ::dup2(null, STDERR_FILENO);
      std::vector<char*> argv;
      for (auto& s : a) argv.push_back(s.data());
      argv.push_back(nullptr);
      ::execv(QUADTUNE_BIN, argv.data());
      ::_exit(127);
    }
    return pid;
  }
  // Starts a campaign into `out` and sends it `sig` once its checkpoint holds a batch. Returns
  // whether the checkpoint was seen first (false: the campaign ended before) and the wait status.
  std::pair<bool, int> signal_after_a_checkpoint(const std::string& out, const std::vector<std::string>& args,
                                                 int sig) const {
    const pid_t pid = spawn(out, args);
    const bool caught = wait_for_checkpoint(pid, out);
    ::kill(pid, sig);
    int st = 0;
    ::waitpid(pid, &st, 0);
    return {caught, st};
  }
  // SIGKILL: true when the checkpoint was seen first.
  bool kill_after_a_checkpoint(const std::string& out, const std::vector<std::string>& args) const {
    return signal_after_a_checkpoint(out, args, SIGKILL).first;
  }
  // SIGINT: the exit code of a campaign that exited, -1 when it did not get as far as a
  // checkpoint or did not exit.
  int sigint_after_a_checkpoint(const std::string& out, const std::vector<std::string>& args) const {
    const auto [caught, st] = signal_after_a_checkpoint(out, args, SIGINT);
    return caught && WIFEXITED(st) ? WEXITSTATUS(st) : -1;
  }
  // Waits until the checkpoint of `out` holds at least one batch (or the process ends).
  bool wait_for_checkpoint(pid_t pid, const std::string& out) const {
    const fs::path rec = dir_ / ("." + out + ".resume") / "records.bin";
    const auto t0 = std::chrono::steady_clock::now();
    while (std::chrono::steady_clock::now() - t0 < std::chrono::seconds(60)) {
      std::error_code ec;
      if (fs::exists(rec, ec) && fs::file_size(rec, ec) > 200) return true;
      int st;
      if (::waitpid(pid, &st, WNOHANG) == pid) return false;
      std::this_thread::sleep_for(std::chrono::microseconds(200));
    }
    return false;
  }
  std::string file(const std::string& out, const std::string& name) const { return slurp(dir_ / out / name); }
  void expect_same_files(const std::string& a, const std::string& b) const {
    for (const char* f : {"runs.csv", "summary.csv", "comparison.csv"}) {
      const std::string fa = file(a, f), fb = file(b, f);
      EXPECT_FALSE(fa.empty()) << a << "/" << f;
      EXPECT_TRUE(fa == fb) << f << " differs between " << a << " and " << b;
    }
  }
};

// runs.csv parsed: (controller, channel, metric) -> values of the ok runs in run order, plus
// per (run, controller) the status.
struct Runs {
  std::vector<std::string> controllers;  // in first-seen order
  std::map<std::tuple<std::string, std::string, std::string>, std::vector<std::pair<long, double>>>
      values;  // (run, value) of ok runs
  std::map<std::pair<long, std::string>, std::string> status;
  long runs = 0;
};

Runs parse_runs(const std::string& text) {
  Runs r;
  const auto l = lines(text);
  EXPECT_FALSE(l.empty());
  if (l.empty()) return r;
  EXPECT_EQ(l[0],
            "run,controller,seed,mass_factor,status,channel,metric,value,weight_change_time,t_end,prior_"
            "flights,prior_learning,"
            "prior_diverged");
  std::map<std::pair<long, std::string>, std::pair<std::string, std::string>>
      draw;  // seed, mass per (run, controller)
  for (std::size_t i = 1; i < l.size(); ++i) {
    const auto f = split(l[i]);
    EXPECT_EQ(f.size(), 13u) << l[i];
    if (f.size() != 13) continue;
    const long run = std::stol(f[0]);
    if (std::find(r.controllers.begin(), r.controllers.end(), f[1]) == r.controllers.end())
      r.controllers.push_back(f[1]);
    r.status[{run, f[1]}] = f[4];
    r.runs = std::max(r.runs, run + 1);
    EXPECT_TRUE(f[4] == "ok" || f[4] == "diverged") << l[i];
    if (f[4] == "ok") {
      EXPECT_NE(f[7], "nan") << l[i];
      r.values[{f[1], f[5], f[6]}].emplace_back(run, num(f[7]));
    } else {
      EXPECT_EQ(f[7], "nan") << l[i];
    }
    // Common random numbers: every controller's run i has the same seed and mass factor.
    draw[{run, f[1]}] = {f[2], f[3]};
    const auto mine = draw[{run, f[1]}], firsts = draw[{run, r.controllers.front()}];
    EXPECT_EQ(mine, firsts) << "run " << run;
  }
  // 6 metrics for x, y and 7 for z, phi, theta, psi: 40 rows per run and controller.
  EXPECT_EQ(l.size() - 1, static_cast<std::size_t>(r.runs) * r.controllers.size() * 40);
  return r;
}

std::vector<double> just_values(const std::vector<std::pair<long, double>>& v) {
  std::vector<double> x;
  for (const auto& p : v) x.push_back(p.second);
  return x;
}

// ---------------------------------------------------------------------------------------------

TEST_F(Verify, SummaryAndComparisonRecomputeFromRuns) {
  const Result r = verify("a", {"--seed", "7"});
  ASSERT_EQ(r.rc, 0) << r.err;
  const Runs runs = parse_runs(file("a", "runs.csv"));
  ASSERT_EQ(runs.runs, 10);
  ASSERT_EQ(runs.controllers, (std::vector<std::string>{"pid", "fuzzy_pid", "fel"}));

  const auto s = lines(file("a", "summary.csv"));
  ASSERT_FALSE(s.empty());
  EXPECT_EQ(s[0], "controller,channel,metric,n,mean,std,ci_low,ci_high,ci_method,confidence");
  // 40 cells x (t, bca) + the failure rate, per controller.
  EXPECT_EQ(s.size() - 1, 3u * (40 * 2 + 1));
  long checked_t = 0, checked_bca = 0, checked_fail = 0;
  for (std::size_t i = 1; i < s.size(); ++i) {
    const auto f = split(s[i]);
    ASSERT_EQ(f.size(), 10u) << s[i];
    EXPECT_EQ(f[9], "0.95");
    if (f[1] == "all") {
      EXPECT_EQ(f[2], "failure_rate");
      EXPECT_EQ(f[8], "clopper_pearson");
      long k = 0;
      for (long run = 0; run < runs.runs; ++run) k += runs.status.at({run, f[0]}) == "diverged";
      EXPECT_EQ(f[3], "10");
      expect_same(static_cast<double>(k) / 10.0, f[4], s[i]);
      const auto cp = stats::clopper_pearson(k, 10, 0.95);
      expect_same(cp.low, f[6], s[i]);
      expect_same(cp.high, f[7], s[i]);
      ++checked_fail;
      continue;
    }
    const auto it = runs.values.find({f[0], f[1], f[2]});
    const std::vector<double> x = it == runs.values.end() ? std::vector<double>{} : just_values(it->second);
    EXPECT_EQ(std::stol(f[3]), static_cast<long>(x.size())) << s[i];
    expect_same(stats::mean(x), f[4], s[i]);
    expect_same(stats::sample_std(x), f[5], s[i]);
    if (f[8] == "t") {
      const auto iv = stats::t_interval(x, 0.95);
      expect_same(iv.low, f[6], s[i]);
      expect_same(iv.high, f[7], s[i]);
      ++checked_t;
    } else {
      ASSERT_EQ(f[8], "bca");
      const auto iv =
          stats::bca_interval(x, 0.95, {400, bootstrap_seed(7, "summary/" + f[0] + "/" + f[1] + "/" + f[2])});
      expect_same(iv.low, f[6], s[i]);
      expect_same(iv.high, f[7], s[i]);
      ++checked_bca;
    }
  }
  EXPECT_EQ(checked_t, 120);
  EXPECT_EQ(checked_bca, 120);
  EXPECT_EQ(checked_fail, 3);

  const auto c = lines(file("a", "comparison.csv"));
  ASSERT_FALSE(c.empty());
  EXPECT_EQ(c[0], "baseline,candidate,channel,metric,n_pairs,improvement_pct,ci_low,ci_high,p_value");
  EXPECT_EQ(c.size() - 1, 3u * 40);  // pid->fuzzy_pid, pid->fel, fuzzy_pid->fel
  std::vector<std::pair<std::string, std::string>> pairs;
  for (std::size_t i = 1; i < c.size(); ++i) {
    const auto f = split(c[i]);
    ASSERT_EQ(f.size(), 9u) << c[i];
    if (pairs.empty() || pairs.back() != std::make_pair(f[0], f[1])) pairs.emplace_back(f[0], f[1]);
    // Pairs: the runs ok for both, in run order.
    std::map<long, double> b, d;
    for (const auto& [run, v] : runs.values.at({f[0], f[2], f[3]})) b[run] = v;
    for (const auto& [run, v] : runs.values.at({f[1], f[2], f[3]})) d[run] = v;
    std::vector<double> xb, xc;
    for (const auto& [run, v] : b)
      if (d.count(run)) {
        xb.push_back(v);
        xc.push_back(d[run]);
      }
    EXPECT_EQ(std::stol(f[4]), static_cast<long>(xb.size())) << c[i];
    const auto cmp = stats::compare_paired(
        xb, xc, 0.95, {400, bootstrap_seed(7, "compare/" + f[0] + "/" + f[1] + "/" + f[2] + "/" + f[3])});
    expect_same(cmp.improvement_pct, f[5], c[i]);
    expect_same(cmp.ci_low, f[6], c[i]);
    expect_same(cmp.ci_high, f[7], c[i]);
    expect_same(cmp.p_value, f[8], c[i]);
    // The sign convention of outputs.md: positive = candidate smaller.
    EXPECT_NEAR(num(f[5]), 100.0 * (1.0 - stats::mean(xc) / stats::mean(xb)),
                1e-9 * std::max(1.0, std::abs(num(f[5]))))
        << c[i];
  }
  EXPECT_EQ(pairs, (std::vector<std::pair<std::string, std::string>>{
                       {"pid", "fuzzy_pid"}, {"pid", "fel"}, {"fuzzy_pid", "fel"}}));

  // The report: tables in the shape of the paper's Tables 1-2 for every comparison, failure rates,
  // settings, the stopping reason, the figures; the manifest vouches for every file.
  const std::string rep = file("a", "report.md");
  for (const char* part :
       {"### pid -> fuzzy_pid", "### pid -> fel", "### fuzzy_pid -> fel", "| roll (phi) |",
        "| pitch (theta) |", "| yaw (psi) |", "| RMSE | MAE | IAE | ISE | ITAE | ITSE | IAC |",
        "## Failure rates", "Clopper-Pearson", "Wilcoxon signed-rank", "uniform in [0.85, 1.15]",
        "Stopping: the 10 runs asked for were flown"})
    EXPECT_NE(rep.find(part), std::string::npos) << "report.md lacks \"" << part << "\"";
  const auto m = nlohmann::json::parse(file("a", "manifest.json"));
  EXPECT_EQ(m["verify"]["runs"], 10);
  for (const char* f : {"runs.csv", "summary.csv", "comparison.csv", "report.md", "manifest.json"})
    EXPECT_NE(std::find(m["outputs"].begin(), m["outputs"].end(), f), m["outputs"].end()) << f;
  if (on_path("gnuplot")) {
    EXPECT_TRUE(fs::exists(dir_ / "a" / "metrics.png"));
    EXPECT_TRUE(fs::exists(dir_ / "a" / "improvements.png"));
  }
  for (const auto& e : fs::directory_iterator(dir_ / "a"))
    EXPECT_NE(e.path().filename().string()[0], '.') << e.path();
  EXPECT_FALSE(fs::exists(dir_ / ".a.resume")) << "the checkpoint is removed after a successful commit";
}

TEST_F(Verify, ByteIdenticalForOneAndTwoThreads) {
  ASSERT_EQ(verify("t1", {"--threads", "1"}).rc, 0);
  ASSERT_EQ(verify("t2", {"--threads", "2"}).rc, 0);
  expect_same_files("t1", "t2");
}

TEST_F(Verify, ByteIdenticalForOneAndTwoMpiRanks) {
#ifndef QUADTUNE_HAVE_MPI
  GTEST_SKIP() << "quadtune was built without MPI (CMake found no MPI)";
#else
  if (!on_path("mpirun")) GTEST_SKIP() << "mpirun is not on PATH";
  ASSERT_EQ(verify("r1", {"--threads", "1"}).rc, 0);
  // Under the sanitizers, LeakSanitizer reports Open MPI's own allocations (libmpi and its
  // dlopen'ed plugins, never freed at MPI_Finalize): leak checking is off for the ranks only; every
  // other test checks quadtune's code for leaks, the one-rank run above included.
  const Result r = verify("r2", {"--threads", "1"},
                          "ASAN_OPTIONS=detect_leaks=0:abort_on_error=1 mpirun -x ASAN_OPTIONS "
                          "--oversubscribe --allow-run-as-root -np 2 ");
  ASSERT_EQ(r.rc, 0) << r.err << r.out;
  expect_same_files("r1", "r2");
  // One process and two ranks: rank 1 wrote nothing of its own.
  EXPECT_FALSE(fs::exists(dir_ / "results"));
  EXPECT_EQ(nlohmann::json::parse(file("r2", "manifest.json"))["mpi_ranks"], 2);
  EXPECT_EQ(nlohmann::json::parse(file("r1", "manifest.json"))["mpi_ranks"], 1);
#endif
}

TEST_F(Verify, KilledCampaignResumesByteIdentical) {
  // Long enough to kill mid-way: 60 batches of 2 runs of 3 controllers, one thread.
  const std::vector<std::string> args = {"--runs", "120", "--batch", "2", "--threads", "1", "--ci", "t"};
  ASSERT_EQ(verify("whole", args).rc, 0);
  const pid_t pid = spawn("cut", args);
  ASSERT_GT(pid, 0);
  const bool caught = wait_for_checkpoint(pid, "cut");
  ::kill(pid, SIGKILL);
  int st = 0;
  ::waitpid(pid, &st, 0);
  ASSERT_TRUE(caught) << "the campaign ended before its first checkpoint could be seen";
  ASSERT_TRUE(WIFSIGNALED(st)) << "the campaign finished before the kill: make it longer";
  EXPECT_FALSE(fs::exists(dir_ / "cut")) << "nothing is committed before the campaign ends";
  const Result r = run([&] {  // not --quiet: the closing line
    std::vector<std::string> a = {"verify", exp(), "--out", "cut"};
    a.insert(a.end(), args.begin(), args.end());
    a.push_back("--resume");
    return a;
  }());
  ASSERT_EQ(r.rc, 0) << r.err;
  expect_same_files("whole", "cut");
  const auto m = nlohmann::json::parse(file("cut", "manifest.json"));
  // The closing line counts the whole campaign and says how many runs came from the checkpoint.
  const long resumed = m["verify"]["runs_resumed"].get<long>();
  const std::string closing = "120 runs x 3 controllers (" + std::to_string(resumed) +
                              " from the checkpoint, " + std::to_string(120 - resumed) + " flown now) in ";
  EXPECT_NE(r.out.find(closing), std::string::npos) << r.out;
  EXPECT_GT(m["verify"]["runs_resumed"].get<long>(), 0);
  EXPECT_LT(m["verify"]["runs_resumed"].get<long>(), 120);
  EXPECT_FALSE(fs::exists(dir_ / ".cut.resume"));
}

TEST_F(Verify, InterruptedBySigintExits130AndResumes) {
  const std::vector<std::string> args = {"--runs", "120", "--batch", "2", "--threads", "1", "--ci", "t"};
  ASSERT_EQ(verify("old", {"--runs", "3", "--ci", "t"}).rc, 0);  // a previous result in the folder
  const std::string before = file("old", "runs.csv");
  EXPECT_EQ(sigint_after_a_checkpoint("old", args), 130);
  EXPECT_EQ(file("old", "runs.csv"), before) << "the previous complete result stays in place";
  auto resumed = args;
  resumed.push_back("--resume");
  ASSERT_EQ(verify("old", resumed).rc, 0);
  ASSERT_EQ(verify("whole", args).rc, 0);
  expect_same_files("whole", "old");
  // --resume on a complete campaign: nothing to do, nothing changed.
  const std::string done = file("old", "runs.csv");
  const Result again = verify("old", resumed);
  EXPECT_EQ(again.rc, 0) << again.err;
  EXPECT_EQ(file("old", "runs.csv"), done);
}

// A campaign started with --resume (no checkpoint yet) and interrupted: the command it prints
// continues it (its checkpoint was made with the full fingerprint, not the identity, and refused).
TEST_F(Verify, ACampaignStartedWithResumeAndInterruptedResumes) {
  const std::vector<std::string> args = {"--controllers", "pid", "--runs", "60", "--batch", "2",
                                         "--threads",     "1",   "--ci",   "t",  "--resume"};
  EXPECT_EQ(sigint_after_a_checkpoint("fresh", args), 130);
  const Result r = verify("fresh", args);
  EXPECT_EQ(r.rc, 0) << r.err;
  EXPECT_TRUE(fs::exists(dir_ / "fresh" / "records.bin"));
}

// The command printed at an interruption works when --out held another command's result (issue
// 19, item 5: the resume was refused with exit 2): the checkpoint beside --out decides.
TEST_F(Verify, ResumeWorksWhereTheCampaignReplacesAnotherCommandsResult) {
  const std::vector<std::string> args = {"--runs", "120", "--batch", "2", "--threads", "1", "--ci", "t"};
  ASSERT_EQ(run({"simulate", exp(), "--set", "experiment.duration=1", "--quiet", "--out", "sim"}).rc, 0);
  EXPECT_EQ(sigint_after_a_checkpoint("sim", args), 130);
  EXPECT_TRUE(fs::exists(dir_ / "sim" / "metrics.csv")) << "simulate's result stays until the campaign ends";
  auto resumed = args;
  resumed.push_back("--resume");
  const Result r = verify("sim", resumed);
  ASSERT_EQ(r.rc, 0) << r.err;
  ASSERT_EQ(verify("whole", args).rc, 0);
  expect_same_files("whole", "sim");
}

// A link swapped in for records.bin while the campaign runs is not written through (issue 19,
// item 2: the appends followed it): the append sees another file and the campaign fails.
TEST_F(Verify, ACheckpointReplacedByALinkDuringTheCampaignIsNotWrittenThrough) {
  const std::string victim_text = "the victim's bytes\n";
  std::ofstream(dir_ / "victim.txt") << victim_text;
  const pid_t pid = spawn("l", {"--runs", "400", "--batch", "2", "--threads", "1", "--ci", "t"});
  const bool caught = wait_for_checkpoint(pid, "l");
  const fs::path rec = dir_ / ".l.resume" / "records.bin";
  std::error_code ec;
  fs::rename(rec, dir_ / "moved.bin", ec);
  fs::create_symlink(dir_ / "victim.txt", rec, ec);
  int st = 0;
  ::waitpid(pid, &st, 0);
  ASSERT_TRUE(caught);
  ASSERT_TRUE(WIFEXITED(st));
  EXPECT_NE(WEXITSTATUS(st), 0) << "the campaign cannot go on without its checkpoint";
  EXPECT_EQ(slurp(dir_ / "victim.txt"), victim_text);
  EXPECT_FALSE(fs::exists(dir_ / "l"));
}

TEST_F(Verify, ChangedConfigurationRefusesToResume) {
  const std::vector<std::string> args = {"--runs", "120", "--batch", "2", "--threads", "1", "--ci", "t"};
  ASSERT_TRUE(kill_after_a_checkpoint("c", args));
  const fs::path ckpt = dir_ / ".c.resume" / "records.bin";
  ASSERT_TRUE(fs::exists(ckpt));
  const std::string saved = slurp(ckpt);
  auto with = [&](std::vector<std::string> more) {
    auto a = args;
    a.insert(a.end(), more.begin(), more.end());
    a.push_back("--resume");
    return a;
  };
  // A changed experiment key: the configuration of every controller differs, and the message
  // names the key with both values (issue 19, item 9: it named each controller's hash).
  Result r = verify("c", with({"--set", "weight_change.factor=1.2"}));
  EXPECT_EQ(r.rc, 2) << r.err;
  EXPECT_NE(r.err.find("--resume"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("weight_change.factor: 1.3 then, 1.2 now (fel, fuzzy_pid, pid)"), std::string::npos)
      << r.err;
  EXPECT_EQ(r.err.find("experiment.pid"), std::string::npos) << r.err;
  // A changed campaign setting.
  r = verify("c", with({"--seed", "2"}));
  EXPECT_EQ(r.rc, 2) << r.err;
  EXPECT_NE(r.err.find("campaign.seed: 1 then, 2 now"), std::string::npos) << r.err;
  EXPECT_EQ(slurp(ckpt), saved) << "a refused resume leaves the checkpoint as it was";
  EXPECT_FALSE(fs::exists(dir_ / "c"));
  // --threads is not part of the fingerprint (the later --threads wins over the earlier).
  r = verify("c", {"--runs", "120", "--batch", "2", "--threads", "2", "--ci", "t", "--resume"});
  EXPECT_EQ(r.rc, 0) << r.err;
  EXPECT_TRUE(fs::exists(dir_ / "c" / "runs.csv"));
}

// A checkpoint altered with its block hash recomputed (issue 19, item 4: controller 99 wrote rows
// named "?", -7 read as fel, status 5 as diverged, run 1e15 was taken; ASan: heap-use-after-free
// in the name lookup) is refused with exit 2 and left as it was; the untouched one resumes.
TEST_F(Verify, AlteredCheckpointWithItsHashRecomputedIsRefused) {
  const std::vector<std::string> args = {"--runs", "120", "--batch", "2", "--threads", "1", "--ci", "t"};
  ASSERT_TRUE(kill_after_a_checkpoint("a", args));
  const fs::path ckpt = dir_ / ".a.resume" / "records.bin";
  const std::string saved = slurp(ckpt);
  // records.bin: the header line "quadtune-verify-checkpoint 2", a 64-character SHA-256 line, then
  // blocks of 32 bytes of head, n x kRecordBytes, the payload's SHA-256 (64 hex characters).
  const std::size_t header = saved.find('\n', saved.find('\n') + 1) + 1, head = 32;
  ASSERT_GE(saved.size(), header + head + quadtune::kRecordBytes + 64);
  std::int64_t n = 0;
  std::memcpy(&n, saved.data() + header + 24, 8);
  const std::size_t payload = static_cast<std::size_t>(n) * quadtune::kRecordBytes;
  auto altered = [&](std::size_t offset, auto value) {
    std::string b = saved;
    std::memcpy(b.data() + header + head + offset, &value, sizeof value);
    const std::string sum = quadtune::sha256_hex(b.substr(header + head, payload));
    b.replace(header + head + payload, 64, sum);
    return b;
  };
  // Offsets in the first record: run i64 @0, controller i32 @32, status i32 @36 (serialize_records).
  const std::vector<std::tuple<std::string, std::size_t, std::int64_t, int>> cases = {
      {"controller 99", 32, 99, 4},
      {"controller -7", 32, -7, 4},
      {"status 5", 36, 5, 4},
      {"run 1000000000000000", 0, 1000000000000000, 8}};
  for (const auto& [what, offset, value, size] : cases) {
    SCOPED_TRACE(what);
    const std::string b =
        size == 4 ? altered(offset, static_cast<std::int32_t>(value)) : altered(offset, value);
    std::ofstream(ckpt, std::ios::binary) << b;
    auto a = args;
    a.push_back("--resume");
    const Result r = verify("a", a);
    EXPECT_EQ(r.rc, 2) << r.err;
    EXPECT_NE(r.err.find(what), std::string::npos) << r.err;
    EXPECT_NE(r.err.find("altered"), std::string::npos) << r.err;
    EXPECT_EQ(slurp(ckpt), b) << "a refused checkpoint is left as it was";
    EXPECT_FALSE(fs::exists(dir_ / "a"));
  }
  std::ofstream(ckpt, std::ios::binary) << saved;
  auto a = args;
  a.push_back("--resume");
  EXPECT_EQ(verify("a", a).rc, 0);
}

TEST_F(Verify, BadInputExits2NamingTheFlagAndWritesNothing) {
  // A folder written by another command, for --resume.
  fs::create_directories(dir_ / "tuned");
  std::ofstream(dir_ / "tuned" / "manifest.json")
      << R"({"tool": {"name": "quadtune"}, "command": "quadtune tune x.toml", "tune": {}})";
  const std::string tuned_before = slurp(dir_ / "tuned" / "manifest.json");
  struct Case {
    std::vector<std::string> args;
    std::vector<std::string> message;
  };
  const std::vector<Case> cases = {
      {{"--controllers", "pid,lqr"}, {"--controllers", "lqr", "pid, fuzzy_pid, fel"}},
      {{"--runs", "0"}, {"--runs", "0", "[1, 100000000]"}},
      {{"--confidence", "1.5"}, {"--confidence", "1.5", "(0, 1)"}},
      {{"--confidence", "0"}, {"--confidence", "(0, 1)"}},
      {{"--save-timeseries", "3,10"}, {"--save-timeseries", "10", "[0, 9]"}},
      {{"--controllers", "pid", "--params-for", "fel=best.toml"},
       {"--params-for", "fel", "not in --controllers", "pid"}},
      {{"--until-halfwidth", "0.1"}, {"--until-halfwidth", "0.1", "--max-runs"}},
      {{"--max-runs", "50"}, {"--max-runs", "--until-halfwidth"}},
  };
  for (const auto& c : cases) {
    const Result r = verify("bad", c.args);
    EXPECT_EQ(r.rc, 2) << c.args[0] << ": " << r.err;
    for (const auto& part : c.message)
      EXPECT_NE(r.err.find(part), std::string::npos)
          << "message \"" << r.err << "\" lacks \"" << part << "\"";
    EXPECT_FALSE(fs::exists(dir_ / "bad")) << c.args[0];
    EXPECT_FALSE(fs::exists(dir_ / ".bad.resume")) << c.args[0];
  }
  const Result r = verify("tuned", {"--resume"});
  EXPECT_EQ(r.rc, 2) << r.err;
  for (const char* part : {"--resume", "another command", "quadtune tune"})
    EXPECT_NE(r.err.find(part), std::string::npos) << r.err;
  EXPECT_EQ(slurp(dir_ / "tuned" / "manifest.json"), tuned_before);
  EXPECT_FALSE(fs::exists(dir_ / ".tuned.resume"));
  EXPECT_FALSE(fs::exists(dir_ / ".tuned.lock"));
  for (const auto& e : fs::directory_iterator(dir_))
    EXPECT_EQ(e.path().filename().string().find(".bad"), std::string::npos)
        << e.path() << ": bad input writes nothing";
}

TEST_F(Verify, SaveTimeseriesWritesTheRunsFlights) {
  ASSERT_EQ(verify("ts", {"--controllers", "pid,fel", "--runs", "4", "--save-timeseries", "1,3"}).rc, 0);
  const Runs runs = parse_runs(file("ts", "runs.csv"));
  for (const char* c : {"pid", "fel"})
    for (long run : {1L, 3L}) {
      const fs::path p = dir_ / "ts" / "runs" / (std::to_string(run) + "-" + c) / "timeseries.csv";
      ASSERT_TRUE(fs::exists(p)) << p;
      const auto l = lines(slurp(p));
      ASSERT_EQ(l.size(), 501u) << p;  // header + 5 s / 0.01 s
      const auto head = split(l[0]);
      const auto col = [&](const std::string& n) {
        return std::find(head.begin(), head.end(), n) - head.begin();
      };
      // The RMSE of x recomputed from the time series is the campaign's (same flight).
      double sq = 0.0;
      for (std::size_t k = 1; k < l.size(); ++k) {
        const auto f = split(l[k]);
        const double e = num(f[col("x_ref")]) - num(f[col("x")]);
        sq += e * e;
      }
      double rmse = std::nan("");
      for (const auto& [r, v] : runs.values.at({c, "x", "RMSE"}))
        if (r == run) rmse = v;
      EXPECT_NEAR(std::sqrt(sq / 500.0), rmse, 1e-12 * rmse) << p;
    }
  EXPECT_FALSE(fs::exists(dir_ / "ts" / "runs" / "0-pid"));
  const auto m = nlohmann::json::parse(file("ts", "manifest.json"));
  EXPECT_NE(std::find(m["outputs"].begin(), m["outputs"].end(), "runs/3-fel/timeseries.csv"),
            m["outputs"].end());
}

TEST_F(Verify, SequentialStoppingMeetsItsCriterion) {
  const Result r = verify("seq", {"--controllers", "pid", "--runs", "4", "--until-halfwidth", "0.1",
                                  "--max-runs", "40", "--ci", "t"});
  ASSERT_EQ(r.rc, 0) << r.err;
  const Runs runs = parse_runs(file("seq", "runs.csv"));
  EXPECT_GT(runs.runs, 4);
  EXPECT_LE(runs.runs, 40);
  EXPECT_EQ(runs.runs % 4, 0) << "whole batches";
  const auto s = lines(file("seq", "summary.csv"));
  double widest = 0.0;
  for (std::size_t i = 1; i < s.size(); ++i) {
    const auto f = split(s[i]);
    if (f[1] == "all") continue;
    widest = std::max(widest, 0.5 * (num(f[7]) - num(f[6])) / std::abs(num(f[4])));
  }
  const std::string rep = file("seq", "report.md");
  if (runs.runs < 40) {
    EXPECT_LT(widest, 0.1);
    EXPECT_NE(
        rep.find("every interval's half-width < 0.1 |mean| after " + std::to_string(runs.runs) + " runs"),
        std::string::npos)
        << rep;
  } else {
    EXPECT_NE(rep.find("--max-runs 40 reached"), std::string::npos) << rep;
  }
  // Deterministic: the same command stops at the same run with another thread count.
  ASSERT_EQ(verify("seq2", {"--controllers", "pid", "--runs", "4", "--until-halfwidth", "0.1", "--max-runs",
                            "40", "--ci", "t", "--threads", "1"})
                .rc,
            0);
  expect_same_files("seq", "seq2");
}

}  // namespace

// ---------------------------------------------------------------------------------------------
// The verify run's pieces without a campaign (experiments/workflows/verify_run.h): the records'
// bytes (checkpoint, MPI gather), the fingerprint difference a refused resume prints, the
// summary.csv and comparison.csv rows.

namespace quadtune {
namespace {

RunRecord record(long run, int controller, RunStatus status, double base) {
  RunRecord r;
  r.draw = {run, 0x7FFFFFFFFFFFFFFFULL - static_cast<std::uint64_t>(run), 1.0 + base, 45.0 - base, {}};
  r.controller = controller;
  r.status = status;
  r.t_end = 60.0 - base;
  r.prior_diverged = controller + 3;
  r.metrics.rows = 6000 + run;
  for (int c = 0; c < kNumChannels; ++c) {
    ChannelMetrics& m = r.metrics.channel[c];
    m.rmse = base + c;
    m.mae = -0.0;
    m.iae = 1.0 / 3.0;
    m.ise = 5e-324;  // the smallest subnormal
    m.itae = std::numeric_limits<double>::infinity();
    m.itse = std::nan("");
    m.iac = 1e300;
  }
  return r;
}


TEST(VerifyRunRecords, BytesRoundTripBitExactAtAFixedSizePerRecord) {
  const std::vector<RunRecord> in = {record(0, 0, RunStatus::kOk, 0.25),
                                     record(0, 1, RunStatus::kDiverged, 0.5),
                                     record(917, 2, RunStatus::kOk, 1e-17)};
  const std::string bytes = serialize_records(in);
  // 4 eight-byte draw fields, controller and status as 4 bytes each, t_end, prior_diverged as 4
  // bytes, rows, 6 x 7 metrics.
  EXPECT_EQ(kRecordBytes, 8u * 4 + 4 * 2 + 8 + 4 + 8 + 8 * 6 * 7);
  ASSERT_EQ(bytes.size(), 3 * kRecordBytes);
  const std::vector<RunRecord> out = deserialize_records(bytes);
  ASSERT_EQ(out.size(), in.size());
  for (std::size_t i = 0; i < in.size(); ++i) {
    EXPECT_EQ(out[i].draw.run, in[i].draw.run);
    EXPECT_EQ(out[i].draw.seed, in[i].draw.seed);
    EXPECT_TRUE(same_bits(out[i].draw.mass_factor, in[i].draw.mass_factor));
    EXPECT_TRUE(same_bits(out[i].draw.weight_change_time, in[i].draw.weight_change_time));
    EXPECT_EQ(out[i].controller, in[i].controller);
    EXPECT_EQ(out[i].status, in[i].status);
    EXPECT_TRUE(same_bits(out[i].t_end, in[i].t_end));
    EXPECT_EQ(out[i].prior_diverged, in[i].prior_diverged);
    EXPECT_EQ(out[i].metrics.rows, in[i].metrics.rows);
    for (int c = 0; c < kNumChannels; ++c)
      for (int m = 0; m < 7; ++m)
        EXPECT_TRUE(same_bits(out[i].metrics.channel[c][m], in[i].metrics.channel[c][m]))
            << i << " " << c << " " << m;
  }
  // The first field is the run, little-endian.
  EXPECT_EQ(static_cast<unsigned char>(
                serialize_records(std::vector<RunRecord>{record(258, 0, RunStatus::kOk, 0)})[1]),
            1u);
  // A cut record is refused, not read short.
  EXPECT_THROW(deserialize_records(bytes.substr(0, bytes.size() - 1)), std::runtime_error);
  EXPECT_TRUE(deserialize_records("").empty());
}

TEST(VerifyRunFingerprint, TheDifferenceNamesEachChangedPartThenAndNow) {
  const nlohmann::json then = {{"campaign", {{"runs", 12}, {"seed", 1}}}, {"experiment", {{"pid", "abc"}}}};
  nlohmann::json now = then;
  EXPECT_EQ(fingerprint_difference(then, now), "");
  now["campaign"]["runs"] = 8;
  EXPECT_EQ(fingerprint_difference(then, now), "campaign.runs: 12 then, 8 now");
  now["experiment"]["pid"] = "def";
  now["campaign"]["batch"] = 5;
  EXPECT_EQ(
      fingerprint_difference(then, now),
      "campaign.batch: (absent) then, 5 now; campaign.runs: 12 then, 8 now; experiment.pid: \"abc\" then, "
      "\"def\" now "
      "(the resolved configuration of pid: the experiment file, --params, --params-for or --set changed)");
  nlohmann::json many = then;
  for (int i = 0; i < 8; ++i) many["campaign"]["k" + std::to_string(i)] = i;
  const std::string d = fingerprint_difference(then, many);
  EXPECT_EQ(std::count(d.begin(), d.end(), ';'), 6) << d;  // six named, then "and 2 more"
  EXPECT_EQ(d.substr(d.size() - 10), "and 2 more") << d;
}

TEST(VerifyRunCsv, SummaryAndComparisonRowsHaveTheColumnsOfTheContract) {
  VerifySetup s;
  s.settings.controllers = {ControllerKind::kPid, ControllerKind::kFel};
  s.settings.confidence = 0.9;
  SummaryRow a;
  a.controller = 1;
  a.channel = kChPhi;
  a.metric = 3;  // ISE
  a.method = "bca";
  a.n = 20;
  a.mean = 0.5;
  a.std = 0.25;
  a.ci_low = 0.375;
  a.ci_high = 0.625;
  SummaryRow f;
  f.controller = 0;
  f.metric = kFailureRateMetric;
  f.method = "clopper_pearson";
  f.n = 20;
  f.mean = 0.0;
  f.std = 0.0;
  f.ci_low = 0.0;
  f.ci_high = 0.1391;
  const std::vector<SummaryRow> rows = {a, f};
  EXPECT_EQ(summary_csv(s, rows),
            "controller,channel,metric,n,mean,std,ci_low,ci_high,ci_method,confidence\n"
            "fel,phi,ISE,20,0.5,0.25,0.375,0.625,bca,0.9\n"
            "pid,all,failure_rate,20,0,0,0,0.1391,clopper_pearson,0.9\n");
  EXPECT_EQ(comparison_csv(s, {}),
            "baseline,candidate,channel,metric,n_pairs,improvement_pct,ci_low,ci_high,p_value\n");
}

}  // namespace
}  // namespace quadtune

// Kill-safety: simulate, tune, verify and reproduce killed with SIGKILL at 10 to 24 moments of a run
// leave a complete result (the previous one or the new one) and no staging folder after the next
// run; SIGINT and SIGTERM stop cleanly.
#include "tests/hardening/hardening.h"

namespace quadtune::hardening {
namespace {

// The folder is a complete result: its manifest lists exactly the files present (and itself), and
// every file's SHA-256 matches. Returns "" or what is wrong.
std::string incomplete(const fs::path& dir) {
  if (!fs::is_directory(dir)) return "no folder";
  json m;
  try {
    m = json::parse(slurp(dir / "manifest.json"));
  } catch (const std::exception& e) {
    return std::string("manifest.json unreadable: ") + e.what();
  }
  if (!m.contains("outputs") || !m.contains("sha256")) return "manifest without outputs/sha256";
  std::set<std::string> listed, present;
  for (const auto& o : m["outputs"]) listed.insert(o.get<std::string>());
  for (const auto& e : fs::recursive_directory_iterator(dir))
    if (!e.is_directory()) present.insert(fs::relative(e.path(), dir).generic_string());
  if (listed != present) {
    std::string d = "files present differ from the manifest's outputs:";
    for (const auto& p : present) d += " " + p;
    return d;
  }
  for (const auto& [name, sum] : m["sha256"].items()) {
    if (file_sha256(dir / name) != sum.get<std::string>())
      return name + ": SHA-256 does not match the manifest";
  }
  return "";
}

std::vector<fs::path> staging_leftovers(const fs::path& out) {
  std::vector<fs::path> left;
  const std::string prefix = "." + out.filename().string() + ".staging-";
  for (const auto& e : fs::directory_iterator(out.parent_path()))
    if (e.path().filename().string().rfind(prefix, 0) == 0) left.push_back(e.path());
  return left;
}

// The quadtune binary with `args` in the background, stdout discarded, stderr into `err`.
pid_t spawn(const std::vector<std::string>& args, const std::string& err = "/dev/null") {
  const pid_t pid = ::fork();
  if (pid == 0) {
    std::vector<char*> argv;
    static const std::string bin = QUADTUNE_BIN;
    argv.push_back(const_cast<char*>(bin.c_str()));
    for (const auto& a : args) argv.push_back(const_cast<char*>(a.c_str()));
    argv.push_back(nullptr);
    const int null = ::open("/dev/null", O_WRONLY);
    ::dup2(null, 1);
    ::dup2(::open(err.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644), 2);
    ::execv(bin.c_str(), argv.data());
    ::_exit(127);
  }
  return pid;
}

int wait_exit(pid_t pid) {
  int st = 0;
  ::waitpid(pid, &st, 0);
  if (WIFEXITED(st)) return WEXITSTATUS(st);
  if (WIFSIGNALED(st)) return 128 + WTERMSIG(st);
  return -1;
}

// A command to kill: its arguments for run `id` (they must name --out), and the id of the run
// whose result a complete folder holds (read from its manifest's command line).
struct KillCase {
  std::function<std::vector<std::string>(int id)> args;
  std::function<int(const fs::path& out)> id_of;
  int moments = 24;
};

// "--seed N" tells the runs apart.
KillCase seeded(std::vector<std::string> base, const fs::path& out) {
  KillCase k;
  k.args = [base, out](int seed) {
    std::vector<std::string> a = base;
    a.insert(a.end(), {"--seed", std::to_string(seed), "--out", out.string()});
    return a;
  };
  k.id_of = [](const fs::path& o) {
    const std::string cmd = json::parse(slurp(o / "manifest.json"))["command"];
    return std::stoi(cmd.substr(cmd.find("--seed ") + 7));
  };
  return k;
}

// Runs run 1 to completion (timing it), then `moments` times a new run killed with SIGKILL at
// moments spread over that time; after each kill the folder must be complete -- the previous
// result or the new one. Then a run to completion removes every staging leftover.
//
// Under the sanitizers half the moments (rounded up): what a kill may leave is the file protocol's
// business, checked at every moment in Release; the instrumented pass checks the same code paths
// for memory errors, and these runs were a sixth of its test time (tests/README.md, "Time").
void kill_at_many_moments(const KillCase& k, const fs::path& out) {
#ifdef QUADTUNE_SANITIZED_BUILD
  const int moments = (k.moments + 1) / 2;
#else
  const int moments = k.moments;
#endif
  // T: the shorter of two complete runs (the first one also warms the caches: under the
  // sanitizers a first run of tune took twice as long as the next, and with T from it alone half
  // of the kills hit finished runs), so that under a loaded machine the kills still fall inside
  // the runs.
  double T = 1e300;
  for (int rep = 0; rep < 2; ++rep) {
    const auto t0 = std::chrono::steady_clock::now();
    ASSERT_EQ(wait_exit(spawn(k.args(1))), 0);
    T = std::min(T, std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
  }
  ASSERT_EQ(incomplete(out), "");
  int previous = 0, fresh = 0, killed = 0;
  for (int i = 0; i < moments; ++i) {
    const int before = k.id_of(out);
    const auto t0 = std::chrono::steady_clock::now();
    const pid_t pid = spawn(k.args(100 + i));
    const double at = T * 1.2 * i / moments;
    // Wait until the moment, watching the run: one that ends before it shows that the machine got
    // faster than when T was measured (a loaded ctest -j2 makes T vary 2x), and T follows, so that
    // the later moments still fall inside the runs.
    int st = 0;
    pid_t ended = 0;
    while ((ended = ::waitpid(pid, &st, WNOHANG)) == 0 &&
           std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count() < at)
      std::this_thread::sleep_for(std::chrono::milliseconds(2));
    int rc = 0;
    if (ended == pid) {
      T = std::min(T, std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
      rc = WIFEXITED(st) ? WEXITSTATUS(st) : -1;
    } else {
      ::kill(pid, SIGKILL);
      rc = wait_exit(pid);
    }
    killed += rc == 128 + SIGKILL;
    const std::string what = incomplete(out);
    ASSERT_EQ(what, "") << "killed after " << at << " s of " << T << " s";
    const int now = k.id_of(out);
    if (now == before)
      ++previous;
    else if (now == 100 + i)
      ++fresh;
    else
      ADD_FAILURE() << "the folder holds the result of run " << now << ", neither the previous (" << before
                    << ") nor the new one";
  }
  const std::vector<std::string> a = k.args(1);
  std::printf("%s: %.3f s a run; %d kills (%d while running): %d left the previous result, %d a new one\n",
              a[0].c_str(), T, moments, killed, previous, fresh);
  EXPECT_GE(killed, moments / 2);  // most kills hit a running process
  EXPECT_GE(previous, 1);
  // The next run succeeds and leaves no staging folder behind.
  ASSERT_EQ(wait_exit(spawn(k.args(7))), 0);
  EXPECT_EQ(k.id_of(out), 7);
  EXPECT_EQ(incomplete(out), "");
  EXPECT_TRUE(staging_leftovers(out).empty());
}

TEST_F(TempDir, SimulateKilledAtAnyMomentLeavesACompleteResult) {
  const fs::path out = dir_ / "sim";
  kill_at_many_moments(
      seeded({"simulate", kConical.string(), "--set", "experiment.duration=30", "--quiet"}, out), out);
}

TEST_F(TempDir, TuneKilledAtAnyMomentLeavesACompleteResult) {
  const fs::path out = dir_ / "tune";
  kill_at_many_moments(seeded({"tune", kConical.string(), "--controller", "pid", "--budget", "8", "--threads",
                               "2", "--set", "experiment.duration=2", "--quiet"},
                              out),
                       out);
}

// verify: besides the folder, a killed campaign leaves its checkpoint beside it (resumable state,
// tests/test_verify.cpp: KilledCampaignResumesByteIdentical); a run with another seed discards it.
TEST_F(TempDir, VerifyKilledAtAnyMomentLeavesACompleteResult) {
  const fs::path out = dir_ / "verify";
  KillCase k = seeded({"verify", kConical.string(), "--runs", "12", "--batch", "2", "--threads", "2", "--ci",
                       "t", "--set", "experiment.duration=2", "--quiet"},
                      out);
  k.moments = 20;
  kill_at_many_moments(k, out);
  EXPECT_FALSE(fs::exists(dir_ / ".verify.resume")) << "a completed campaign removes its checkpoint";
}

// reproduce: the whole study is one output folder. A tiny study (one 2 s trajectory, the [quick]
// budgets); the runs differ by the name of their configuration file. 10 kills: a run of the tiny
// study is 3 s in Release and 4 s under the sanitizers, most of it the 28 gnuplot processes of its
// figures, so this test alone cost 13 % of the test command at 20 kills; 10 still land in every
// stage (tuning, campaigns, conditions, figures, the swap: about 0.1 T apart).
TEST_F(TempDir, ReproduceKilledAtAnyMomentLeavesACompleteResult) {
  const std::string study = short_study(dir_);
  const fs::path out = dir_ / "study";
  KillCase k;
  k.args = [&](int id) {
    const std::string cfg = "study_" + std::to_string(id) + ".toml";
    if (!fs::exists(dir_ / cfg)) write(cfg, study);
    return std::vector<std::string>{"reproduce", "--quick", "--config", (dir_ / cfg).string(), "--threads",
                                    "2",         "--quiet", "--out",    out.string()};
  };
  k.id_of = [](const fs::path& o) {
    const std::string cmd = json::parse(slurp(o / "manifest.json"))["command"];
    return std::stoi(cmd.substr(cmd.find("study_") + 6));
  };
  k.moments = 10;
  kill_at_many_moments(k, out);
}

TEST_F(TempDir, SigintAndSigtermStopSimulateWith130And143KeepingThePreviousResult) {
  const fs::path out = dir_ / "o";
  ASSERT_EQ(wait_exit(spawn({"simulate", kConical.string(), "--set", "experiment.duration=2", "--quiet",
                             "--out", out.string()})),
            0);
  const std::string before = slurp(out / "manifest.json");
  for (const auto& [sig, code] : {std::pair{SIGINT, 130}, std::pair{SIGTERM, 143}}) {
    const std::string err = (dir_ / "err.txt").string();
    const pid_t pid =
        spawn({"simulate", kConical.string(), "--set", "experiment.duration=100000", "--set",
               "trajectory.type=hover", "--timeseries", "none", "--quiet", "--out", out.string()},
              err);
    std::this_thread::sleep_for(std::chrono::milliseconds(700));
    ::kill(pid, sig);
    EXPECT_EQ(wait_exit(pid), code);
    EXPECT_TRUE(contains(slurp(err), "interrupted")) << slurp(err);
    EXPECT_EQ(slurp(out / "manifest.json"), before);
    EXPECT_EQ(incomplete(out), "");
  }
}

// identify stops between Ceres iterations (issue 19, item 6: it ran to the end and replaced the
// previous result). The log: a 200-s hover, 20,000 rows, which takes about 2 s to fit in Release
// (a 600-s one 5.9 s), so the signal after 0.7 s falls inside the run (reading, building or
// solving: the first iteration callback sees the flag either way).
TEST_F(TempDir, SigintAndSigtermStopIdentifyWith130And143KeepingThePreviousResult) {
  const fs::path log = dir_ / "log", short_log = dir_ / "short", out = dir_ / "id";
  ASSERT_EQ(wait_exit(spawn({"simulate", kConical.string(), "--set", "experiment.duration=200", "--set",
                             "trajectory.type=hover", "--quiet", "--out", log.string()})),
            0);
  ASSERT_EQ(wait_exit(spawn({"simulate", kConical.string(), "--set", "experiment.duration=2", "--quiet",
                             "--out", short_log.string()})),
            0);
  ASSERT_EQ(wait_exit(spawn({"identify", (short_log / "timeseries.csv").string(), "--experiment",
                             kConical.string(), "--quiet", "--out", out.string()})),
            0);
  const std::string before = slurp(out / "manifest.json");
  for (const auto& [sig, code] : {std::pair{SIGINT, 130}, std::pair{SIGTERM, 143}}) {
    const std::string err = (dir_ / "err.txt").string();
    const pid_t pid = spawn({"identify", (log / "timeseries.csv").string(), "--experiment", kConical.string(),
                             "--quiet", "--out", out.string()},
                            err);
    const auto t0 = std::chrono::steady_clock::now();
    std::this_thread::sleep_for(std::chrono::milliseconds(700));
    ::kill(pid, sig);
    EXPECT_EQ(wait_exit(pid), code) << slurp(err);
    const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    EXPECT_LT(s, 60.0) << "stopped only after " << s << " s";  // after one iteration, not the whole fit
    EXPECT_TRUE(contains(slurp(err), "interrupted")) << slurp(err);
    EXPECT_EQ(slurp(out / "manifest.json"), before);
    EXPECT_EQ(incomplete(out), "");
    EXPECT_TRUE(staging_leftovers(out).empty());
  }
}

TEST_F(TempDir, SigtermStopsTuneWith143AndCompleteFilesMarkedInterrupted) {
  const fs::path out = dir_ / "t";
  const pid_t pid =
      spawn({"tune", kConical.string(), "--controller", "pid", "--budget", "100000", "--threads", "2",
             "--set", "experiment.duration=2", "--quiet", "--out", out.string()});
  std::this_thread::sleep_for(std::chrono::milliseconds(1500));
  ::kill(pid, SIGTERM);
  EXPECT_EQ(wait_exit(pid), 143);
  ASSERT_EQ(incomplete(out), "");
  const json m = json::parse(slurp(out / "manifest.json"));
  EXPECT_EQ(m["status"], "interrupted");
  EXPECT_TRUE(m["tune"]["interrupted"].get<bool>());
  EXPECT_NE(slurp(out / "report.md").find("Interrupted"), std::string::npos);
}

}  // namespace
}  // namespace quadtune::hardening

// Output folders (issue 19, item 3: data loss): a folder is replaced only when it is a quadtune
// result nobody changed since, decided again at the swap; the cleanup of killed runs removes only
// their own staging folders, and verify only its own checkpoint. Before the fix each case below
// deleted the user's files (the hostile pass of issue 19).
#include <map>
#include <utility>

#include "tests/hardening/hardening.h"

namespace quadtune::hardening {
namespace {

using OutputFolders = TempDir;

// simulate of a 1-s flight into `out` (relative to the test folder).
CliResult simulate_into(const fs::path& dir, const std::string& out, const std::string& duration = "1") {
  return run_cli(
      {"simulate", kConical.string(), "--set", "experiment.duration=" + duration, "--quiet", "--out", out},
      dir);
}

TEST_F(OutputFolders, AResultWithAFileAddedEditedOrAForgedManifestIsNotReplaced) {
  ASSERT_EQ(simulate_into(dir_, "added").rc, 0);
  write("added/notes.txt", "my notes\n");
  ASSERT_EQ(simulate_into(dir_, "nested").rc, 0);
  fs::create_directories(dir_ / "nested" / "analysis");
  write("nested/analysis/plot.py", "print(1)\n");
  ASSERT_EQ(simulate_into(dir_, "edited").rc, 0);
  write("edited/metrics.csv", "mine\n");
  fs::create_directories(dir_ / "forged");
  write("forged/manifest.json", R"({"tool": {"name": "quadtune"}})");
  write("forged/thesis.tex", "\\documentclass{article}\n");
  const std::vector<std::pair<std::string, std::string>> cases = {
      {"added", "notes.txt"},
      {"nested", "analysis/plot.py"},
      {"edited", "metrics.csv"},
      {"forged", "without the list of its files"}};
  for (const auto& [out, named] : cases) {
    SCOPED_TRACE(out);
    std::map<std::string, std::string> before;
    for (const auto& e : fs::recursive_directory_iterator(dir_ / out))
      if (e.is_regular_file()) before[fs::relative(e.path(), dir_ / out).string()] = slurp(e.path());
    const CliResult r = simulate_into(dir_, out);
    EXPECT_EQ(r.rc, 2) << r.err;
    EXPECT_TRUE(contains(r.err, named)) << r.err;
    EXPECT_TRUE(contains(r.err, "refusing to replace")) << r.err;
    std::map<std::string, std::string> after;
    for (const auto& e : fs::recursive_directory_iterator(dir_ / out))
      if (e.is_regular_file()) after[fs::relative(e.path(), dir_ / out).string()] = slurp(e.path());
    EXPECT_EQ(after, before) << "the folder is left exactly as it was";
  }
  // An unchanged result is replaced, as always.
  ASSERT_EQ(simulate_into(dir_, "plain").rc, 0);
  EXPECT_EQ(simulate_into(dir_, "plain").rc, 0);
}

// A folder of the user's that appears at --out while the command runs is kept; the new result goes
// beside it under a printed name (before: swapped in and the user's folder deleted).
TEST_F(OutputFolders, AFolderThatAppearsDuringTheRunIsKeptAndTheResultGoesBesideIt) {
  const std::string err = (dir_ / "err.txt").string();
  const pid_t pid = ::fork();
  if (pid == 0) {
    const int fd = ::open(err.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    ::dup2(fd, 2);
    const std::string bin = QUADTUNE_BIN, exp = kConical.string(), o = (dir_ / "late").string();
    ::execl(bin.c_str(), bin.c_str(), "simulate", exp.c_str(), "--set", "experiment.duration=5000", "--set",
            "trajectory.type=hover", "--timeseries", "none", "--quiet", "--out", o.c_str(),
            static_cast<char*>(nullptr));
    ::_exit(127);
  }
  // The folder appears as soon as the run has made its staging folder (the flight, 500,000 steps,
  // takes about 0.35 s in Release and 3 s under the sanitizers, long after).
  auto staging_made = [&] {
    for (const auto& e : fs::directory_iterator(dir_))
      if (e.path().filename().string().rfind(".late.staging-", 0) == 0) return true;
    return false;
  };
  for (int i = 0; i < 2000 && !staging_made(); ++i) std::this_thread::sleep_for(std::chrono::milliseconds(5));
  fs::create_directories(dir_ / "late");
  write("late/mine.txt", "the user's\n");
  int st = 0;
  ::waitpid(pid, &st, 0);
  ASSERT_TRUE(WIFEXITED(st));
  const std::string msg = slurp(err);
  ASSERT_EQ(WEXITSTATUS(st), 2) << msg << " (the flight ended before the folder appeared?)";
  EXPECT_EQ(slurp(dir_ / "late" / "mine.txt"), "the user's\n");
  EXPECT_FALSE(fs::exists(dir_ / "late" / "metrics.csv"));
  std::vector<fs::path> kept;
  for (const auto& e : fs::directory_iterator(dir_))
    if (e.path().filename().string().rfind("late.new-", 0) == 0) kept.push_back(e.path());
  ASSERT_EQ(kept.size(), 1u) << msg;
  EXPECT_TRUE(contains(msg, kept[0].string())) << msg;
  EXPECT_TRUE(fs::exists(kept[0] / "metrics.csv"));
  EXPECT_TRUE(fs::exists(kept[0] / "manifest.json"));
}

// The cleanup of killed runs: only `.<name>.staging-` + 6 characters (before: every name with that
// prefix, so --out o removed the staging folder of a running --out o.staging-x, and folders of the
// user's named like one).
TEST_F(OutputFolders, CleanupRemovesOnlyItsOwnStagingFoldersAndVerifyOnlyItsCheckpoint) {
  fs::create_directories(dir_ / ".o.staging-x.staging-Ab12Cd");  // another output's staging folder
  fs::create_directories(dir_ / ".o.staging-mine");              // the user's
  write(".o.staging-mine/keep.txt", "keep\n");
  fs::create_directories(dir_ / ".o.staging-Zz9Yy8");  // a leftover of a killed run of --out o
  ASSERT_EQ(simulate_into(dir_, "o").rc, 0);
  EXPECT_TRUE(fs::exists(dir_ / ".o.staging-x.staging-Ab12Cd"));
  EXPECT_EQ(slurp(dir_ / ".o.staging-mine" / "keep.txt"), "keep\n");
  EXPECT_FALSE(fs::exists(dir_ / ".o.staging-Zz9Yy8"));
  // verify's checkpoint folder: a folder of the user's with its name is refused, not deleted.
  fs::create_directories(dir_ / ".v.resume");
  write(".v.resume/mine.txt", "mine\n");
  const CliResult r = run_cli(
      {"verify", kConical.string(), "--runs", "2", "--set", "experiment.duration=1", "--quiet", "--out", "v"},
      dir_);
  EXPECT_EQ(r.rc, 2) << r.err;
  EXPECT_TRUE(contains(r.err, ".v.resume")) << r.err;
  EXPECT_EQ(slurp(dir_ / ".v.resume" / "mine.txt"), "mine\n");
  EXPECT_FALSE(fs::exists(dir_ / "v"));
  // A checkpoint folder planted with records.bin a link to another file (issue 19, item 2): refused,
  // the file it points at untouched, fresh or --resume.
  write("victim.txt", "victim\n");
  fs::create_directories(dir_ / ".w.resume");
  write(".w.resume/fingerprint.json", "{}\n");
  fs::create_symlink(dir_ / "victim.txt", dir_ / ".w.resume" / "records.bin");
  for (const bool resume : {false, true}) {
    std::vector<std::string> a = {"verify",  kConical.string(), "--runs",
                                  "2",       "--set",           "experiment.duration=1",
                                  "--quiet", "--out",           "w"};
    if (resume) a.push_back("--resume");
    const CliResult w = run_cli(a, dir_);
    EXPECT_EQ(w.rc, 2) << w.err;
    EXPECT_TRUE(contains(w.err, ".w.resume")) << w.err;
    EXPECT_EQ(slurp(dir_ / "victim.txt"), "victim\n");
  }
}

// Issue 19, item 2, for the result itself: the files go through the staging folder's descriptor,
// so a staging folder renamed away and replaced by another folder under its name (what another
// user could do in a shared folder) still receives them, and the stand-in is neither swapped into
// place nor deleted. Before: every write went by name into the stand-in.
TEST_F(OutputFolders, WritesFollowTheStagingFolderMadeNotItsNameAndAStandInIsNeitherSwappedNorDeleted) {
  auto staging_of = [&](const std::string& out) {
    for (const auto& e : fs::directory_iterator(dir_))
      if (e.path().filename().string().rfind("." + out + ".staging-", 0) == 0) return e.path();
    return fs::path();
  };
  {
    OutputFolder f(dir_ / "o");
    f.write("a.txt", "a\n");
    const fs::path staging = staging_of("o");
    ASSERT_FALSE(staging.empty());
    fs::rename(staging, dir_ / "moved");
    fs::create_directories(staging);  // the stand-in
    f.write("b.txt", "b\n");
    { std::ofstream(f.path("c.txt")) << "c\n"; }  // a file written by path(), as the sinks do
    f.add("c.txt");
    EXPECT_EQ(slurp(dir_ / "moved" / "b.txt"), "b\n");
    EXPECT_EQ(slurp(dir_ / "moved" / "c.txt"), "c\n");
    EXPECT_TRUE(fs::is_empty(staging));
    EXPECT_NE(f.shown("c.txt"), f.path("c.txt"));
    EXPECT_EQ(f.shown("c.txt"), staging / "c.txt");
    try {
      f.commit(nlohmann::json{{"tool", {{"name", "quadtune"}}}});
      ADD_FAILURE() << "commit swapped a stand-in into place";
    } catch (const std::runtime_error& e) {
      EXPECT_TRUE(contains(e.what(), "no longer the staging folder")) << e.what();
    }
    EXPECT_FALSE(fs::exists(dir_ / "o"));
  }
  EXPECT_TRUE(fs::is_directory(staging_of("o"))) << "the stand-in is not removed";
}

// An I/O error names a file by the descriptor path it was written through; the message shows the
// staging folder instead (what the commands print: exit_code_of_current_exception).
TEST(OutputFolderMessages, DescriptorPathsAreShownAsTheStagingFolder) {
  EXPECT_EQ(readable_paths("/proc/self/fd/12/verify/runs.csv: write failed: No space left on device"),
            "<the staging folder of --out>/verify/runs.csv: write failed: No space left on device");
  EXPECT_EQ(readable_paths("a /proc/self/fd/3/x and /proc/self/fd/45/y"),
            "a <the staging folder of --out>/x and <the staging folder of --out>/y");
  EXPECT_EQ(readable_paths("plain/path.csv: cannot create"), "plain/path.csv: cannot create");
}

// A folder every user may write without the sticky bit is refused for --out and for the verify
// checkpoint (anyone there could rename and replace the staging folder or the checkpoint between
// two steps); with the sticky bit (as /tmp) it is used.
TEST_F(OutputFolders, AWorldWritableFolderWithoutTheStickyBitIsRefusedWithTheStickyBitUsed) {
  fs::create_directories(dir_ / "shared");
  ASSERT_EQ(::chmod((dir_ / "shared").c_str(), 0777), 0);
  const CliResult r = simulate_into(dir_, "shared/o");
  EXPECT_EQ(r.rc, 2) << r.err;
  EXPECT_TRUE(contains(r.err, "sticky bit")) << r.err;
  EXPECT_TRUE(fs::is_empty(dir_ / "shared"));
  const CliResult v = run_cli({"verify", kConical.string(), "--runs", "2", "--set", "experiment.duration=1",
                               "--quiet", "--out", "shared/v"},
                              dir_);
  EXPECT_EQ(v.rc, 2) << v.err;
  EXPECT_TRUE(contains(v.err, "sticky bit")) << v.err;
  EXPECT_TRUE(fs::is_empty(dir_ / "shared"));
  ASSERT_EQ(::chmod((dir_ / "shared").c_str(), 01777), 0);
  EXPECT_EQ(simulate_into(dir_, "shared/o").rc, 0);
  EXPECT_TRUE(fs::exists(dir_ / "shared" / "o" / "manifest.json"));
}

// A lock file that is not this user's regular file (a FIFO, a folder, another user's file) is
// refused with exit 2, not used.
TEST_F(OutputFolders, ALockThatIsNotThisUsersRegularFileIsRefused) {
  ASSERT_EQ(::mkfifo((dir_ / ".f.lock").c_str(), 0644), 0);
  const CliResult r = simulate_into(dir_, "f");
  EXPECT_EQ(r.rc, 2) << r.err;
  EXPECT_TRUE(contains(r.err, "not a lock file of this user")) << r.err;
  EXPECT_FALSE(fs::exists(dir_ / "f"));
  if (::geteuid() == 0) {  // another user's lock file: only root can make one here
    write(".g.lock", "");
    ASSERT_EQ(::chown((dir_ / ".g.lock").c_str(), 65534, 65534), 0);
    const CliResult g = simulate_into(dir_, "g");
    EXPECT_EQ(g.rc, 2) << g.err;
    EXPECT_TRUE(contains(g.err, "not a lock file of this user")) << g.err;
  }
}

}  // namespace
}  // namespace quadtune::hardening

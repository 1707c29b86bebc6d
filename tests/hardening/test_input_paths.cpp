// Input paths: every path quadtune reads (an experiment file, an `extends` target, a --params file,
// a waypoint CSV, a weights file) must be a regular file within its size limit, or the error says
// what the path is (a directory, a FIFO -- which never blocks --, a device, missing); links to
// regular files are followed.
#include "tests/hardening/hardening.h"

namespace quadtune::hardening {
namespace {

using InputPaths = TempDir;

TEST_F(InputPaths, AnExperimentPathThatIsNotARegularFileIsNamedForWhatItIs) {
  fs::create_directories(dir_ / "adir");
  const fs::path ff = fifo("a.fifo");
  struct Case {
    fs::path path;
    std::string what;
  };
  for (const auto& c : std::vector<Case>{{dir_ / "adir", "a directory"},
                                         {ff, "a FIFO"},
                                         {"/dev/null", "a character device"},
                                         {"/dev/zero", "a character device"},
                                         {dir_ / "absent.toml", "no such file"},
                                         {dir_ / "absent" / "x.toml", "no such file"}}) {
    const std::string msg = within(std::chrono::seconds(10),
                                   [&] { return config_error([&] { load_checked_experiment(c.path); }); });
    EXPECT_TRUE(contains(msg, c.path.string())) << msg;
    EXPECT_TRUE(contains(msg, "found " + c.what)) << msg;
    EXPECT_TRUE(contains(msg, "expected an experiment file (a regular file of at most 64 MiB)")) << msg;
  }
}

TEST_F(InputPaths, ALinkToARegularFileIsFollowedALinkToADirectoryIsNot) {
  fs::create_symlink(kConical, dir_ / "link.toml");
  EXPECT_EQ(load_checked_experiment(dir_ / "link.toml").scenario.steps(),
            load_checked_experiment(kConical).scenario.steps());
  fs::create_directories(dir_ / "adir");
  fs::create_directory_symlink(dir_ / "adir", dir_ / "dirlink.toml");
  EXPECT_TRUE(
      contains(config_error([&] { load_checked_experiment(dir_ / "dirlink.toml"); }), "found a directory"));
  fs::create_symlink(dir_ / "nowhere.toml", dir_ / "dangling.toml");
  EXPECT_TRUE(
      contains(config_error([&] { load_checked_experiment(dir_ / "dangling.toml"); }), "found no such file"));
}

TEST_F(InputPaths, ExtendsParamsWaypointsAndWeightsPathsAreCheckedTheSameWay) {
  fs::create_directories(dir_ / "adir");
  const fs::path ff = fifo("b.fifo");
  for (const std::string target : {"adir", "b.fifo", "absent.toml"}) {
    const fs::path child = write("child.toml", "# a comment\nextends = \"" + target + "\"\n");
    const std::string msg = within(std::chrono::seconds(10),
                                   [&] { return config_error([&] { load_checked_experiment(child); }); });
    // The message points at the extends line and names the value and what it is.
    EXPECT_TRUE(contains(msg, child.string() + ":2: extends: found \"" + target + "\"")) << msg;
    EXPECT_TRUE(has_message_form(msg)) << msg;
  }
  // --params
  std::string msg = within(std::chrono::seconds(10), [&] {
    return config_error([&] { load_checked_experiment(kConical, {}, {ff}); });
  });
  EXPECT_TRUE(contains(msg, ff.string() + ": found a FIFO")) << msg;
  msg = config_error([&] { load_checked_experiment(kConical, {}, {dir_ / "adir"}); });
  EXPECT_TRUE(contains(msg, "found a directory, expected an override file (--params)")) << msg;
  // trajectory.waypoints.file: the key, its line, the value and what the path is.
  for (const std::string target : {"adir", "b.fifo", "absent.csv"}) {
    const fs::path exp = write(
        "wp.toml", "[trajectory]\ntype = \"waypoints\"\n[trajectory.waypoints]\nfile = \"" + target + "\"\n");
    msg =
        within(std::chrono::seconds(10), [&] { return config_error([&] { load_checked_experiment(exp); }); });
    EXPECT_TRUE(contains(msg, exp.string() + ":4: trajectory.waypoints.file: found \"" + target + "\""))
        << msg;
    EXPECT_TRUE(contains(msg, "expected a waypoint CSV (a regular file of at most 256 MiB)")) << msg;
  }
  msg = within(std::chrono::seconds(10), [&] { return config_error([&] { read_waypoints_csv(ff); }); });
  EXPECT_TRUE(contains(msg, "found a FIFO")) << msg;
  // The weights file of --init-weights (simulate reads it with read_text_file).
  msg = config_error([&] { read_text_file(dir_ / "adir", "a weights file"); });
  EXPECT_TRUE(contains(msg, "found a directory, expected a weights file")) << msg;
}

TEST_F(InputPaths, FilesBeyondTheSizeLimitAreRefusedBeforeTheyAreRead) {
  // Sparse files: the size is checked with stat, nothing is read.
  const fs::path big = dir_ / "big.toml";
  { std::ofstream(big) << ""; }
  fs::resize_file(big, (std::uintmax_t{64} << 20) + 1);
  std::string msg = config_error([&] { load_checked_experiment(big); });
  EXPECT_TRUE(contains(
      msg, "found a file of 67108865 bytes, expected an experiment file (a regular file of at most 64 MiB)"))
      << msg;
  const fs::path csv = dir_ / "big.csv";
  { std::ofstream(csv) << ""; }
  fs::resize_file(csv, (std::uintmax_t{256} << 20) + 1);
  msg = config_error([&] { read_waypoints_csv(csv); });
  EXPECT_TRUE(contains(msg, "at most 256 MiB")) << msg;
}

TEST_F(InputPaths, TheCommandLineSaysWhatAPathIs) {
  fs::create_directories(dir_ / "adir");
  const fs::path ff = fifo("c.fifo");
  const std::string bin = QUADTUNE_BIN;
  auto run = [&](const std::string& args) {
    const std::string cmd = "timeout -s KILL 20 " + bin + " " + args + " 2>&1";
    std::string out;
    FILE* p = ::popen(cmd.c_str(), "r");
    char buf[4096];
    while (std::size_t n = std::fread(buf, 1, sizeof buf, p)) out.append(buf, n);
    const int st = ::pclose(p);
    return std::make_pair(WIFEXITED(st) ? WEXITSTATUS(st) : -1, out);
  };
  const std::string out = (dir_ / "o").string();
  for (const auto& [args, what] : std::vector<std::pair<std::string, std::string>>{
           {"validate " + (dir_ / "adir").string(), "found a directory"},
           {"validate " + ff.string(), "found a FIFO"},
           {"simulate " + ff.string() + " --out " + out, "found a FIFO"},
           {"simulate " + kConical.string() + " --params " + ff.string() + " --out " + out, "found a FIFO"},
           {"simulate " + kConical.string() + " --controller fel --init-weights " + ff.string() + " --out " +
                out,
            "found a FIFO"},
           {"simulate " + kConical.string() + " --controller fel --init-weights " + (dir_ / "adir").string() +
                " --out " + out,
            "--init-weights " + (dir_ / "adir").string() + ": found a directory"}}) {
    const auto [rc, text] = run(args);
    EXPECT_EQ(rc, 2) << args << "\n" << text;
    EXPECT_TRUE(contains(text, what)) << args << "\n" << text;
  }
  EXPECT_FALSE(fs::exists(out));
}

}  // namespace
}  // namespace quadtune::hardening

// Hostile input and faults (issue 10): every input path must be a regular file within its size
// limit; numbers are read strictly (decimal CLI flags, no empty CSV cells, no float for an integer
// key, no value whose derived quantities overflow); every message has the form
// "file:line: key: found X, expected Y"; config_sha256 hashes contents, not path spellings; the
// stated limits hold; numerical faults end a flight as `diverged` with a reason and a time; and a
// `simulate`, `tune`, `verify` or `reproduce` killed at any moment leaves the previous complete
// result or a new complete one, never a folder that looks complete but is not.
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

#include "experiments/workflows/settings.h"
#include "experiments/cli/common.h"
#include "experiments/io/config.h"
#include "experiments/io/output.h"
#include "experiments/io/output_folder.h"
#include "sim/simulator.h"

#include "tests/support.h"

#ifndef QUADTUNE_BIN
#error "QUADTUNE_BIN must be the path of the quadtune executable"
#endif
#ifndef QUADTUNE_SOURCE_DIR
#error "QUADTUNE_SOURCE_DIR must point at the source tree"
#endif

namespace quadtune {
namespace {

namespace fs = std::filesystem;
using namespace quadtune::test_support;
using nlohmann::json;
const fs::path kConical = fs::path(QUADTUNE_SOURCE_DIR) / "experiments" / "conical.toml";

bool contains(const std::string& s, const std::string& sub) { return s.find(sub) != std::string::npos; }

// The message of the ConfigError that f() throws ("" and a test failure if none).
template <class F>
std::string config_error(F&& f) {
  try {
    f();
  } catch (const ConfigError& e) {
    return e.what();
  } catch (const std::exception& e) {
    ADD_FAILURE() << "expected ConfigError, got another exception: " << e.what();
    return e.what();
  }
  ADD_FAILURE() << "expected ConfigError, nothing thrown";
  return "";
}

// "where: key: found X, expected Y" (where = file, file:line or "--set key=value").
bool has_message_form(const std::string& msg) {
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
std::string within(std::chrono::seconds limit, F f) {
  auto task = std::make_shared<std::packaged_task<std::string()>>(std::move(f));
  std::future<std::string> done = task->get_future();
  std::thread([task] { (*task)(); }).detach();
  if (done.wait_for(limit) != std::future_status::ready) {
    ADD_FAILURE() << "did not return within " << limit.count() << " s (a FIFO read as a file blocks)";
    return "";
  }
  return done.get();
}

// ---------------------------------------------------------------------------------------------
// 1. Input paths: a regular file within the size limit, or an error saying what the path is.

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
    const std::string msg = within(std::chrono::seconds(10), [&] { return config_error([&] { load_checked_experiment(c.path); }); });
    EXPECT_TRUE(contains(msg, c.path.string())) << msg;
    EXPECT_TRUE(contains(msg, "found " + c.what)) << msg;
    EXPECT_TRUE(contains(msg, "expected an experiment file (a regular file of at most 64 MiB)")) << msg;
  }
}

TEST_F(InputPaths, ALinkToARegularFileIsFollowedALinkToADirectoryIsNot) {
  fs::create_symlink(kConical, dir_ / "link.toml");
  EXPECT_EQ(load_checked_experiment(dir_ / "link.toml").scenario.steps(), load_checked_experiment(kConical).scenario.steps());
  fs::create_directories(dir_ / "adir");
  fs::create_directory_symlink(dir_ / "adir", dir_ / "dirlink.toml");
  EXPECT_TRUE(contains(config_error([&] { load_checked_experiment(dir_ / "dirlink.toml"); }), "found a directory"));
  fs::create_symlink(dir_ / "nowhere.toml", dir_ / "dangling.toml");
  EXPECT_TRUE(contains(config_error([&] { load_checked_experiment(dir_ / "dangling.toml"); }), "found no such file"));
}

TEST_F(InputPaths, ExtendsParamsWaypointsAndWeightsPathsAreCheckedTheSameWay) {
  fs::create_directories(dir_ / "adir");
  const fs::path ff = fifo("b.fifo");
  for (const std::string target : {"adir", "b.fifo", "absent.toml"}) {
    const fs::path child = write("child.toml", "# a comment\nextends = \"" + target + "\"\n");
    const std::string msg = within(std::chrono::seconds(10), [&] { return config_error([&] { load_checked_experiment(child); }); });
    // The message points at the extends line and names the value and what it is.
    EXPECT_TRUE(contains(msg, child.string() + ":2: extends: found \"" + target + "\"")) << msg;
    EXPECT_TRUE(has_message_form(msg)) << msg;
  }
  // --params
  std::string msg = within(std::chrono::seconds(10), [&] { return config_error([&] { load_checked_experiment(kConical, {}, {ff}); }); });
  EXPECT_TRUE(contains(msg, ff.string() + ": found a FIFO")) << msg;
  msg = config_error([&] { load_checked_experiment(kConical, {}, {dir_ / "adir"}); });
  EXPECT_TRUE(contains(msg, "found a directory, expected an override file (--params)")) << msg;
  // trajectory.waypoints.file: the key, its line, the value and what the path is.
  for (const std::string target : {"adir", "b.fifo", "absent.csv"}) {
    const fs::path exp = write("wp.toml", "[trajectory]\ntype = \"waypoints\"\n[trajectory.waypoints]\nfile = \"" + target + "\"\n");
    msg = within(std::chrono::seconds(10), [&] { return config_error([&] { load_checked_experiment(exp); }); });
    EXPECT_TRUE(contains(msg, exp.string() + ":4: trajectory.waypoints.file: found \"" + target + "\"")) << msg;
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
  EXPECT_TRUE(contains(msg, "found a file of 67108865 bytes, expected an experiment file (a regular file of at most 64 MiB)")) << msg;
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
           {"simulate " + kConical.string() + " --controller fel --init-weights " + ff.string() + " --out " + out, "found a FIFO"},
           {"simulate " + kConical.string() + " --controller fel --init-weights " + (dir_ / "adir").string() + " --out " + out,
            "--init-weights " + (dir_ / "adir").string() + ": found a directory"}}) {
    const auto [rc, text] = run(args);
    EXPECT_EQ(rc, 2) << args << "\n" << text;
    EXPECT_TRUE(contains(text, what)) << args << "\n" << text;
  }
  EXPECT_FALSE(fs::exists(out));
}

// ---------------------------------------------------------------------------------------------
// 2. Numbers.

TEST(Numbers, IntegerFlagsAreDecimalOnly) {
  using cli::check_decimal_integer;
  const std::int64_t max = std::numeric_limits<std::int64_t>::max();
  std::int64_t v = -1;
  for (const auto& [text, value] : std::vector<std::pair<std::string, std::int64_t>>{
           {"0", 0}, {"7", 7}, {"42", 42}, {"9223372036854775807", max}}) {
    EXPECT_EQ(check_decimal_integer(text, 0, max, &v), "") << text;
    EXPECT_EQ(v, value) << text;
  }
  for (const std::string bad : {"9223372036854775808", "99999999999999999999", "010", "00", "0x10", "0X10", "0b11", "+5", " 5", "5 ",
                                "", "-0", "-1", "1e3", "1.0", "5a", "\t5", "٣"}) {
    const std::string err = check_decimal_integer(bad, 0, max);
    EXPECT_TRUE(contains(err, "found") && contains(err, "expected a decimal integer in [0, 9223372036854775807]")) << bad << ": " << err;
  }
  EXPECT_TRUE(contains(check_decimal_integer("9223372036854775808", 0, max), "beyond the 64-bit integer range"));
  EXPECT_EQ(check_decimal_integer("-5", -10, 10, &v), "");
  EXPECT_EQ(v, -5);
  EXPECT_NE(check_decimal_integer("11", -10, 10), "");
  EXPECT_NE(check_decimal_integer("0", 1, 10), "");
}

using CliResult = CommandResult;
CliResult run_cli(const std::vector<std::string>& args, const fs::path& dir) { return run_in(dir, QUADTUNE_BIN, args); }

TEST_F(TempDir, EveryIntegerFlagOfEveryCommandRefusesWhatIsNotDecimal) {
  const std::string c = kConical.string(), out = (dir_ / "o").string();
  struct Case {
    std::vector<std::string> args;
    std::string flag;
  };
  const std::vector<Case> cases = {
      {{"simulate", c, "--seed", "9223372036854775808"}, "--seed"},
      {{"simulate", c, "--seed", "010"}, "--seed"},
      {{"simulate", c, "--seed", "0x10"}, "--seed"},
      {{"simulate", c, "--seed", "+5"}, "--seed"},
      {{"simulate", c, "--seed", " 5"}, "--seed"},
      {{"simulate", c, "--timeseries", "every", "010"}, "--timeseries"},
      {{"simulate", c, "--timeseries", "every", "0"}, "--timeseries"},
      {{"simulate", c, "--timeseries", "often"}, "--timeseries"},
      {{"tune", c, "--controller", "pid", "--seed", "0x10"}, "--seed"},
      {{"tune", c, "--controller", "pid", "--budget", "010"}, "--budget"},
      {{"tune", c, "--controller", "pid", "--budget", "1e3"}, "--budget"},
      {{"tune", c, "--controller", "pid", "--threads", "+2"}, "--threads"},
      {{"tune", c, "--controller", "pid", "--threads", "99999999999999999999"}, "--threads"},
      {{"verify", c, "--runs", "010"}, "--runs"},
      {{"verify", c, "--seed", "18446744073709551616"}, "--seed"},
      {{"verify", c, "--batch", "0x4"}, "--batch"},
      {{"verify", c, "--max-runs", "1e3"}, "--max-runs"},
      {{"verify", c, "--threads", "-1"}, "--threads"},
      {{"identify", "log.csv", "--experiment", c, "--segment-steps", "050"}, "--segment-steps"},
      {{"identify", "log.csv", "--experiment", c, "--threads", "+1"}, "--threads"},
      {{"reproduce", "--quick", "--threads", "0x2"}, "--threads"},
  };
  for (auto cs : cases) {
    cs.args.insert(cs.args.end(), {"--out", out, "--quiet"});
    const CliResult r = run_cli(cs.args, dir_);
    EXPECT_EQ(r.rc, 2) << cs.args[2] << " " << cs.args[3] << ": " << r.err;
    EXPECT_TRUE(contains(r.err, cs.flag)) << r.err;
    EXPECT_TRUE(contains(r.err, "expected")) << r.err;
    EXPECT_FALSE(contains(r.err, "not in range")) << r.err;
  }
  EXPECT_FALSE(fs::exists(out));
}

// A repeatable option takes one value per occurrence: it never swallows the positional argument
// after it (`--set k=v EXPERIMENT.toml` reads EXPERIMENT.toml as the experiment).
TEST_F(TempDir, RepeatableOptionsBeforeThePositionalDoNotSwallowIt) {
  const std::string c = kConical.string();
  const std::vector<std::vector<std::string>> cases = {
      {"simulate", "--set", "experiment.duration=1", c, "--quiet", "--out", (dir_ / "s").string()},
      {"validate", "--set", "experiment.duration=1", c},
      {"tune", "--set", "experiment.duration=1", "--space", "pid", c, "--controller", "pid", "--budget", "1", "--quiet", "--out", (dir_ / "t").string()},
      {"verify", "--set", "experiment.duration=1", "--controllers", "pid", c, "--runs", "2", "--ci", "t", "--quiet", "--out", (dir_ / "v").string()},
  };
  for (const auto& a : cases) {
    const CliResult r = run_cli(a, dir_);
    EXPECT_EQ(r.rc, 0) << a[0] << ": " << r.err;
  }
}

using NumberInput = TempDir;

TEST_F(NumberInput, AnEmptyOrNonDecimalCsvCellIsAnErrorNamingLineAndColumn) {
  struct Case {
    std::string row, found;
  };
  for (const auto& c : std::vector<Case>{{"1,,0,1,0", "found an empty cell"},
                                        {"1, ,0,1,0", "found an empty cell"},
                                        {"1,0x10,0,1,0", "found \"0x10\""},
                                        {"1,1.5x,0,1,0", "found \"1.5x\""},
                                        {"1,nan,0,1,0", "found \"nan\""},
                                        {"1,inf,0,1,0", "found \"inf\""},
                                        {"1,1e999,0,1,0", "found \"1e999\""},
                                        {"1,+-1,0,1,0", "found \"+-1\""},
                                        {"1,\"1\",0,1,0", "found \"\"1\"\""}}) {
    const fs::path p = write("w.csv", "t,x,y,z,psi\n0,0,0,1,0\n" + c.row + "\n");
    const std::string msg = config_error([&] { read_waypoints_csv(p); });
    EXPECT_TRUE(contains(msg, p.string() + ":3: x: " + c.found + ", expected a finite decimal number")) << msg;
    EXPECT_FALSE(contains(msg, "integer")) << msg;  // libfccp said "integer" of a float cell
  }
  // Accepted: a BOM, CRLF, spaces and tabs around cells, '+', exponents, trailing empty lines.
  const fs::path ok = write("ok.csv", "\xEF\xBB\xBFt, x ,y,z,psi\r\n0,\t0,0,1,0\r\n+1.5e0,-2,0,1e0,0.25\r\n\r\n\n");
  const auto w = read_waypoints_csv(ok);
  ASSERT_EQ(w.size(), 2u);
  EXPECT_EQ(w[1].t, 1.5);
  EXPECT_EQ(w[1].pos, Eigen::Vector3d(-2, 0, 1));
  // Header problems.
  EXPECT_TRUE(contains(config_error([&] { read_waypoints_csv(write("h.csv", "t,x,y,z,x,psi\n0,0,0,1,0,0\n")); }), ":1: x: found the column twice"));
  EXPECT_TRUE(contains(config_error([&] { read_waypoints_csv(write("e.csv", "")); }), ":1: found an empty file"));
  EXPECT_TRUE(contains(config_error([&] { read_waypoints_csv(write("m.csv", "t,x,y,z,psi\n0,0,0,1,0\n\n1,1,1,1,0\n")); }), ":3: found an empty line"));
}

TEST_F(NumberInput, AFloatForAnIntegerKeyIsRefusedNamingKeyAndValue) {
  for (const std::string v : {"1e300", "3.0", "-1e300", "nan", "inf"}) {
    const std::string msg = config_error([&] { load_checked_experiment(kConical, {"attitude.fel.hidden=" + v}); });
    EXPECT_TRUE(contains(msg, "attitude.fel.hidden: found float")) << msg;
    EXPECT_TRUE(contains(msg, "expected an integer in [1, 100000]")) << msg;
  }
  // A TOML integer beyond 64 bits and a leading zero: errors naming the key, not "a string".
  std::string msg = config_error([&] { load_checked_experiment(kConical, {"experiment.seed=9223372036854775808"}); });
  EXPECT_TRUE(contains(msg, "experiment.seed: found \"9223372036854775808\"")) << msg;
  EXPECT_TRUE(contains(msg, "expected an integer in [0, 9223372036854775807]")) << msg;
  msg = config_error([&] { load_checked_experiment(kConical, {"experiment.seed=010"}); });
  EXPECT_TRUE(contains(msg, "experiment.seed: found \"010\"")) << msg;
  // In a file, the same.
  const fs::path f = write("s.toml", "[experiment]\nseed = 9223372036854775808\n");
  msg = config_error([&] { load_checked_experiment(f); });
  EXPECT_TRUE(contains(msg, f.string() + ":2")) << msg;
  // The weights file: a float hidden (UB in a cast before) and other shapes.
  auto weights = [](const std::string& text) {
    return config_error([&] { fel_weights_from_json(json::parse(text), "w.json"); });
  };
  msg = weights(R"({"phi": {"hidden": 1e300, "w1": [], "b1": [], "w2": [], "b2": 0}})");
  EXPECT_TRUE(contains(msg, "w.json: phi.hidden: found float 1e+300, expected an integer in [1, 100000]")) << msg;
  msg = weights(R"({"phi": {"hidden": 18446744073709551615, "w1": [], "b1": [], "w2": [], "b2": 0}})");
  EXPECT_TRUE(contains(msg, "phi.hidden: found 18446744073709551615")) << msg;
  msg = weights(R"({"phi": {"hidden": 1, "w1": [1, 2], "b1": [0], "w2": [0], "b2": 0}})");
  EXPECT_TRUE(contains(msg, "phi.w1: found an array of 2, expected an array of 3 x hidden = 3 numbers")) << msg;
  msg = weights(R"({"phi": {"hidden": 1, "w1": [1, 2, "3"], "b1": [0], "w2": [0], "b2": 0}})");
  EXPECT_TRUE(contains(msg, "phi.w1[2]: found string \"3\", expected a finite number")) << msg;
  msg = weights(R"([1, 2])");
  EXPECT_TRUE(contains(msg, "w.json: found an array of 2, expected {")) << msg;
  msg = weights(R"({"phi": {"hidden": 1, "w1": [1, 2, 3], "b1": [0], "w2": [0], "b2": 0}})");
  EXPECT_TRUE(contains(msg, "theta: found no such key")) << msg;
}

// Values that are finite but overflow what is derived from them: exit 2 naming the key and value.
TEST_F(NumberInput, FiniteValuesWhoseDerivedQuantitiesOverflowAreErrorsNamingKeyAndValue) {
  struct Case {
    std::vector<std::string> set;
    std::string key, value;
  };
  const std::vector<Case> cases = {
      {{"trajectory.type=square", "trajectory.square.leg_time=1e308"}, "trajectory.square.leg_time", "1e+308"},
      {{"trajectory.type=square", "trajectory.square.leg_time=1e306", "trajectory.square.laps=100000"}, "trajectory.square.leg_time", "1e+306"},
      {{"trajectory.type=square", "trajectory.square.leg_time=1e-320"}, "trajectory.square.leg_time", "1e-320"},
      {{"trajectory.type=square", "trajectory.square.leg_time=1e-160", "trajectory.square.timing=quintic"}, "trajectory.square.leg_time", "1e-160"},
      {{"trajectory.type=square", "trajectory.square.x0=1e308", "trajectory.square.side=1e308"}, "trajectory.square.side", "1e+308"},
      {{"trajectory.conical.omega=1e200"}, "trajectory.conical.omega", "1e+200"},
      {{"trajectory.conical.radius_rate=1e307"}, "trajectory.conical.radius_rate", "1e+307"},
      {{"trajectory.type=spiral", "trajectory.spiral.omega=1e300"}, "trajectory.spiral.omega", "1e+300"},
      {{"trajectory.type=spiral", "trajectory.spiral.climb_rate=1e307"}, "trajectory.spiral.climb_rate", "1e+307"},
      {{"experiment.duration=1e308"}, "experiment.duration", "1e+308"},
      {{"experiment.control_period=1e-300"}, "experiment.control_period", "1e-300"},
      {{"disturbances.terms=[{channel=\"z\", shape=\"sine\", amplitude=1, omega1=1e308}]"}, "disturbances.terms[0].omega1", "1e+308"},
      {{"disturbances.terms=[{channel=\"z\", amplitude=1e308, unit=\"g\"}]"}, "disturbances.terms[0].amplitude", "1e+308 g"},
      {{"disturbances.terms=[{channel=\"phi\", amplitude=1e308, unit=\"rad/s^2\"}]", "plant.Ix=1e10"}, "disturbances.terms[0].amplitude", "1e+308"},
  };
  for (const auto& c : cases) {
    const std::string msg = config_error([&] { load_checked_experiment(kConical, c.set); });
    EXPECT_TRUE(contains(msg, c.key + ": found " + c.value)) << c.set.back() << "\n" << msg;
    EXPECT_TRUE(has_message_form(msg)) << msg;
  }
  // Waypoints whose difference overflows: the CSV's line.
  const fs::path csv = write("w.csv", "t,x,y,z,psi\n0,-1e308,0,1,0\n1,1e308,0,1,0\n");
  const fs::path exp = write("w.toml", "[trajectory]\ntype = \"waypoints\"\n[trajectory.waypoints]\nfile = \"w.csv\"\n");
  std::string msg = config_error([&] { load_checked_experiment(exp); });
  EXPECT_TRUE(contains(msg, csv.string() + ":3: x: found 1e+308 after -1e+308, expected a finite difference")) << msg;
  write("w.csv", "t,x,y,z,psi\n0,0,0,1,0\n1e-320,1,0,1,0\n");
  msg = config_error([&] { load_checked_experiment(exp); });
  EXPECT_TRUE(contains(msg, csv.string() + ":3: t: found t = 1e-320 after t = 0")) << msg;
  // Large but harmless values load and fly (a step that never comes, a weight change after the flight).
  for (const auto& set : std::vector<std::vector<std::string>>{
           {"trajectory.type=step", "trajectory.step.time=1e308"}, {"weight_change.time=1e308"}, {"weight_change.time=-1e308"}}) {
    Scenario s = load_checked_experiment(kConical, set).scenario;
    s.duration_s = 0.5;
    const RunResult r = simulate(s);
    EXPECT_EQ(r.status, RunStatus::kOk) << set.back() << ": " << r.reason;
  }
  // At the command line: exit 2 with the key, never "internal error".
  const CliResult r = run_cli({"simulate", kConical.string(), "--set", "trajectory.type=square", "--set", "trajectory.square.leg_time=1e308",
                               "--out", (dir_ / "o").string()},
                              dir_);
  EXPECT_EQ(r.rc, 2) << r.err;
  EXPECT_TRUE(contains(r.err, "trajectory.square.leg_time: found 1e+308")) << r.err;
  EXPECT_FALSE(contains(r.err, "internal error")) << r.err;
}

// ---------------------------------------------------------------------------------------------
// 3. Messages: one form everywhere.

// Every message of the loader -- single keys and the cross-key rules (thrust_max vs thrust_min,
// fuzzy kp_max vs kp_min) alike -- starts "file:line: key: found ..., expected ...".
TEST_F(TempDir, EveryLoaderMessageHasTheFormFileLineKeyFoundExpected) {
  const std::string base = "extends = \"" + kConical.string() + "\"\n";
  const std::vector<std::string> files = {
      "[plant]\nmass = -1\n",
      "[plant]\nmass = \"heavy\"\n",
      "[plant]\nmasss = 1\n",
      "[plant]\nmass = [1, 2]\n",
      "plant = 3\n",
      "[noise]\nenabled = 1\n",
      "[limits]\ntorque_max = [0.3, 0.3]\n",
      "[limits]\ntorque_max = [0.3, \"a\", 0.3]\n",
      "[limits]\nthrust_min = 9.0\n",
      "[attitude.fuzzy_pid.phi]\nkp_min = 9.0\n",
      "[experiment]\nname = \"../escape\"\n",
      "[experiment]\ncontroller = \"lqr\"\n",
      "[experiment]\nintegration_substeps = 1.5\n",
      "[initial_state]\nposition = [0, 0, 1]\n",
      "[[disturbances.terms]]\nchannel = \"w\"\n",
      "[[disturbances.terms]]\namplitude = 1\n",
      "[[disturbances.terms]]\nchannel = \"z\"\nbogus = 1\n",
      "[[disturbances.terms]]\nchannel = \"z\"\nomega1 = 2\n",
      "[[disturbances.terms]]\nchannel = \"z\"\nt_start = 5\nt_end = 1\n",
      "[[disturbances.terms]]\nchannel = \"z\"\nt_start = \"inf\"\n",
      "[tune]\nbudget = 0\n",
      "[tune]\nbudget = 1.5\n",
      "[tune]\nbudgett = 3\n",
      "[tune]\nmass_factors = []\n",
      "[tune]\naggregate = \"median\"\n",
      "[[tune.terms]]\nchannel = \"x\"\n",
      "[[tune.param]]\nlo = 1\n",
      "[verify]\nruns = 0\n",
      "[verify]\ncontrollers = [\"lqr\"]\n",
      "[verify]\nweight_change_time = [1, 2, 3]\n",
      "[verify]\nconfidence = 1.5\n",
      "tune = 5\n",
      "extends = 5\n",
  };
  for (const auto& body : files) {
    const fs::path f = write("bad.toml", body.rfind("extends", 0) == 0 ? body : base + body);
    const std::string msg = config_error([&] { load_checked_experiment(f); });
    EXPECT_TRUE(has_message_form(msg)) << body << "-> " << msg;
    EXPECT_EQ(msg.rfind(f.string() + ":", 0), 0u) << body << "-> " << msg;  // the file and its line first
  }
  // --set and --params
  for (const std::string set : {"plant.mass=-1", "plant.mass=heavy", "plant.masss=1", "experiment.seed=1e400", "plant"}) {
    const std::string msg = config_error([&] { load_checked_experiment(kConical, {set}); });
    EXPECT_TRUE(contains(msg, "--set " + set)) << msg;
    EXPECT_TRUE(contains(msg, ": found ") && contains(msg, ", expected ")) << msg;
  }
  const fs::path over = write("over.toml", "[tune]\nbudget = 3\n");
  const std::string msg = config_error([&] { load_checked_experiment(kConical, {}, {over}); });
  EXPECT_TRUE(has_message_form(msg)) << msg;
  // The prefix attitude. is kept, and the key the user wrote is the one blamed.
  const std::string fz = config_error([&] { load_checked_experiment(kConical, {"attitude.fuzzy_pid.theta.kd_min=9"}); });
  EXPECT_TRUE(contains(fz, "attitude.fuzzy_pid.theta.kd_min: found 9, expected < attitude.fuzzy_pid.theta.kd_max")) << fz;
}

TEST_F(TempDir, AFailedRenameOrCreateSaysWhy) {
  // The final name is a non-empty directory: rename(2) fails with EISDIR/ENOTEMPTY.
  fs::create_directories(dir_ / "target" / "x");
  try {
    AtomicFile f(dir_ / "target");
    f.write("data");
    f.commit();
    ADD_FAILURE() << "commit should fail";
  } catch (const std::runtime_error& e) {
    EXPECT_FALSE(contains(e.what(), "Success")) << e.what();
    EXPECT_TRUE(contains(e.what(), (dir_ / "target").string())) << e.what();
  }
  // Nothing left behind.
  for (const auto& e : fs::directory_iterator(dir_)) EXPECT_EQ(e.path().filename(), "target") << e.path();
  // A folder that cannot take a temporary file: the reason, not "Success".
  fs::create_directories(dir_ / "ro");
  fs::permissions(dir_ / "ro", fs::perms::owner_read | fs::perms::owner_exec);
  if (::geteuid() != 0) {  // root writes anyway
    try {
      AtomicFile f(dir_ / "ro" / "x.csv");
      ADD_FAILURE() << "creating a temporary in a read-only folder should fail";
    } catch (const std::runtime_error& e) {
      EXPECT_TRUE(contains(e.what(), "Permission denied")) << e.what();
    }
  }
  fs::permissions(dir_ / "ro", fs::perms::owner_all);
}

TEST_F(TempDir, TemporaryFilesAreCreatedExclusivelyAndNeverFollowALink) {
  // The old temporary name was predictable (".<name>.tmp.<pid>") and opened following links: a
  // planted link redirected the output onto any file. Plant links under every name of that kind.
  const fs::path victim = write("victim.txt", "precious");
  for (const std::string& n : std::vector<std::string>{".out.csv.tmp." + std::to_string(::getpid()), ".out.csv.tmp", ".out.csv.tmp-XXXXXX"})
    fs::create_symlink(victim, dir_ / n);
  {
    AtomicFile f(dir_ / "out.csv");
    f.write("new contents\n");
    f.commit();
  }
  EXPECT_EQ(slurp(victim), "precious");
  EXPECT_EQ(slurp(dir_ / "out.csv"), "new contents\n");
  EXPECT_FALSE(fs::is_symlink(dir_ / "out.csv"));
  // Destroyed without commit: the temporary is removed, the final name never appears.
  { AtomicFile g(dir_ / "never.csv"); g.write("x"); }
  EXPECT_FALSE(fs::exists(dir_ / "never.csv"));
  int temporaries = 0;
  for (const auto& e : fs::directory_iterator(dir_))
    if (e.path().filename().string().rfind(".never.csv.tmp", 0) == 0) ++temporaries;
  EXPECT_EQ(temporaries, 0);
}

// ---------------------------------------------------------------------------------------------
// 4. Hashes: contents, not spellings.

TEST_F(TempDir, ConfigHashDoesNotDependOnHowTheWaypointPathIsSpelled) {
  write("w.csv", "t,x,y,z,psi\n0,0,0,2,0\n5,1,0,2,0\n10,1,1,2,0\n");
  fs::create_directories(dir_ / "sub");
  const fs::path exp = write("sub/e.toml", "extends = \"" + kConical.string() +
                                               "\"\n[experiment]\nname = \"wp\"\n[trajectory]\ntype = \"waypoints\"\n[trajectory.waypoints]\n"
                                               "file = \"../w.csv\"\n");
  std::set<std::string> hashes;
  for (const std::string& spelling :
       std::vector<std::string>{"../w.csv", "./../w.csv", "../sub/../w.csv", (dir_ / "w.csv").string(), (dir_ / "." / "w.csv").string()}) {
    const Experiment ex = load_checked_experiment(exp, {"trajectory.waypoints.file=\"" + spelling + "\""});
    EXPECT_EQ(ex.resolved["trajectory"]["waypoints"]["file"], spelling);  // recorded as written
    hashes.insert(ex.config_sha256);
  }
  hashes.insert(load_checked_experiment(exp).config_sha256);
  EXPECT_EQ(hashes.size(), 1u);
  // The same file reached from another directory (a copy elsewhere): the same hash again.
  write("other/w.csv", slurp(dir_ / "w.csv"));
  const fs::path exp2 = write("other/e.toml", slurp(exp));
  EXPECT_EQ(load_checked_experiment(exp2, {"trajectory.waypoints.file=\"w.csv\""}).config_sha256, *hashes.begin());
  // Other contents: another hash.
  write("w.csv", "t,x,y,z,psi\n0,0,0,2,0\n5,1,0,2,0\n10,1,2,2,0\n");
  EXPECT_NE(load_checked_experiment(exp).config_sha256, *hashes.begin());
}

// ---------------------------------------------------------------------------------------------
// 6. Limits.

TEST_F(TempDir, ATenMegabyteExperimentFileLoads) {
  std::string text = "extends = \"" + kConical.string() + "\"\n[experiment]\ndescription = \"";
  text += std::string(2 << 20, 'd');  // a 2 MiB string
  text += "\"\n";
  const std::string comment = "# " + std::string(96, 'c') + "\n";
  while (text.size() < 10'000'000) text += comment;
  text += "[plant]\nmass = 0.5\n";
  const fs::path f = write("big.toml", text);
  const auto t0 = std::chrono::steady_clock::now();
  const Experiment ex = load_checked_experiment(f);
  const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  EXPECT_EQ(ex.scenario.plant.mass, 0.5);
  EXPECT_EQ(ex.description.size(), std::size_t{2} << 20);
  EXPECT_LT(s, 20.0);
  std::printf("10 MB experiment file: %.3f s\n", s);
}

TEST_F(TempDir, AnExtendsChainAsDeepAsAllowedWorksOneDeeperIsRefusedNamingTheChain) {
  // f0 extends f1 extends ... f8: the file and 8 it extends -- the limit.
  write("f8.toml", "extends = \"" + kConical.string() + "\"\n[plant]\nmass = 0.5\n");
  for (int i = 7; i >= 0; --i) write("f" + std::to_string(i) + ".toml", "extends = \"f" + std::to_string(i + 1) + ".toml\"\n");
  // f8 itself extends conical.toml: f0 .. f8 + conical = 10 files, one too many. Without it: ok.
  std::string msg = config_error([&] { load_checked_experiment(dir_ / "f0.toml"); });
  EXPECT_TRUE(contains(msg, "found a chain of 10 files")) << msg;
  for (int i = 0; i <= 8; ++i) EXPECT_TRUE(contains(msg, "f" + std::to_string(i) + ".toml")) << msg;
  EXPECT_TRUE(contains(msg, "conical.toml")) << msg;
  EXPECT_TRUE(contains(msg, "at most 8 files it extends")) << msg;
  EXPECT_TRUE(contains(msg, (dir_ / "f8.toml").string() + ":1: extends")) << msg;  // the line that goes too deep
  write("f8.toml", "[plant]\nmass = 0.5\n");
  EXPECT_EQ(load_checked_experiment(dir_ / "f0.toml").scenario.plant.mass, 0.5);  // 9 files: ok
  EXPECT_EQ(load_checked_experiment(dir_ / "f1.toml").name, "f1");
  // A cycle is named as one.
  write("a.toml", "extends = \"b.toml\"\n");
  write("b.toml", "extends = \"./a.toml\"\n");
  msg = config_error([&] { load_checked_experiment(dir_ / "a.toml"); });
  EXPECT_TRUE(contains(msg, "a cycle")) << msg;
  EXPECT_TRUE(contains(msg, "a.toml -> ")) << msg;
  write("self.toml", "extends = \"self.toml\"\n");
  EXPECT_TRUE(contains(config_error([&] { load_checked_experiment(dir_ / "self.toml"); }), "a cycle"));
}

TEST_F(TempDir, AMillionRowWaypointCsvLoadsInReasonableTime) {
  std::string text = "t,x,y,z,psi\n";
  text.reserve(40'000'000);
  char line[96];
  for (long i = 0; i < 1'000'000; ++i) {
    std::snprintf(line, sizeof line, "%ld.5,%.6f,%.6f,2.0,%.4f\n", i, std::sin(i * 1e-3), std::cos(i * 1e-3), 1e-4 * static_cast<double>(i % 1000));
    text += line;
  }
  const fs::path p = write("big.csv", text);
  const auto t0 = std::chrono::steady_clock::now();
  const auto w = read_waypoints_csv(p);
  const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  EXPECT_EQ(w.size(), 1'000'000u);
  EXPECT_EQ(w.back().t, 999999.5);
  EXPECT_LT(s, 30.0);
  std::printf("10^6-row waypoint CSV (%.1f MB): %.3f s\n", static_cast<double>(text.size()) / 1e6, s);
  // Through an experiment (the legs are checked, the reference is sampled): still reasonable.
  write("big.toml", "extends = \"" + kConical.string() +
                        "\"\n[experiment]\nduration = 100.0\n[trajectory]\ntype = \"waypoints\"\n[trajectory.waypoints]\nfile = \"big.csv\"\n");
  const auto t1 = std::chrono::steady_clock::now();
  const Experiment ex = load_checked_experiment(dir_ / "big.toml");
  EXPECT_EQ(ex.resolved["trajectory"]["waypoints"]["count"], 1000000);
  std::printf("  as an experiment's trajectory: %.3f s\n", std::chrono::duration<double>(std::chrono::steady_clock::now() - t1).count());
}

TEST(Limits, AHundredMillionStepFlightIsAcceptedOneStepMoreIsNot) {
  const Experiment ex = load_checked_experiment(kConical, {"experiment.duration=1e6"});
  EXPECT_EQ(ex.scenario.steps(), 100'000'000L);
  std::string err;
  EXPECT_TRUE(ex.scenario.IsValid(&err)) << err;
  const std::string msg = config_error([&] { load_checked_experiment(kConical, {"experiment.duration=1000000.01"}); });
  EXPECT_TRUE(contains(msg, "experiment.duration: found 1000000.01 s")) << msg;
}

TEST_F(TempDir, TimeseriesEveryNWritesTheRowsKModNAndNoneWritesNoFile) {
  Scenario s = load_checked_experiment(kConical, {"experiment.duration=1"}).scenario;
  {
    TimeseriesCsvSink sink(dir_ / "ts.csv", 7);
    const RunResult r = simulate(s, &sink);
    ASSERT_EQ(r.status, RunStatus::kOk);
    sink.commit();
    EXPECT_EQ(sink.rows_written(), 15);  // k = 0, 7, ..., 98 of 100
  }
  {
    TimeseriesCsvSink all(dir_ / "all.csv");
    simulate(s, &all);
    all.commit();
  }
  // Exactly the rows k % 7 == 0 of the full file, byte for byte.
  std::istringstream a(slurp(dir_ / "all.csv")), b(slurp(dir_ / "ts.csv"));
  std::string la, lb, header;
  std::getline(a, header);
  std::getline(b, lb);
  EXPECT_EQ(lb, header);
  for (long k = 0; std::getline(a, la); ++k) {
    if (k % 7 != 0) continue;
    ASSERT_TRUE(std::getline(b, lb)) << k;
    EXPECT_EQ(la, lb) << k;
  }
  EXPECT_FALSE(std::getline(b, lb));
  // The command line: none writes no timeseries.csv and says so in the manifest.
  const fs::path out = dir_ / "none";
  const CliResult r = run_cli({"simulate", kConical.string(), "--timeseries", "none", "--set", "experiment.duration=1", "--out", out.string(), "--quiet"}, dir_);
  ASSERT_EQ(r.rc, 0) << r.err;
  EXPECT_FALSE(fs::exists(out / "timeseries.csv"));
  const json m = json::parse(slurp(out / "manifest.json"));
  EXPECT_EQ(m["timeseries"], "none");
  EXPECT_EQ(m["outputs"], json::array({"metrics.csv", "manifest.json"}));
  // every N at the command line, and the file placed after the option.
  const fs::path out2 = dir_ / "every";
  ASSERT_EQ(run_cli({"simulate", "--timeseries", "every", "10", kConical.string(), "--set", "experiment.duration=1", "--out", out2.string(), "--quiet"}, dir_).rc, 0);
  const json m2 = json::parse(slurp(out2 / "manifest.json"));
  EXPECT_EQ(m2["timeseries"]["every"], 10);
  EXPECT_EQ(m2["timeseries"]["rows"], 10);
  // The metrics do not depend on what is written.
  EXPECT_EQ(slurp(out / "metrics.csv"), slurp(out2 / "metrics.csv"));
  ASSERT_EQ(run_cli({"simulate", "--timeseries", "none", kConical.string(), "--set", "experiment.duration=1", "--out", out.string(), "--quiet"}, dir_).rc, 0);
}

// ---------------------------------------------------------------------------------------------
// 8. Numerical faults are data: a diverged run with a reason and a time, never an exception.

Scenario quiet_conical(double duration) {
  Scenario s = load_checked_experiment(kConical, {"experiment.duration=" + std::to_string(duration)}).scenario;
  s.noise.enabled = false;
  s.disturbances_enabled = false;
  return s;
}

void expect_diverged(const RunResult& r, const std::string& reason, double t_max) {
  std::printf("  diverged: %s\n", r.reason.c_str());
  EXPECT_EQ(r.status, RunStatus::kDiverged) << r.reason;
  EXPECT_TRUE(contains(r.reason, reason)) << r.reason;
  EXPECT_TRUE(contains(r.reason, " at t=")) << r.reason;
  EXPECT_TRUE(std::isfinite(r.t_end) && r.t_end >= 0.0 && r.t_end <= t_max) << r.t_end;
  for (int c = 0; c < kNumChannels; ++c)
    for (int m = 0; m < 7; ++m) EXPECT_TRUE(std::isnan(r.metrics.channel[c][m]));
}

TEST(NumericalFaults, SingularAttitudeAtTheStart) {
  for (double theta : {1.5707963267948966, -1.5707963267948966, 1.5707963267948966 + 5e-7, 3 * 1.5707963267948966}) {
    Scenario s = quiet_conical(1.0);
    s.initial_state[kTheta] = theta;
    s.initial_state[kR] = 1.0;  // eq. (3): dphi/dt = ... + cos(phi) tan(theta) r
    const RunResult r = simulate(s);
    expect_diverged(r, "singular attitude", 0.0);
    EXPECT_EQ(r.rows, 0);
    EXPECT_EQ(r.t_end, 0.0);
  }
}

TEST(NumericalFaults, SingularAttitudeInFlightWithATiltBoundAtTheSingularity) {
  // A tilt bound just below pi/2 lets the flight reach the singularity of eq. (3): a huge roll
  // torque and pitch rate drive theta through pi/2 within one control period.
  Scenario s = quiet_conical(2.0);
  s.divergence.max_tilt_rad = 1.5707963267948963;
  s.initial_state[kQ] = 40.0;
  s.initial_state[kR] = 5.0;
  s.limits.torque_max_Nm = {1e-12, 1e-12, 1e-12};
  const RunResult r = simulate(s);
  std::printf("  in flight: %s\n", r.reason.c_str());
  EXPECT_EQ(r.status, RunStatus::kDiverged);
  EXPECT_FALSE(r.reason.empty());
  EXPECT_TRUE(contains(r.reason, " at t=")) << r.reason;
}

TEST(NumericalFaults, ThrustNearZeroInEq22) {
  // The reference falls freely (az = -g): eq. (22) asks for T ~ 0 and eq. (23)-(24) divide by it.
  struct FreeFall final : Trajectory {
    ReferencePoint at(double t) const override {
      ReferencePoint r;
      r.pos = {0.0, 0.0, 100.0 - 0.5 * 9.81 * t * t};
      r.vel = {0.0, 0.0, -9.81 * t};
      r.acc = {0.0, 0.0, -9.81};
      return r;
    }
  };
  Scenario s = quiet_conical(3.0);
  s.trajectory = std::make_shared<FreeFall>();
  s.initial_state.setZero();
  s.initial_state[kZ] = 100.0;
  const RunResult r = simulate(s);
  EXPECT_TRUE(r.status == RunStatus::kOk || !r.reason.empty());
  EXPECT_TRUE(r.final_state.allFinite());
  // Directly: T = 0 and T < 0 give finite, bounded tilt references.
  PositionGains k;
  ReferencePoint ref;
  ref.acc = {1.0, -2.0, -9.81};
  for (double ez : {0.0, -1.0, -1e6}) {
    const PositionCommand c = backstepping(0.429, 9.81, k, ref, {0.0, 0.0, -ez}, Eigen::Vector3d::Zero(), 0.0, 0.0);
    EXPECT_TRUE(std::isfinite(c.Ux) && std::isfinite(c.Uy)) << ez;
    EXPECT_LE(std::abs(c.phi_ref), 1.5707963267948966) << ez;
    EXPECT_LE(std::abs(c.theta_ref), 1.5707963267948966) << ez;
  }
}

TEST(NumericalFaults, ArcsineArgumentsOutsideTheUnitInterval) {
  // A lateral demand far beyond what tilting can give: |U| >> 1 in eq. (27)-(28) is clamped.
  PositionGains k;
  ReferencePoint ref;
  ref.pos = {1e6, -1e6, 2.0};
  ref.psi = 0.7;
  const PositionCommand c = backstepping(0.429, 9.81, k, ref, {0.0, 0.0, 2.0}, Eigen::Vector3d::Zero(), 0.0, 0.0);
  EXPECT_GT(std::abs(c.Ux), 1.0);
  EXPECT_TRUE(std::isfinite(c.phi_ref) && std::isfinite(c.theta_ref));
  EXPECT_LE(std::abs(c.phi_ref), 1.5707963267948966);
  // In flight, far from the reference with stiff gains: the tilt demand is clamped and limited; the
  // flight ends ok or diverged with a reason, its state finite.
  Scenario s = quiet_conical(2.0);
  s.initial_at_reference = false;
  s.initial_state[kX] = 9.0;
  s.position_gains.k1 = s.position_gains.k2 = 1e3;
  const RunResult far = simulate(s);
  EXPECT_TRUE(far.status == RunStatus::kOk || contains(far.reason, " at t=")) << far.reason;
  EXPECT_TRUE(far.final_state.allFinite());
  // Gains so large that eq. (23) overflows: inf - inf in eq. (27) is NaN, a fault with its equation.
  Scenario o = quiet_conical(2.0);
  o.noise.enabled = true;
  for (double* g : {&o.position_gains.k1, &o.position_gains.k2, &o.position_gains.k3, &o.position_gains.k4}) *g = 1e200;
  const RunResult r = simulate(o);
  expect_diverged(r, "eq. (27)-(28)", 2.0);
  EXPECT_TRUE(contains(r.reason, "non-finite attitude reference")) << r.reason;
}

TEST(NumericalFaults, NonFiniteCommandFromAnExtremeCandidate) {
  // A tuner's extreme candidate: kp = kd = 1e300 (PID) overflows the torque command; saturation
  // would hide an infinite command, so the run ends as diverged instead.
  for (const std::string controller : {"pid", "fel", "fuzzy_pid"}) {
    std::vector<std::string> set = {"experiment.duration=2", "experiment.controller=" + controller};
    for (const char* ax : {"phi", "theta", "psi"}) {
      for (const char* g : {"kp", "kd", "ki"}) set.push_back(std::string("attitude.pid.") + ax + "." + g + "=1e300");
      for (const char* g : {"kp_min", "kd_min"}) set.push_back(std::string("attitude.fuzzy_pid.") + ax + "." + g + "=1e300");
      for (const char* g : {"kp_max", "kd_max"}) set.push_back(std::string("attitude.fuzzy_pid.") + ax + "." + g + "=1.7e308");
    }
    Scenario s = load_checked_experiment(kConical, set).scenario;
    const RunResult r = simulate(s);
    std::printf("  %s with gains 1e300: %s\n", controller.c_str(), r.reason.c_str());
    EXPECT_EQ(r.status, RunStatus::kDiverged) << controller;
    EXPECT_FALSE(r.reason.empty()) << controller;
    EXPECT_TRUE(contains(r.reason, " at t=")) << controller << ": " << r.reason;
  }
  // FEL with an unbounded learning signal and a huge learning rate: the network's output overflows.
  Scenario f = load_checked_experiment(kConical, {"experiment.duration=5", "experiment.controller=fel", "attitude.fel.output_scale=1e300",
                                          "attitude.fel.learning_rate=[1, 1, 1]"})
                   .scenario;
  const RunResult rf = simulate(f);
  std::printf("  fel with output_scale 1e300: %s\n", rf.reason.c_str());
  EXPECT_EQ(rf.status, RunStatus::kDiverged);
  EXPECT_FALSE(rf.reason.empty());
  // The command itself: an infinite torque is a fault, not a saturated torque.
  Scenario p = quiet_conical(1.0);
  p.initial_state[kPhi] = 1.1;  // |e| > 1: kp e overflows
  p.controller.pid[0].kp = 1.7976931348623157e308;
  const RunResult rp = simulate(p);
  expect_diverged(rp, "non-finite command tau_phi = -inf", 1.0);
  EXPECT_EQ(rp.t_end, 0.0);
  EXPECT_EQ(rp.rows, 1);  // the row of the fault is logged: the command is visible
}

// A reference that turns non-finite in flight is a diverged run naming the time; a non-finite start
// state is an invalid scenario (an exception before any step).
TEST(NumericalFaults, NonFiniteReferenceAndStartState) {
  struct Breaks final : Trajectory {
    ReferencePoint at(double t) const override {
      ReferencePoint r;
      r.pos = {0.0, 0.0, t < 0.5 ? 2.0 : std::numeric_limits<double>::quiet_NaN()};
      return r;
    }
  };
  Scenario s = quiet_conical(1.0);
  s.trajectory = std::make_shared<Breaks>();
  s.initial_state.setZero();
  s.initial_state[kZ] = 2.0;
  const RunResult r = simulate(s);
  expect_diverged(r, "non-finite reference at t=0.5", 1.0);
  EXPECT_EQ(r.rows, 50);
  // A non-finite start is an invalid scenario (the loader never builds one): simulate() says so.
  Scenario n = quiet_conical(1.0);
  n.initial_state[kVy] = std::numeric_limits<double>::infinity();
  EXPECT_THROW(simulate(n), std::invalid_argument);
}

TEST(NumericalFaults, ATunersBatchSeesDivergedRunsNotExceptions) {
  std::vector<Scenario> batch;
  for (double kp : {0.0, 1e300, 1.7976931348623157e308}) {
    Scenario s = quiet_conical(1.0);
    s.noise.enabled = true;
    if (kp > 0.0)
      for (auto& g : s.controller.pid) g.kp = kp;  // 0: the shipped gains
    batch.push_back(s);
  }
  Scenario singular = quiet_conical(1.0);
  singular.initial_state[kTheta] = 1.5707963267948966;
  batch.push_back(singular);
  const auto results = simulate_batch(batch, 2);
  ASSERT_EQ(results.size(), 4u);
  EXPECT_EQ(results[0].status, RunStatus::kOk) << results[0].reason;
  for (std::size_t i = 1; i < results.size(); ++i)
    if (results[i].status == RunStatus::kDiverged) {
      EXPECT_FALSE(results[i].reason.empty()) << i;
    }
  EXPECT_EQ(results[3].status, RunStatus::kDiverged);
}

// ---------------------------------------------------------------------------------------------
// 7. Kill-safety: SIGKILL at 20+ moments of a run; SIGINT and SIGTERM stop cleanly.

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
    if (file_sha256(dir / name) != sum.get<std::string>()) return name + ": SHA-256 does not match the manifest";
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

pid_t spawn(const std::vector<std::string>& args) {
  const pid_t pid = ::fork();
  if (pid == 0) {
    std::vector<char*> argv;
    static const std::string bin = QUADTUNE_BIN;
    argv.push_back(const_cast<char*>(bin.c_str()));
    for (const auto& a : args) argv.push_back(const_cast<char*>(a.c_str()));
    argv.push_back(nullptr);
    const int null = ::open("/dev/null", O_WRONLY);
    ::dup2(null, 1);
    ::dup2(null, 2);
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
void kill_at_many_moments(const KillCase& k, const fs::path& out) {
  // T: the shorter of two complete runs (the first one also warms the caches), so that under a
  // loaded machine the kills still fall inside the runs.
  double T = 1e300;
  for (int rep = 0; rep < 2; ++rep) {
    const auto t0 = std::chrono::steady_clock::now();
    ASSERT_EQ(wait_exit(spawn(k.args(1))), 0);
    T = std::min(T, std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
  }
  ASSERT_EQ(incomplete(out), "");
  int previous = 0, fresh = 0, killed = 0;
  for (int i = 0; i < k.moments; ++i) {
    const int before = k.id_of(out);
    const pid_t pid = spawn(k.args(100 + i));
    const double at = T * 1.2 * i / k.moments;
    std::this_thread::sleep_for(std::chrono::duration<double>(at));
    ::kill(pid, SIGKILL);
    const int rc = wait_exit(pid);
    killed += rc == 128 + SIGKILL;
    const std::string what = incomplete(out);
    ASSERT_EQ(what, "") << "killed after " << at << " s of " << T << " s";
    const int now = k.id_of(out);
    if (now == before) ++previous;
    else if (now == 100 + i) ++fresh;
    else ADD_FAILURE() << "the folder holds the result of run " << now << ", neither the previous (" << before << ") nor the new one";
  }
  const std::vector<std::string> a = k.args(1);
  std::printf("%s: %.3f s a run; %d kills (%d while running): %d left the previous result, %d a new one\n", a[0].c_str(), T,
              k.moments, killed, previous, fresh);
  EXPECT_GE(killed, k.moments / 2);  // most kills hit a running process
  EXPECT_GE(previous, 1);
  // The next run succeeds and leaves no staging folder behind.
  ASSERT_EQ(wait_exit(spawn(k.args(7))), 0);
  EXPECT_EQ(k.id_of(out), 7);
  EXPECT_EQ(incomplete(out), "");
  EXPECT_TRUE(staging_leftovers(out).empty());
}

TEST_F(TempDir, SimulateKilledAtAnyMomentLeavesACompleteResult) {
  const fs::path out = dir_ / "sim";
  kill_at_many_moments(seeded({"simulate", kConical.string(), "--set", "experiment.duration=30", "--quiet"}, out), out);
}

TEST_F(TempDir, TuneKilledAtAnyMomentLeavesACompleteResult) {
  const fs::path out = dir_ / "tune";
  kill_at_many_moments(seeded({"tune", kConical.string(), "--controller", "pid", "--budget", "8", "--threads", "2", "--set",
                               "experiment.duration=2", "--quiet"},
                              out),
                       out);
}

// verify: besides the folder, a killed campaign leaves its checkpoint beside it (resumable state,
// tests/test_verify.cpp: KilledCampaignResumesByteIdentical); a run with another seed discards it.
TEST_F(TempDir, VerifyKilledAtAnyMomentLeavesACompleteResult) {
  const fs::path out = dir_ / "verify";
  KillCase k = seeded({"verify", kConical.string(), "--runs", "12", "--batch", "2", "--threads", "2", "--ci", "t", "--set",
                       "experiment.duration=2", "--quiet"},
                      out);
  k.moments = 20;
  kill_at_many_moments(k, out);
  EXPECT_FALSE(fs::exists(dir_ / ".verify.resume")) << "a completed campaign removes its checkpoint";
}

// reproduce: the whole study is one output folder. A tiny study (one 2 s trajectory, the [quick]
// budgets); the runs differ by the name of their configuration file.
TEST_F(TempDir, ReproduceKilledAtAnyMomentLeavesACompleteResult) {
  write("short.toml", "extends = \"" + kConical.string() + "\"\n[experiment]\nduration = 2.0\n");
  std::string study = slurp(fs::path(QUADTUNE_SOURCE_DIR) / "experiments" / "paper.toml");
  const auto swap = [&](const std::string& from, const std::string& to) {
    const auto at = study.find(from);
    ASSERT_NE(at, std::string::npos) << from;
    study.replace(at, from.size(), to);
  };
  swap("experiments = [\"conical.toml\", \"square.toml\", \"spiral.toml\"]", "experiments = [\"short.toml\"]");
  swap("position_experiment = \"conical.toml\"", "position_experiment = \"short.toml\"");
  const fs::path out = dir_ / "study";
  KillCase k;
  k.args = [&](int id) {
    const std::string cfg = "study_" + std::to_string(id) + ".toml";
    if (!fs::exists(dir_ / cfg)) write(cfg, study);
    return std::vector<std::string>{"reproduce", "--quick", "--config", (dir_ / cfg).string(), "--threads", "2", "--quiet", "--out", out.string()};
  };
  k.id_of = [](const fs::path& o) {
    const std::string cmd = json::parse(slurp(o / "manifest.json"))["command"];
    return std::stoi(cmd.substr(cmd.find("study_") + 6));
  };
  k.moments = 20;
  kill_at_many_moments(k, out);
}

TEST_F(TempDir, SigintAndSigtermStopSimulateWith130And143KeepingThePreviousResult) {
  const fs::path out = dir_ / "o";
  ASSERT_EQ(wait_exit(spawn({"simulate", kConical.string(), "--set", "experiment.duration=2", "--quiet", "--out", out.string()})), 0);
  const std::string before = slurp(out / "manifest.json");
  for (const auto& [sig, code] : {std::pair{SIGINT, 130}, std::pair{SIGTERM, 143}}) {
    const std::string err = (dir_ / "err.txt").string();
    const pid_t pid = ::fork();
    if (pid == 0) {
      const int fd = ::open(err.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
      ::dup2(fd, 2);
      const std::string bin = QUADTUNE_BIN, exp = kConical.string(), o = out.string();
      ::execl(bin.c_str(), bin.c_str(), "simulate", exp.c_str(), "--set", "experiment.duration=100000", "--set", "trajectory.type=hover", "--timeseries", "none", "--quiet",
              "--out", o.c_str(), static_cast<char*>(nullptr));
      ::_exit(127);
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(700));
    ::kill(pid, sig);
    EXPECT_EQ(wait_exit(pid), code);
    EXPECT_TRUE(contains(slurp(err), "interrupted")) << slurp(err);
    EXPECT_EQ(slurp(out / "manifest.json"), before);
    EXPECT_EQ(incomplete(out), "");
  }
}

TEST_F(TempDir, SigtermStopsTuneWith143AndCompleteFilesMarkedInterrupted) {
  const fs::path out = dir_ / "t";
  const pid_t pid = spawn({"tune", kConical.string(), "--controller", "pid", "--budget", "100000", "--threads", "2", "--set",
                           "experiment.duration=2", "--quiet", "--out", out.string()});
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
}  // namespace quadtune

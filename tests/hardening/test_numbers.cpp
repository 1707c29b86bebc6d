// Numbers are read strictly: decimal integer flags only, no empty or non-decimal CSV cell, no
// float for an integer key, no finite value whose derived quantities overflow; each error names
// the key (or the line and column) and the value.
#include "tests/hardening/hardening.h"

namespace quadtune::hardening {
namespace {

TEST(Numbers, IntegerFlagsAreDecimalOnly) {
  using cli::check_decimal_integer;
  const std::int64_t max = std::numeric_limits<std::int64_t>::max();
  std::int64_t v = -1;
  for (const auto& [text, value] : std::vector<std::pair<std::string, std::int64_t>>{
           {"0", 0}, {"7", 7}, {"42", 42}, {"9223372036854775807", max}}) {
    EXPECT_EQ(check_decimal_integer(text, 0, max, &v), "") << text;
    EXPECT_EQ(v, value) << text;
  }
  for (const std::string bad : {"9223372036854775808", "99999999999999999999", "010", "00", "0x10", "0X10",
                                "0b11", "+5", " 5", "5 ", "", "-0", "-1", "1e3", "1.0", "5a", "\t5", "٣"}) {
    const std::string err = check_decimal_integer(bad, 0, max);
    EXPECT_TRUE(contains(err, "found") &&
                contains(err, "expected a decimal integer in [0, 9223372036854775807]"))
        << bad << ": " << err;
  }
  EXPECT_TRUE(
      contains(check_decimal_integer("9223372036854775808", 0, max), "beyond the 64-bit integer range"));
  EXPECT_EQ(check_decimal_integer("-5", -10, 10, &v), "");
  EXPECT_EQ(v, -5);
  EXPECT_NE(check_decimal_integer("11", -10, 10), "");
  EXPECT_NE(check_decimal_integer("0", 1, 10), "");
}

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
      {"tune", "--set", "experiment.duration=1", "--space", "pid", c, "--controller", "pid", "--budget", "1",
       "--quiet", "--out", (dir_ / "t").string()},
      {"verify", "--set", "experiment.duration=1", "--controllers", "pid", c, "--runs", "2", "--ci", "t",
       "--quiet", "--out", (dir_ / "v").string()},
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
    EXPECT_TRUE(contains(msg, p.string() + ":3: x: " + c.found + ", expected a finite decimal number"))
        << msg;
    EXPECT_FALSE(contains(msg, "integer")) << msg;  // libfccp said "integer" of a float cell
  }
  // Accepted: a BOM, CRLF, spaces and tabs around cells, '+', exponents, trailing empty lines.
  const fs::path ok =
      write("ok.csv", "\xEF\xBB\xBFt, x ,y,z,psi\r\n0,\t0,0,1,0\r\n+1.5e0,-2,0,1e0,0.25\r\n\r\n\n");
  const auto w = read_waypoints_csv(ok);
  ASSERT_EQ(w.size(), 2u);
  EXPECT_EQ(w[1].t, 1.5);
  EXPECT_EQ(w[1].pos, Eigen::Vector3d(-2, 0, 1));
  // Header problems.
  EXPECT_TRUE(
      contains(config_error([&] { read_waypoints_csv(write("h.csv", "t,x,y,z,x,psi\n0,0,0,1,0,0\n")); }),
               ":1: x: found the column twice"));
  EXPECT_TRUE(
      contains(config_error([&] { read_waypoints_csv(write("e.csv", "")); }), ":1: found an empty file"));
  EXPECT_TRUE(contains(
      config_error([&] { read_waypoints_csv(write("m.csv", "t,x,y,z,psi\n0,0,0,1,0\n\n1,1,1,1,0\n")); }),
      ":3: found an empty line"));
}

TEST_F(NumberInput, AFloatForAnIntegerKeyIsRefusedNamingKeyAndValue) {
  for (const std::string v : {"1e300", "3.0", "-1e300", "nan", "inf"}) {
    const std::string msg =
        config_error([&] { load_checked_experiment(kConical, {"attitude.fel.hidden=" + v}); });
    EXPECT_TRUE(contains(msg, "attitude.fel.hidden: found float")) << msg;
    EXPECT_TRUE(contains(msg, "expected an integer in [1, 100000]")) << msg;
  }
  // A TOML integer beyond 64 bits and a leading zero: errors naming the key, not "a string".
  std::string msg =
      config_error([&] { load_checked_experiment(kConical, {"experiment.seed=9223372036854775808"}); });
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
  EXPECT_TRUE(contains(msg, "w.json: phi.hidden: found float 1e+300, expected an integer in [1, 100000]"))
      << msg;
  msg = weights(R"({"phi": {"hidden": 18446744073709551615, "w1": [], "b1": [], "w2": [], "b2": 0}})");
  EXPECT_TRUE(contains(msg, "phi.hidden: found 18446744073709551615")) << msg;
  msg = weights(R"({"phi": {"hidden": 1, "w1": [1, 2], "b1": [0], "w2": [0], "b2": 0}})");
  EXPECT_TRUE(contains(msg, "phi.w1: found an array of 2, expected an array of 3 x hidden = 3 numbers"))
      << msg;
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
      {{"trajectory.type=square", "trajectory.square.leg_time=1e308"},
       "trajectory.square.leg_time",
       "1e+308"},
      {{"trajectory.type=square", "trajectory.square.leg_time=1e306", "trajectory.square.laps=100000"},
       "trajectory.square.leg_time",
       "1e+306"},
      {{"trajectory.type=square", "trajectory.square.leg_time=1e-320"},
       "trajectory.square.leg_time",
       "1e-320"},
      {{"trajectory.type=square", "trajectory.square.leg_time=1e-160", "trajectory.square.timing=quintic"},
       "trajectory.square.leg_time",
       "1e-160"},
      {{"trajectory.type=square", "trajectory.square.x0=1e308", "trajectory.square.side=1e308"},
       "trajectory.square.side",
       "1e+308"},
      {{"trajectory.conical.omega=1e200"}, "trajectory.conical.omega", "1e+200"},
      {{"trajectory.conical.radius_rate=1e307"}, "trajectory.conical.radius_rate", "1e+307"},
      {{"trajectory.type=spiral", "trajectory.spiral.omega=1e300"}, "trajectory.spiral.omega", "1e+300"},
      {{"trajectory.type=spiral", "trajectory.spiral.climb_rate=1e307"},
       "trajectory.spiral.climb_rate",
       "1e+307"},
      {{"experiment.duration=1e308"}, "experiment.duration", "1e+308"},
      {{"experiment.control_period=1e-300"}, "experiment.control_period", "1e-300"},
      {{"disturbances.terms=[{channel=\"z\", shape=\"sine\", amplitude=1, omega1=1e308}]"},
       "disturbances.terms[0].omega1",
       "1e+308"},
      {{"disturbances.terms=[{channel=\"z\", amplitude=1e308, unit=\"g\"}]"},
       "disturbances.terms[0].amplitude",
       "1e+308 g"},
      {{"disturbances.terms=[{channel=\"phi\", amplitude=1e308, unit=\"rad/s^2\"}]", "plant.Ix=1e10"},
       "disturbances.terms[0].amplitude",
       "1e+308"},
  };
  for (const auto& c : cases) {
    const std::string msg = config_error([&] { load_checked_experiment(kConical, c.set); });
    EXPECT_TRUE(contains(msg, c.key + ": found " + c.value)) << c.set.back() << "\n" << msg;
    EXPECT_TRUE(has_message_form(msg)) << msg;
  }
  // Waypoints whose difference overflows: the CSV's line.
  const fs::path csv = write("w.csv", "t,x,y,z,psi\n0,-1e308,0,1,0\n1,1e308,0,1,0\n");
  const fs::path exp =
      write("w.toml", "[trajectory]\ntype = \"waypoints\"\n[trajectory.waypoints]\nfile = \"w.csv\"\n");
  std::string msg = config_error([&] { load_checked_experiment(exp); });
  EXPECT_TRUE(contains(msg, csv.string() + ":3: x: found 1e+308 after -1e+308, expected a finite difference"))
      << msg;
  write("w.csv", "t,x,y,z,psi\n0,0,0,1,0\n1e-320,1,0,1,0\n");
  msg = config_error([&] { load_checked_experiment(exp); });
  EXPECT_TRUE(contains(msg, csv.string() + ":3: t: found t = 1e-320 after t = 0")) << msg;
  // Large but harmless values load and fly (a step that never comes, a weight change after the flight).
  for (const auto& set :
       std::vector<std::vector<std::string>>{{"trajectory.type=step", "trajectory.step.time=1e308"},
                                             {"weight_change.time=1e308"},
                                             {"weight_change.time=-1e308"}}) {
    Scenario s = load_checked_experiment(kConical, set).scenario;
    s.duration_s = 0.5;
    const RunResult r = simulate(s);
    EXPECT_EQ(r.status, RunStatus::kOk) << set.back() << ": " << r.reason;
  }
  // At the command line: exit 2 with the key, never "internal error".
  const CliResult r = run_cli({"simulate", kConical.string(), "--set", "trajectory.type=square", "--set",
                               "trajectory.square.leg_time=1e308", "--out", (dir_ / "o").string()},
                              dir_);
  EXPECT_EQ(r.rc, 2) << r.err;
  EXPECT_TRUE(contains(r.err, "trajectory.square.leg_time: found 1e+308")) << r.err;
  EXPECT_FALSE(contains(r.err, "internal error")) << r.err;
}

}  // namespace
}  // namespace quadtune::hardening

// Limits (README, "Limits"): the sizes, chain depths and step counts that must load do, the
// next one up is refused naming it; --timeseries every N / none write what they say.
#include "tests/hardening/hardening.h"

namespace quadtune::hardening {
namespace {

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
  for (int i = 7; i >= 0; --i)
    write("f" + std::to_string(i) + ".toml", "extends = \"f" + std::to_string(i + 1) + ".toml\"\n");
  // f8 itself extends conical.toml: f0 .. f8 + conical = 10 files, one too many. Without it: ok.
  std::string msg = config_error([&] { load_checked_experiment(dir_ / "f0.toml"); });
  EXPECT_TRUE(contains(msg, "found a chain of 10 files")) << msg;
  for (int i = 0; i <= 8; ++i) EXPECT_TRUE(contains(msg, "f" + std::to_string(i) + ".toml")) << msg;
  EXPECT_TRUE(contains(msg, "conical.toml")) << msg;
  EXPECT_TRUE(contains(msg, "at most 8 files it extends")) << msg;
  EXPECT_TRUE(contains(msg, (dir_ / "f8.toml").string() + ":1: extends"))
      << msg;  // the line that goes too deep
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

// Its speed is a benchmark (bench/bench_io.cpp), not a limit here.
TEST_F(TempDir, AMillionRowWaypointCsvLoadsEveryRowAlsoAsATrajectory) {
  std::string text = "t,x,y,z,psi\n";
  text.reserve(40'000'000);
  char line[96];
  for (long i = 0; i < 1'000'000; ++i) {
    std::snprintf(line, sizeof line, "%ld.5,%.6f,%.6f,2.0,%.4f\n", i, std::sin(i * 1e-3), std::cos(i * 1e-3),
                  1e-4 * static_cast<double>(i % 1000));
    text += line;
  }
  write("big.csv", text);
  // Read once, through an experiment (the reader, the legs' checks, the reference sampled); the
  // scenario keeps the points it read. (Under the sanitizers a read of this file takes 7-9 s.)
  write("big.toml", "extends = \"" + kConical.string() +
                        "\"\n[experiment]\nduration = 100.0\n[trajectory]\ntype = "
                        "\"waypoints\"\n[trajectory.waypoints]\nfile = \"big.csv\"\n");
  const auto t0 = std::chrono::steady_clock::now();
  const Experiment ex = load_checked_experiment(dir_ / "big.toml");
  const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  EXPECT_EQ(ex.resolved["trajectory"]["waypoints"]["count"], 1000000);
  const std::vector<Waypoint>& w = ex.scenario.trajectory_spec.waypoints.points;
  ASSERT_EQ(w.size(), 1'000'000u);
  EXPECT_EQ(w.front().t, 0.5);
  EXPECT_EQ(w.back().t, 999999.5);
  std::snprintf(line, sizeof line, "%.6f", std::sin(123456 * 1e-3));
  EXPECT_EQ(w[123456].pos.x(), std::stod(line));  // a row inside, value for value
  std::snprintf(line, sizeof line, "%.4f", 1e-4 * 456);
  EXPECT_EQ(w[123456].psi, std::stod(line));
  std::printf("10^6-row waypoint CSV (%.1f MB) as an experiment's trajectory: %.3f s\n",
              static_cast<double>(text.size()) / 1e6, s);
}

TEST(Limits, AHundredMillionStepFlightIsAcceptedOneStepMoreIsNot) {
  const Experiment ex = load_checked_experiment(kConical, {"experiment.duration=1e6"});
  EXPECT_EQ(ex.scenario.steps(), 100'000'000L);
  std::string err;
  EXPECT_TRUE(ex.scenario.IsValid(&err)) << err;
  const std::string msg =
      config_error([&] { load_checked_experiment(kConical, {"experiment.duration=1000000.01"}); });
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
  const CliResult r = run_cli({"simulate", kConical.string(), "--timeseries", "none", "--set",
                               "experiment.duration=1", "--out", out.string(), "--quiet"},
                              dir_);
  ASSERT_EQ(r.rc, 0) << r.err;
  EXPECT_FALSE(fs::exists(out / "timeseries.csv"));
  const json m = json::parse(slurp(out / "manifest.json"));
  EXPECT_EQ(m["timeseries"], "none");
  EXPECT_EQ(m["outputs"], json::array({"metrics.csv", "manifest.json"}));
  // every N at the command line, and the file placed after the option.
  const fs::path out2 = dir_ / "every";
  ASSERT_EQ(run_cli({"simulate", "--timeseries", "every", "10", kConical.string(), "--set",
                     "experiment.duration=1", "--out", out2.string(), "--quiet"},
                    dir_)
                .rc,
            0);
  const json m2 = json::parse(slurp(out2 / "manifest.json"));
  EXPECT_EQ(m2["timeseries"]["every"], 10);
  EXPECT_EQ(m2["timeseries"]["rows"], 10);
  // The metrics do not depend on what is written.
  EXPECT_EQ(slurp(out / "metrics.csv"), slurp(out2 / "metrics.csv"));
  ASSERT_EQ(run_cli({"simulate", "--timeseries", "none", kConical.string(), "--set", "experiment.duration=1",
                     "--out", out.string(), "--quiet"},
                    dir_)
                .rc,
            0);
}

}  // namespace
}  // namespace quadtune::hardening

// `quadtune verify --variant`, `--draw` and the extension of a finished campaign
// (experiments/workflows/verify_run.h): a variant's run is the `simulate` of its seed with its
// files and drawn values (the replay command of report.md); a drawn key's values come from its own
// stream and land in runs.csv; a campaign extended with --resume and a larger --runs is
// byte-identical to one of that size from the start (1 and 2 threads, 2 MPI ranks); bad variants
// and draws exit 2 naming the flag and write nothing. Flights are 3 s long.
#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "tests/support.h"

#ifndef QUADTUNE_BIN
#error "QUADTUNE_BIN must be the path of the quadtune executable"
#endif

namespace verify_variants_test {
namespace fs = std::filesystem;
using namespace quadtune::test_support;

class VerifyVariants : public TempDirTest {
 protected:
  void SetUp() override {
    TempDirTest::SetUp();
    const std::string conical = (fs::path(QUADTUNE_SOURCE_DIR) / "experiments" / "conical.toml").string();
    std::ofstream(dir_ / "exp.toml")
        << "extends = \"" << conical << "\"\n"
        << "[experiment]\nname = \"vv\"\nduration = 3.0\n"
        << "[verify]\nruns = 4\nbatch = 2\nbootstrap_resamples = 200\nci = \"t\"\n";
    // A second gain set of the PID (stiffer roll), as a tuned best.toml would be.
    std::ofstream(dir_ / "stiff.toml") << "[attitude.pid.phi]\nkp = 0.009\nkd = 0.007\n";
  }
  CommandResult run(const std::vector<std::string>& args, const std::string& prefix = "") const {
    return run_in(dir_, QUADTUNE_BIN, args, prefix);
  }
  CommandResult verify(const std::string& out, std::vector<std::string> extra,
                       const std::string& prefix = "") const {
    std::vector<std::string> a = {"verify", (dir_ / "exp.toml").string(), "--out", out, "--quiet"};
    a.insert(a.end(), extra.begin(), extra.end());
    return run(a, prefix);
  }
  std::string file(const std::string& out, const std::string& name) const { return slurp(dir_ / out / name); }
  void expect_same_files(const std::string& a, const std::string& b) const {
    for (const char* f : {"runs.csv", "summary.csv", "comparison.csv", "records.bin"}) {
      EXPECT_FALSE(file(a, f).empty()) << a << "/" << f;
      EXPECT_TRUE(file(a, f) == file(b, f)) << f << " differs between " << a << " and " << b;
    }
  }
};

const std::vector<std::string> kVariants = {"--variant", "default=pid",
                                            "--variant", "stiff=pid:stiff.toml",
                                            "--draw",    "plant.Ix=uniform:0.0020:0.0026"};

// runs.csv rows of (run, variant) as metric "channel/metric" -> value text, and the run's columns.
struct RunRows {
  std::map<std::string, std::string> metric;
  std::vector<std::string> first;  // the first row's fields
};
std::map<std::pair<std::string, std::string>, RunRows> by_run(const std::string& csv) {
  std::map<std::pair<std::string, std::string>, RunRows> out;
  const auto l = lines(csv);
  for (std::size_t i = 1; i < l.size(); ++i) {
    const auto f = split(l[i]);
    auto& r = out[{f[0], f[1]}];
    if (r.first.empty()) r.first = f;
    r.metric[f[5] + "/" + f[6]] = f[7];
  }
  return out;
}

TEST_F(VerifyVariants, EachVariantsRunIsTheSimulateOfItsSeedFilesAndDrawnValues) {
  std::vector<std::string> a = kVariants;
  a.insert(a.end(), {"--save-timeseries", "3"});  // re-flown from the records, drawn value included
  const CommandResult r = verify("v", a);
  ASSERT_EQ(r.rc, 0) << r.err;
  EXPECT_TRUE(fs::exists(dir_ / "v" / "runs" / "3-stiff" / "timeseries.csv"));
  const std::string csv = file("v", "runs.csv");
  ASSERT_EQ(
      lines(csv)[0],
      "run,controller,seed,mass_factor,status,channel,metric,value,weight_change_time,t_end,prior_flights,"
      "prior_learning,prior_diverged,plant.Ix");
  const auto rows = by_run(csv);
  ASSERT_EQ(rows.size(), 8u);  // 4 runs x 2 variants, named as given
  ASSERT_TRUE(rows.count({"3", "default"}) && rows.count({"3", "stiff"}));
  // Common random numbers: both variants fly run 3 with the same seed, mass and drawn inertia.
  const auto& d = rows.at({"3", "default"}).first;
  const auto& s = rows.at({"3", "stiff"}).first;
  EXPECT_EQ(d[2], s[2]);
  EXPECT_EQ(d[13], s[13]);
  const double ix = std::stod(d[13]);
  EXPECT_GE(ix, 0.0020);
  EXPECT_LE(ix, 0.0026);
  EXPECT_NE(rows.at({"3", "default"}).metric.at("phi/RMSE"), rows.at({"3", "stiff"}).metric.at("phi/RMSE"))
      << "the variant's file changes its flights";
  // The replay command of report.md, for each variant: simulate with the run's seed, mass factor,
  // weight-change time and drawn inertia, the variant's file as --params.
  for (const std::string v : {"default", "stiff"}) {
    const auto& f = rows.at({"3", v}).first;
    std::vector<std::string> a = {"simulate",     (dir_ / "exp.toml").string(),
                                  "--controller", "pid",
                                  "--seed",       f[2],
                                  "--set",        "plant.true_mass_factor=" + f[3],
                                  "--set",        "weight_change.time=" + f[8],
                                  "--set",        "plant.Ix=" + f[13],
                                  "--out",        "sim-" + v,
                                  "--quiet"};
    if (v == "stiff") a.insert(a.end(), {"--params", "stiff.toml"});
    const CommandResult sim = run(a);
    ASSERT_EQ(sim.rc, 0) << sim.err;
    std::map<std::string, std::string> m;
    const auto l = lines(file("sim-" + v, "metrics.csv"));
    for (std::size_t i = 1; i < l.size(); ++i) {
      const auto g = split(l[i]);
      m[g[0] + "/" + g[1]] = g[2];
    }
    for (const char* cell : {"x/RMSE", "z/IAE", "phi/RMSE", "theta/ITAE", "psi/IAC"})
      EXPECT_EQ(m.at(cell), rows.at({"3", v}).metric.at(cell)) << v << " " << cell;
  }
  const auto man = nlohmann::json::parse(file("v", "manifest.json"));
  EXPECT_EQ(man["controllers"], nlohmann::json({"default", "stiff"}));
  EXPECT_EQ(man["variants"][1]["params"], nlohmann::json({"stiff.toml"}));
  EXPECT_EQ(man["draws"][0]["stream"], "draw/plant.Ix");
  EXPECT_NE(file("v", "comparison.csv").find("\ndefault,stiff,phi,RMSE,4,"), std::string::npos);
  EXPECT_NE(file("v", "report.md").find("--set plant.Ix=<plant.Ix>"), std::string::npos);
}

TEST_F(VerifyVariants, ADrawShiftsNoOtherDrawAndTheControllersShorthandKeepsItsBytes) {
  ASSERT_EQ(verify("one", {"--controllers", "pid", "--draw", "plant.Ix=uniform:0.0020:0.0026"}).rc, 0);
  ASSERT_EQ(verify("two", {"--controllers", "pid", "--draw", "plant.Iy=normal:0.0029:0.0002:0.0025:0.0033",
                           "--draw", "plant.Ix=uniform:0.0020:0.0026"})
                .rc,
            0);
  ASSERT_EQ(verify("none", {"--controllers", "pid"}).rc, 0);
  ASSERT_EQ(verify("named", {"--variant", "pid=pid"}).rc, 0);
  const auto one = by_run(file("one", "runs.csv")), two = by_run(file("two", "runs.csv"));
  for (const std::string run : {"0", "1", "2", "3"}) {
    const auto& a = one.at({run, "pid"}).first;
    const auto& b = two.at({run, "pid"}).first;
    EXPECT_EQ(a[13], b[14]) << "plant.Ix of run " << run << " moved when plant.Iy was drawn too";
    EXPECT_EQ(a[3], b[3]) << "the mass factor moved";
  }
  // A variant named after its own controller is the shorthand: the same bytes as --controllers.
  EXPECT_TRUE(file("none", "runs.csv") == file("named", "runs.csv"));
}

TEST_F(VerifyVariants, AFinishedCampaignExtendedIsByteIdenticalToOneOfThatSize) {
  std::vector<std::string> a = kVariants;
  auto with = [&](std::vector<std::string> more) {
    auto x = a;
    x.insert(x.end(), more.begin(), more.end());
    return x;
  };
  ASSERT_EQ(verify("full", with({"--runs", "7", "--threads", "1"})).rc, 0);
  ASSERT_EQ(verify("grown", with({"--runs", "3", "--threads", "1"})).rc, 0);
  const CommandResult r = verify("grown", with({"--runs", "7", "--threads", "2", "--resume"}));
  ASSERT_EQ(r.rc, 0) << r.err;
  expect_same_files("full", "grown");
  EXPECT_EQ(nlohmann::json::parse(file("grown", "manifest.json"))["verify"]["runs_resumed"], 3);
  EXPECT_FALSE(fs::exists(dir_ / ".grown.resume"));
  // Never cut: fewer runs than recorded is refused, and the result stays as it was.
  const std::string before = file("grown", "runs.csv");
  const CommandResult cut = verify("grown", with({"--runs", "5", "--resume"}));
  EXPECT_EQ(cut.rc, 2);
  EXPECT_NE(cut.err.find("holds 7 runs, more than the 5 asked for"), std::string::npos) << cut.err;
  EXPECT_EQ(file("grown", "runs.csv"), before);
  EXPECT_FALSE(fs::exists(dir_ / ".grown.resume"));
  // Another campaign (a changed draw) is not extended: its difference is named.
  const CommandResult other = run({"verify", (dir_ / "exp.toml").string(), "--out", "grown", "--quiet",
                                   "--variant", "default=pid", "--variant", "stiff=pid:stiff.toml", "--draw",
                                   "plant.Ix=uniform:0.0021:0.0026", "--runs", "9", "--resume"});
  EXPECT_EQ(other.rc, 2);
  EXPECT_NE(other.err.find("campaign.draws"), std::string::npos) << other.err;
#ifdef QUADTUNE_HAVE_MPI
  // Extended under two MPI ranks (rank 0 reads the records; leak checks off for Open MPI's own).
  if (run_in(dir_, "/bin/sh", {"-c", "command -v mpirun"}).rc != 0) GTEST_SKIP() << "mpirun is not on PATH";
  ASSERT_EQ(verify("ranks", with({"--runs", "3", "--threads", "1"})).rc, 0);
  const CommandResult m = verify("ranks", with({"--runs", "7", "--threads", "1", "--resume"}),
                                 "ASAN_OPTIONS=detect_leaks=0:abort_on_error=1 mpirun -x ASAN_OPTIONS "
                                 "--oversubscribe --allow-run-as-root -np 2 ");
  ASSERT_EQ(m.rc, 0) << m.err << m.out;
  expect_same_files("full", "ranks");
  // A drawn run past the runs checked before the start (kDrawnRunsChecked) that is invalid, flown
  // by rank 1: every rank stops and the error is rank 1's, exit 2 as in one process (it hung).
  std::string steps = "list:0";
  for (int i = 1; i < 1003; ++i) steps += ",0";
  const CommandResult bad = run({"verify", (dir_ / "exp.toml").string(), "--out", "bad", "--quiet",
                                 "--controllers", "pid", "--runs", "1004", "--batch", "1004", "--threads", "1",
                                 "--set", "experiment.duration=0.05", "--draw", "limits.thrust_min=" + steps + ",7"},
                                "ASAN_OPTIONS=detect_leaks=0:abort_on_error=1 timeout 120 mpirun -x ASAN_OPTIONS "
                                "--oversubscribe --allow-run-as-root -np 2 ");
  EXPECT_EQ(bad.rc, 2) << bad.err;
  EXPECT_NE(bad.err.find("rank 1: pid, run 1003: limits.thrust_max: expected > limits.thrust_min"),
            std::string::npos)
      << bad.err;
  EXPECT_FALSE(fs::exists(dir_ / "bad"));
#endif
}

TEST_F(VerifyVariants, TheFilesVerifyDrawTableDrawsAndAFlagReplacesItsKey) {
  std::ofstream(dir_ / "drawn.toml") << "extends = \"exp.toml\"\n[verify.draw]\n"
                                     << "\"plant.Ix\" = \"list:0.0021,0.0024\"\n"
                                     << "\"actuators.time_constant[1]\" = \"uniform:0.01:0.03\"\n";
  CommandResult r = run({"verify", "drawn.toml", "--controllers", "pid", "--out", "f", "--quiet"});
  ASSERT_EQ(r.rc, 0) << r.err;
  auto rows = by_run(file("f", "runs.csv"));
  EXPECT_EQ(lines(file("f", "runs.csv"))[0].substr(lines(file("f", "runs.csv"))[0].rfind("prior_diverged")),
            "prior_diverged,plant.Ix,actuators.time_constant[1]");
  EXPECT_EQ(rows.at({"0", "pid"}).first[13], "0.0021");  // a list is cycled over the runs
  EXPECT_EQ(rows.at({"1", "pid"}).first[13], "0.0024");
  EXPECT_EQ(rows.at({"2", "pid"}).first[13], "0.0021");
  const double tc = std::stod(rows.at({"3", "pid"}).first[14]);
  EXPECT_TRUE(tc >= 0.01 && tc <= 0.03) << tc;
  r = run({"verify", "drawn.toml", "--controllers", "pid", "--out", "g", "--quiet", "--draw",
           "plant.Ix=list:0.0025"});
  ASSERT_EQ(r.rc, 0) << r.err;
  rows = by_run(file("g", "runs.csv"));
  EXPECT_EQ(rows.at({"1", "pid"}).first[13], "0.0025");
  // A bad entry of the table names the file, its line and the key.
  std::ofstream(dir_ / "bad.toml") << "extends = \"exp.toml\"\n[verify.draw]\n\"plant.Ix\" = 0.002\n";
  r = run({"verify", "bad.toml", "--out", "h", "--quiet"});
  EXPECT_EQ(r.rc, 2);
  EXPECT_NE(r.err.find("bad.toml:3: verify.draw.plant.Ix: found"), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(dir_ / "h"));
}

TEST_F(VerifyVariants, BadVariantsAndDrawsExit2NamingTheFlagAndWriteNothing) {
  struct Case {
    std::vector<std::string> args;
    std::vector<std::string> parts;
  };
  const std::vector<Case> cases = {
      {{"--variant", "tuned"}, {"--variant", "NAME=CONTROLLER"}},
      {{"--variant", "tuned=pdi"}, {"--variant", "\"pdi\"", "did you mean \"pid\"?"}},
      {{"--variant", "a=pid", "--variant", "a=fel"}, {"--variant", "\"a\" given twice"}},
      {{"--variant", "fel=pid"}, {"variant \"fel\" flies pid"}},
      {{"--variant", "a b=pid"}, {"--variant", "letters, digits"}},
      {{"--variant", "t=pid:missing.toml"}, {"missing.toml"}},
      {{"--variant", "t=pid:"}, {"--variant", "empty file name"}},
      {{"--draw", "plant.Ix"}, {"--draw", "KEY=SPEC"}},
      {{"--draw", "plant.Iy=uniform:2:1"}, {"--draw", "plant.Iy=uniform:2:1", "LO < HI"}},
      {{"--draw", "plant.Ix=uniform:-1:1"}, {"--draw", "leaves the key's range"}},
      {{"--draw", "plant.Ix=normal:0.002:0.001"}, {"--draw", "give bounds"}},
      {{"--draw", "plant.Ix=beta:1:2"}, {"--draw", "not a distribution", "uniform:LO:HI"}},
      {{"--draw", "plant.Ix=uniform:0.002:x"}, {"--draw", "\"x\" is not a finite number"}},
      {{"--draw", "plant.Ixx=uniform:1:2"}, {"--draw", "unknown key", "did you mean \"plant.Ix\"?"}},
      {{"--draw", "experiment.controller=list:1"}, {"--draw", "not a numeric key"}},
      {{"--draw", "experiment.seed=list:5"}, {"--draw", "experiment.seed: not drawn", "--seed"}},
      {{"--draw", "plant.Ix=list:0.002", "--draw", "plant.Ix=list:0.003"}, {"--draw", "drawn twice"}},
      {{"--draw", "plant.true_mass_factor=normal:1:0.05"},
       {"--draw", "plant.true_mass_factor", "give bounds"}},
      {{"--draw", "weight_change.time=list:10,20"}, {"--draw", "uniform:LO:HI only"}},
      // Drawn values that combine into an invalid scenario: found before anything is written.
      {{"--draw", "limits.thrust_max=uniform:0.1:3", "--set", "limits.thrust_min=1"},
       {"limits.thrust_max: expected > limits.thrust_min", "drawn: limits.thrust_max="}},
  };
  int i = 0;
  for (const auto& c : cases) {
    const std::string out = "bad" + std::to_string(i++);
    const CommandResult r = verify(out, c.args);
    EXPECT_EQ(r.rc, 2) << c.args[1] << ": " << r.err;
    for (const auto& p : c.parts)
      EXPECT_NE(r.err.find(p), std::string::npos) << "\"" << r.err << "\" lacks " << p;
    EXPECT_FALSE(fs::exists(dir_ / out)) << c.args[1];
    EXPECT_FALSE(fs::exists(dir_ / ("." + out + ".resume"))) << c.args[1];
  }
}

}  // namespace verify_variants_test

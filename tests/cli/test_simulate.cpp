// The quadtune binary end to end: `simulate` writes the files of docs/outputs.md with
// their columns and keys, deterministically; bad input exits 2 with a message naming the file and
// key and leaves no output directory; `validate`, `--version`, unknown options; the fuzzy-PID and
// FEL controllers and the FEL warm start; a smoke run of every shipped experiment file.
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <set>
#include <sstream>
#include <string>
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
using nlohmann::json;

const fs::path kExperiments = fs::path(QUADTUNE_SOURCE_DIR) / "experiments";
using quadtune::test_support::kConical;

// Every timeseries.csv column of docs/outputs.md.
const std::vector<std::string> kTimeseriesColumns = {
    "t",         "x",         "y",       "z",         "vx",          "vy",         "vz",       "phi",
    "theta",     "psi",       "p",       "q",         "r",           "x_ref",      "y_ref",    "z_ref",
    "vx_ref",    "vy_ref",    "vz_ref",  "ax_ref",    "ay_ref",      "az_ref",     "psi_ref",  "phi_ref",
    "theta_ref", "x_meas",    "y_meas",  "z_meas",    "phi_meas",    "theta_meas", "psi_meas", "T",
    "tau_phi",   "tau_theta", "tau_psi", "u_pid_phi", "u_pid_theta", "u_pid_psi",  "u_nn_phi", "u_nn_theta",
    "u_nn_psi",  "mass",      "d_z",     "d_phi",     "d_theta",     "d_psi"};

using Result = CommandResult;

class Cli : public TempDirTest {
 protected:
  // Runs the binary with `args` in the temp directory; captures exit code, stdout, stderr.
  Result run(const std::vector<std::string>& args) const { return run_in(dir_, QUADTUNE_BIN, args); }
};

// metrics.csv as (channel, metric) -> value text.
std::map<std::pair<std::string, std::string>, std::string> read_metrics(const fs::path& p) {
  std::map<std::pair<std::string, std::string>, std::string> m;
  const auto l = lines(slurp(p));
  EXPECT_FALSE(l.empty());
  if (l.empty()) return m;
  EXPECT_EQ(l[0], "channel,metric,value");
  for (std::size_t i = 1; i < l.size(); ++i) {
    const auto f = split(l[i]);
    EXPECT_EQ(f.size(), 3u) << l[i];
    if (f.size() == 3) {
      EXPECT_TRUE(m.emplace(std::make_pair(f[0], f[1]), f[2]).second) << "duplicate " << l[i];
    }
  }
  return m;
}

// A timeseries.csv: header and numeric rows.
struct Table {
  std::vector<std::string> header;
  std::map<std::string, std::size_t> col;
  std::vector<std::vector<std::string>> rows;
  double num(std::size_t row, const std::string& name) const {
    return std::stod(rows.at(row).at(col.at(name)));
  }
};
Table read_table(const fs::path& p) {
  Table t;
  const auto l = lines(slurp(p));
  if (l.empty()) return t;
  t.header = split(l[0]);
  for (std::size_t i = 0; i < t.header.size(); ++i) t.col[t.header[i]] = i;
  for (std::size_t i = 1; i < l.size(); ++i) t.rows.push_back(split(l[i]));
  return t;
}

TEST_F(Cli, SimulateConicalWritesTheContractFiles) {
  const fs::path out = dir_ / "out";
  const Result r = run({"simulate", kConical, "--controller", "pid", "--no-noise", "--out", out.string()});
  ASSERT_EQ(r.rc, 0) << r.err;
  for (const char* f : {"timeseries.csv", "metrics.csv", "manifest.json"})
    EXPECT_TRUE(fs::exists(out / f)) << f;
  // Atomic writes leave no temporaries behind.
  for (const auto& e : fs::directory_iterator(out))
    EXPECT_NE(e.path().filename().string().front(), '.') << "left over: " << e.path();

  // timeseries.csv: every column of outputs.md, once; 6000 rows (60 s at 0.01 s), t_k = k h.
  const Table ts = read_table(out / "timeseries.csv");
  for (const auto& c : kTimeseriesColumns)
    EXPECT_EQ(std::count(ts.header.begin(), ts.header.end(), c), 1) << c;
  ASSERT_EQ(ts.rows.size(), 6000u);
  for (const auto& row : ts.rows) ASSERT_EQ(row.size(), ts.header.size());
  for (std::size_t k = 0; k < ts.rows.size(); k += 97)
    EXPECT_NEAR(ts.num(k, "t"), 0.01 * static_cast<double>(k), 1e-12);
  // --no-noise: the measurement is the true state, digit for digit.
  for (const auto& row : ts.rows) {
    for (const char* c : {"x", "y", "z", "phi", "theta", "psi"})
      ASSERT_EQ(row[ts.col.at(std::string(c) + "_meas")], row[ts.col.at(c)]) << c;
  }
  // Reference of eq. (48)-(51) and the weight change (t >= 45 s: x 1.1) visible in the log.
  EXPECT_NEAR(ts.num(3000, "x_ref"), 0.2 * 30.0 * std::sin(10.0), 1e-12);
  // Eq. (43)'s window (30, 32.1) acts over exactly [30, 32.1): disturbances are sampled at t_k + h/2.
  EXPECT_EQ(ts.num(2999, "d_z"), 0.0);                  // [29.99, 30.00)
  EXPECT_NEAR(ts.num(3000, "d_z"), 0.5 * 9.81, 1e-12);  // [30.00, 30.01)
  EXPECT_NEAR(ts.num(3209, "d_z"), 0.5 * 9.81, 1e-12);  // [32.09, 32.10)
  EXPECT_EQ(ts.num(3210, "d_z"), 0.0);                  // [32.10, 32.11)
  EXPECT_EQ(ts.num(4499, "mass"), 0.429);
  EXPECT_NEAR(ts.num(4501, "mass"), 0.429 * 1.1, 1e-15);

  // metrics.csv: channels x, y, z, phi, theta, psi; RMSE..ITSE for all, IAC only for z and the angles.
  const auto m = read_metrics(out / "metrics.csv");
  const std::vector<std::string> channels = {"x", "y", "z", "phi", "theta", "psi"};
  const std::vector<std::string> metrics = {"RMSE", "MAE", "IAE", "ISE", "ITAE", "ITSE"};
  // Then the requirement rows (no step rows on the conical): PEAK x 6, SAT x 4, all: SAT, TILT_SAT,
  // PEAK_TILT, MIN_ALT.
  EXPECT_EQ(m.size(), 6u * 6u + 4u + 6u + 4u + 4u);
  std::set<std::string> seen;
  for (const auto& [key, value] : m) seen.insert(key.first);
  std::set<std::string> expected_channels(channels.begin(), channels.end());
  expected_channels.insert("all");
  EXPECT_EQ(seen, expected_channels);
  // The 40 tracking rows come first, in their order, as before the requirement rows existed.
  const auto ml = lines(slurp(out / "metrics.csv"));
  ASSERT_GT(ml.size(), 41u);
  EXPECT_EQ(ml[1].substr(0, ml[1].rfind(',')), "x,RMSE");
  EXPECT_EQ(ml[40].substr(0, ml[40].rfind(',')), "psi,IAC");
  EXPECT_EQ(ml[41].substr(0, ml[41].rfind(',')), "x,PEAK");
  EXPECT_EQ(ml.back().substr(0, ml.back().rfind(',')), "all,MIN_ALT");
  for (const auto& c : channels) {
    for (const auto& k : metrics) {
      ASSERT_TRUE(m.count({c, k})) << c << " " << k;
      EXPECT_TRUE(std::isfinite(std::stod(m.at({c, k})))) << c << " " << k;
    }
    EXPECT_EQ(m.count({c, "IAC"}), (c == "x" || c == "y") ? 0u : 1u) << c;
  }
  // The metrics are those of the logged rows with e = reference - true state (outputs.md).
  double sx2 = 0, spsi = 0, stz = 0, sT = 0, stau = 0;
  for (std::size_t k = 0; k < ts.rows.size(); ++k) {
    const double ex = ts.num(k, "x_ref") - ts.num(k, "x");
    sx2 += ex * ex;
    spsi += std::abs(ts.num(k, "psi_ref") - ts.num(k, "psi"));
    stz += ts.num(k, "t") * std::abs(ts.num(k, "z_ref") - ts.num(k, "z"));
    sT += std::abs(ts.num(k, "T"));
    stau += std::abs(ts.num(k, "tau_theta"));
  }
  auto rel = [](double a, double b) { return std::abs(a - b) / std::max(std::abs(b), 1e-300); };
  EXPECT_LT(rel(std::stod(m.at({"x", "RMSE"})), std::sqrt(sx2 / 6000.0)), 1e-12);
  EXPECT_LT(rel(std::stod(m.at({"psi", "IAE"})), 0.01 * spsi), 1e-12);
  EXPECT_LT(rel(std::stod(m.at({"z", "ITAE"})), 0.01 * stz), 1e-12);
  EXPECT_LT(rel(std::stod(m.at({"z", "IAC"})), 0.01 * sT), 1e-12);
  EXPECT_LT(rel(std::stod(m.at({"theta", "IAC"})), 0.01 * stau), 1e-12);
  // The requirement rows from the same log: the peak x error, the lowest z, the thrust clipped.
  double peak_x = 0, min_z = 1e300;
  long thrust_clipped = 0;
  for (std::size_t k = 0; k < ts.rows.size(); ++k) {
    peak_x = std::max(peak_x, std::abs(ts.num(k, "x_ref") - ts.num(k, "x")));
    min_z = std::min(min_z, ts.num(k, "z"));
    thrust_clipped += ts.num(k, "T") != ts.num(k, "T_cmd");
  }
  EXPECT_EQ(std::stod(m.at({"x", "PEAK"})), peak_x);
  EXPECT_EQ(std::stod(m.at({"all", "MIN_ALT"})), min_z);
  EXPECT_EQ(std::stod(m.at({"z", "SAT"})), static_cast<double>(thrust_clipped) / 6000.0);
}

TEST_F(Cli, SimulateWritesTheManifestOfTheContract) {
  const fs::path out = dir_ / "out";
  const Result r =
      run({"simulate", kConical, "--controller", "pid", "--no-noise", "--out", out.string(), "--quiet"});
  ASSERT_EQ(r.rc, 0) << r.err;
  const json m = json::parse(slurp(out / "manifest.json"));
  for (const char* k : {"tool", "command", "experiment", "config_sha256", "seed", "controller",
                        "control_period", "duration", "plant", "position_gains", "attitude_gains", "noise",
                        "disturbances", "status", "wall_seconds", "config"})
    EXPECT_TRUE(m.contains(k)) << k;
  ASSERT_TRUE(m["tool"].is_object());
  EXPECT_EQ(m["tool"]["name"], "quadtune");
  EXPECT_TRUE(m["tool"]["version"].is_string() && !m["tool"]["version"].get<std::string>().empty());
  EXPECT_TRUE(m["tool"]["git_commit"].is_string());
  ASSERT_TRUE(m["command"].is_string());
  const std::string cmd = m["command"];
  EXPECT_NE(cmd.find("simulate"), std::string::npos) << cmd;
  EXPECT_NE(cmd.find("--no-noise"), std::string::npos) << cmd;
  EXPECT_EQ(m["experiment"], kConical);
  ASSERT_TRUE(m["config_sha256"].is_string());
  EXPECT_EQ(m["config_sha256"].get<std::string>().size(), 64u);
  EXPECT_EQ(m["seed"], 1);
  EXPECT_EQ(m["controller"], "pid");
  EXPECT_EQ(m["control_period"], 0.01);
  EXPECT_EQ(m["duration"], 60.0);
  for (const char* k : {"mass", "Ix", "Iy", "Iz", "g"}) EXPECT_TRUE(m["plant"][k].is_number()) << k;
  EXPECT_EQ(m["plant"]["mass"], 0.429);
  EXPECT_EQ(m["plant"]["g"], 9.81);
  EXPECT_EQ(m["plant"]["Ix"], 2.237568e-3);
  for (const char* k : {"k1", "k2", "k3", "k4", "k5", "k6"})
    EXPECT_TRUE(m["position_gains"][k].is_number()) << k;
  for (const char* a : {"phi", "theta", "psi"})
    for (const char* k : {"kp", "ki", "kd"}) {
      ASSERT_TRUE(m["attitude_gains"][a][k].is_number()) << a << "." << k;
      // The PID gains are those of the resolved configuration.
      EXPECT_EQ(m["attitude_gains"][a][k], m["config"]["attitude"]["pid"][a][k]) << a << "." << k;
    }
  EXPECT_EQ(m["noise"], false);
  EXPECT_EQ(m["disturbances"], true);
  EXPECT_EQ(m["status"], "ok");
  EXPECT_TRUE(m["wall_seconds"].is_number());
  EXPECT_GE(m["wall_seconds"].get<double>(), 0.0);
  ASSERT_TRUE(m["config"].is_object());
  EXPECT_EQ(m["config"]["noise"]["enabled"], false);
  EXPECT_EQ(m["config"]["experiment"]["controller"], "pid");
}

TEST_F(Cli, SameSeedGivesByteIdenticalFilesAndAnotherSeedDoesNot) {
  auto sim = [&](const std::string& out, const std::string& seed) {
    return run({"simulate", kConical, "--seed", seed, "--set", "experiment.duration=10", "--out",
                (dir_ / out).string(), "--quiet"});
  };
  ASSERT_EQ(sim("a", "7").rc, 0);
  ASSERT_EQ(sim("b", "7").rc, 0);
  ASSERT_EQ(sim("c", "8").rc, 0);
  const std::string ta = slurp(dir_ / "a" / "timeseries.csv"), tb = slurp(dir_ / "b" / "timeseries.csv"),
                    tc = slurp(dir_ / "c" / "timeseries.csv");
  EXPECT_EQ(lines(ta).size(), 1001u);
  EXPECT_TRUE(ta == tb) << "same seed, different timeseries.csv";
  EXPECT_EQ(slurp(dir_ / "a" / "metrics.csv"), slurp(dir_ / "b" / "metrics.csv"));
  EXPECT_FALSE(ta == tc) << "different seed, same timeseries.csv";
  EXPECT_NE(slurp(dir_ / "a" / "metrics.csv"), slurp(dir_ / "c" / "metrics.csv"));
  EXPECT_EQ(json::parse(slurp(dir_ / "c" / "manifest.json"))["seed"], 8);
}

TEST_F(Cli, BadExperimentFileExits2NamingFileAndKeyWithoutOutput) {
  const fs::path bad = write("bad.toml", "extends = " + json(kConical).dump() + "\n[plant]\nmasss = 1\n");
  const fs::path out = dir_ / "never";
  const Result r = run({"simulate", bad.string(), "--out", out.string()});
  EXPECT_EQ(r.rc, 2);
  EXPECT_NE(r.err.find(bad.string()), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("plant.masss"), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(out));
  // A bad value: named with the key and the value.
  const fs::path neg = write("neg.toml", "[plant]\nmass = -2.5\n");
  const Result r2 = run({"simulate", neg.string(), "--out", out.string()});
  EXPECT_EQ(r2.rc, 2);
  EXPECT_NE(r2.err.find(neg.string()), std::string::npos) << r2.err;
  EXPECT_NE(r2.err.find("plant.mass"), std::string::npos) << r2.err;
  EXPECT_NE(r2.err.find("-2.5"), std::string::npos) << r2.err;
  EXPECT_FALSE(fs::exists(out));
  // A bad --set, a missing file, --init-weights with a controller that has no weights.
  EXPECT_EQ(run({"simulate", kConical, "--set", "plant.mass", "--out", out.string()}).rc, 2);
  const Result r3 = run({"simulate", (dir_ / "absent.toml").string(), "--out", out.string()});
  EXPECT_EQ(r3.rc, 2);
  EXPECT_NE(r3.err.find("absent.toml"), std::string::npos) << r3.err;
  EXPECT_EQ(run({"simulate", kConical, "--init-weights", kConical, "--out", out.string()}).rc, 2);
  EXPECT_FALSE(fs::exists(out));
}

TEST_F(Cli, DivergedFlightExits3AndStillWritesItsFiles) {
  const fs::path out = dir_ / "out";
  const Result r = run({"simulate", kConical, "--set", "limits.torque_max=[1e-9, 1e-9, 1e-9]", "--set",
                        "initial_state.rates=[5.0, 0.0, 0.0]", "--out", out.string(), "--quiet"});
  ASSERT_EQ(r.rc, 3) << r.err;
  const json m = json::parse(slurp(out / "manifest.json"));
  EXPECT_EQ(m["status"], "diverged");
  const Table ts = read_table(out / "timeseries.csv");
  EXPECT_GT(ts.rows.size(), 0u);
  EXPECT_LT(ts.rows.size(), 6000u);
  for (const auto& [key, value] : read_metrics(out / "metrics.csv"))
    EXPECT_EQ(value, "nan") << key.first << " " << key.second;
}

TEST_F(Cli, ValidateGoodAndBadFiles) {
  const Result ok = run({"validate", kConical});
  EXPECT_EQ(ok.rc, 0) << ok.err;
  EXPECT_NE(ok.out.find("ok"), std::string::npos) << ok.out;
  const fs::path bad = write("bad.toml", "[trajectory]\ntype = \"circle\"\n");
  const Result b = run({"validate", bad.string()});
  EXPECT_EQ(b.rc, 2);
  EXPECT_NE(b.err.find(bad.string()), std::string::npos) << b.err;
  EXPECT_NE(b.err.find("trajectory.type"), std::string::npos) << b.err;
  EXPECT_NE(b.err.find("circle"), std::string::npos) << b.err;
  EXPECT_EQ(run({"validate", kConical, bad.string()}).rc, 2);  // any bad file fails the command
  EXPECT_EQ(run({"validate", kConical, "--set", "plant.mass=-1"}).rc, 2);
}

// The shipped folder validates as a whole (issue 15, item 8): paper.toml is recognised as a study
// configuration by its [study] table, and checked with its --quick values and its experiments.
TEST_F(Cli, ValidateTheShippedExperimentsFolderIncludingTheStudyConfiguration) {
  const std::string ex = std::string(QUADTUNE_SOURCE_DIR) + "/experiments/";
  const Result all =
      run({"validate", ex + "conical.toml", ex + "paper.toml", ex + "spiral.toml", ex + "square.toml"});
  EXPECT_EQ(all.rc, 0) << all.err;
  EXPECT_NE(all.out.find("paper.toml: ok (study configuration of 3 experiments, full and --quick)"),
            std::string::npos)
      << all.out;
  // A bad key of a study configuration is reported as one.
  write("s.toml", slurp(ex + "paper.toml") + "\n[quick.verify2]\n");
  const Result bad = run({"validate", (dir_ / "s.toml").string()});
  EXPECT_EQ(bad.rc, 2);
  EXPECT_NE(bad.err.find("verify2: found an unknown key"), std::string::npos) << bad.err;
  // Experiment overrides do not apply to it.
  const Result set = run({"validate", ex + "paper.toml", "--set", "plant.mass=1"});
  EXPECT_EQ(set.rc, 2);
  EXPECT_NE(set.err.find("apply to experiment files only"), std::string::npos) << set.err;
}

TEST_F(Cli, VersionUnknownOptionsAndMissingSubcommand) {
  const Result v = run({"--version"});
  EXPECT_EQ(v.rc, 0);
  EXPECT_NE((v.out + v.err).find("quadtune"), std::string::npos) << v.out << v.err;
  EXPECT_NE((v.out + v.err).find("0.1.0"), std::string::npos) << v.out << v.err;
  EXPECT_EQ(run({"simulate", kConical, "--bogus", "--out", (dir_ / "o").string()}).rc, 2);
  EXPECT_EQ(run({"--bogus"}).rc, 2);
  EXPECT_EQ(run({}).rc, 2);
  EXPECT_EQ(run({"fly", kConical}).rc, 2);
  EXPECT_EQ(run({"simulate", kConical, "--controller", "lqr", "--out", (dir_ / "o").string()}).rc, 2);
  EXPECT_EQ(run({"simulate", kConical, "--seed", "abc", "--out", (dir_ / "o").string()}).rc, 2);
  EXPECT_FALSE(fs::exists(dir_ / "o"));
}

TEST_F(Cli, FuzzyPidSmokeRun) {
  const fs::path out = dir_ / "fz";
  const Result r = run({"simulate", kConical, "--controller", "fuzzy_pid", "--set", "experiment.duration=5",
                        "--out", out.string(), "--quiet"});
  EXPECT_TRUE(r.rc == 0 || r.rc == 3) << "rc " << r.rc << ": " << r.err;
  ASSERT_TRUE(fs::exists(out / "manifest.json"));
  const json m = json::parse(slurp(out / "manifest.json"));
  EXPECT_EQ(m["controller"], "fuzzy_pid");
  const Table ts = read_table(out / "timeseries.csv");
  for (const auto& c : kTimeseriesColumns) EXPECT_TRUE(ts.col.count(c)) << c;
  if (r.rc == 0) {
    EXPECT_EQ(ts.rows.size(), 500u);
  }
}

TEST_F(Cli, FelSmokeRunWritesWeightsThatWarmStartAnotherRun) {
  const fs::path out = dir_ / "fel";
  const Result r = run({"simulate", kConical, "--controller", "fel", "--set", "experiment.duration=5",
                        "--out", out.string(), "--quiet"});
  EXPECT_TRUE(r.rc == 0 || r.rc == 3) << "rc " << r.rc << ": " << r.err;
  ASSERT_TRUE(fs::exists(out / "fel_weights.json")) << r.err;
  const json w = json::parse(slurp(out / "fel_weights.json"));
  ASSERT_TRUE(w.contains("weights"));
  for (const char* a : {"phi", "theta", "psi"}) {
    ASSERT_TRUE(w["weights"].contains(a)) << a;
    const int H = w["weights"][a]["hidden"];
    EXPECT_EQ(w["weights"][a]["w1"].size(), static_cast<std::size_t>(3 * H));
    EXPECT_EQ(w["weights"][a]["w2"].size(), static_cast<std::size_t>(H));
  }
  EXPECT_EQ(json::parse(slurp(out / "manifest.json"))["controller"], "fel");
  // Warm start from those weights.
  const fs::path out2 = dir_ / "fel2";
  const Result r2 =
      run({"simulate", kConical, "--controller", "fel", "--set", "experiment.duration=5", "--init-weights",
           (out / "fel_weights.json").string(), "--out", out2.string(), "--quiet"});
  EXPECT_TRUE(r2.rc == 0 || r2.rc == 3) << "rc " << r2.rc << ": " << r2.err;
  ASSERT_TRUE(fs::exists(out2 / "manifest.json"));
  const json m2 = json::parse(slurp(out2 / "manifest.json"));
  EXPECT_EQ(m2["config"]["attitude"]["fel"]["initial_weights"]["file"], (out / "fel_weights.json").string());
  EXPECT_EQ(m2["config"]["attitude"]["fel"]["initial_weights"]["sha256"].get<std::string>().size(), 64u);
  // The warm start is part of the configuration: its hash differs from the random-init run's.
  const json m1 = json::parse(slurp(out / "manifest.json"));
  EXPECT_NE(m1["config_sha256"], m2["config_sha256"]);
  // A weights file that is not JSON is bad input.
  const fs::path junk = write("junk.json", "{not json");
  EXPECT_EQ(run({"simulate", kConical, "--controller", "fel", "--init-weights", junk.string(), "--out",
                 (dir_ / "j").string()})
                .rc,
            2);
  EXPECT_FALSE(fs::exists(dir_ / "j"));
}

TEST_F(Cli, EveryShippedExperimentSmokeRuns) {
  int n = 0;
  for (const auto& e : fs::directory_iterator(kExperiments)) {
    if (e.path().extension() != ".toml" || e.path().filename() == "paper.toml")
      continue;  // paper.toml: the reproduce study's configuration (tests/test_reproduce.cpp)
    ++n;
    SCOPED_TRACE(e.path().string());
    const fs::path out = dir_ / e.path().stem();
    const Result r = run(
        {"simulate", e.path().string(), "--set", "experiment.duration=2", "--out", out.string(), "--quiet"});
    EXPECT_EQ(r.rc, 0) << r.err;
    const Table ts = read_table(out / "timeseries.csv");
    EXPECT_EQ(ts.rows.size(), 200u);
    EXPECT_TRUE(fs::exists(out / "metrics.csv"));
    ASSERT_TRUE(fs::exists(out / "manifest.json"));
    EXPECT_EQ(json::parse(slurp(out / "manifest.json"))["status"], "ok");
  }
  EXPECT_GE(n, 3);  // conical, square, spiral
}

// Regressions from the review of the first version.
TEST_F(Cli, NegativeSeedIsBadInputNamingTheOption) {
  const Result r = run({"simulate", kConical, "--seed", "-3", "--out", (dir_ / "o").string()});
  EXPECT_EQ(r.rc, 2);
  EXPECT_NE(r.err.find("--seed"), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(dir_ / "o"));
}

TEST_F(Cli, BadWeightsFilesAreBadInput) {
  fs::create_directories(dir_ / "adir");
  EXPECT_EQ(run({"simulate", kConical, "--controller", "fel", "--init-weights", (dir_ / "adir").string(),
                 "--out", (dir_ / "o").string()})
                .rc,
            2);
  const fs::path big = write("big.json", "{\"phi\": {\"hidden\": 1e999}}");
  EXPECT_EQ(run({"simulate", kConical, "--controller", "fel", "--init-weights", big.string(), "--out",
                 (dir_ / "o").string()})
                .rc,
            2);
  const fs::path huge = write(
      "huge.json", "{\"phi\": {\"hidden\": 4000000000, \"w1\": [], \"b1\": [], \"w2\": [], \"b2\": 0}}");
  const Result r = run({"simulate", kConical, "--controller", "fel", "--init-weights", huge.string(), "--out",
                        (dir_ / "o").string()});
  EXPECT_EQ(r.rc, 2);
  EXPECT_NE(r.err.find("4000000000"), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(dir_ / "o"));
}

TEST_F(Cli, ReusedOutputDirectoryKeepsNoStaleWeights) {
  const fs::path out = dir_ / "o";
  ASSERT_EQ(run({"simulate", kConical, "--controller", "fel", "--set", "experiment.duration=1", "--out",
                 out.string(), "--quiet"})
                .rc,
            0);
  ASSERT_TRUE(fs::exists(out / "fel_weights.json"));
  ASSERT_EQ(run({"simulate", kConical, "--controller", "pid", "--set", "experiment.duration=1", "--out",
                 out.string(), "--quiet"})
                .rc,
            0);
  EXPECT_FALSE(fs::exists(out / "fel_weights.json"));
}

}  // namespace

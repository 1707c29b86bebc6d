// The paper study (experiments/study/reproduce.h): the averaged tables' joint paired bootstrap against
// hand-computed values and its coverage, paper.toml's validation, and `reproduce --quick` end to
// end: every file of docs/outputs.md ("reproduce") exists, every figure shows data, the tables
// have their rows with finite numbers, the bytes do not depend on --threads, bad input is exit 2,
// SIGINT is exit 130 and leaves the previous result intact.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <csignal>
#include <cstdint>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <set>
#include <sstream>
#include <thread>

#include <sys/wait.h>
#include <unistd.h>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#ifdef QUADTUNE_HAVE_ZLIB
#include <zlib.h>
#endif

#include "experiments/io/output_folder.h"
#include "experiments/study/reproduce.h"
#include "sim/rng.h"

#include "tests/support.h"

namespace quadtune {
namespace {

namespace fs = std::filesystem;
using namespace quadtune::test_support;
const fs::path kSource = QUADTUNE_SOURCE_DIR;
const fs::path kPaperToml = kSource / "experiments" / "paper.toml";

std::vector<std::vector<std::string>> read_csv(const fs::path& p) {
  std::vector<std::vector<std::string>> rows;
  std::istringstream in(slurp(p));
  std::string line;
  while (std::getline(in, line)) rows.push_back(line.empty() ? std::vector<std::string>{""} : split(line));
  return rows;
}

using CmdResult = CommandResult;
CmdResult run(const std::string& args) {
  return run_shell(std::string(QUADTUNE_BIN) + " " + args,
                   fs::temp_directory_path() / ("qt_repro_out_" + std::to_string(::getpid())));
}

fs::path temp_dir(const std::string& name) {
  const fs::path d = fs::temp_directory_path() / ("qt_repro_" + std::to_string(::getpid()) + "_" + name);
  fs::remove_all(d);
  fs::create_directories(d);
  return d;
}

// --- The joint paired bootstrap -----------------------------------------------------------

PairedStratum stratum(const std::vector<double>& b, const std::vector<double>& c) { return {b, c}; }

TEST(AveragedImprovement, IsTheMeanOverStrataOfTheRatioOfSumsWithADegenerateIntervalWhenEveryRatioIsEqual) {
  // Stratum 1: candidate = 0.5 baseline (+50 %); stratum 2: candidate = 0.8 baseline (+20 %).
  const std::vector<PairedStratum> s = {stratum({1, 2, 3, 4}, {0.5, 1, 1.5, 2}),
                                        stratum({2, 4, 6}, {1.6, 3.2, 4.8})};
  const auto r = averaged_improvement(s, 1, 0.95, 500, 7);
  ASSERT_EQ(r.size(), 1u);
  EXPECT_EQ(r[0].n_pairs, 7);
  EXPECT_NEAR(r[0].improvement_pct, 35.0, 1e-12);
  // Every resample of a stratum keeps its ratio: the interval is the point.
  EXPECT_NEAR(r[0].ci_low, 35.0, 1e-9);
  EXPECT_NEAR(r[0].ci_high, 35.0, 1e-9);
}

TEST(AveragedImprovement, HandComputedRatioOfSumsNotMeanOfRatios) {
  // One stratum: sum b = 10, sum c = 6 -> 40 % (the mean of the per-pair ratios would be 25 %).
  const std::vector<PairedStratum> s = {stratum({1, 9}, {1, 5})};
  const auto r = averaged_improvement(s, 1, 0.95, 200, 1);
  EXPECT_NEAR(r[0].improvement_pct, 40.0, 1e-12);
  EXPECT_LE(r[0].ci_low, r[0].ci_high);
}

TEST(AveragedImprovement, CellsAreResampledJointlyAndDeterministically) {
  // Two cells, the second a copy of the first: the same draws give the same replicates.
  Rng rng(3);
  std::vector<double> b, c;
  for (int i = 0; i < 40; ++i) {
    const double x = rng.uniform(1, 2), y = x * rng.uniform(0.5, 1.0);
    b.insert(b.end(), {x, x});
    c.insert(c.end(), {y, y});
  }
  const std::vector<PairedStratum> s = {{b, c}};
  const auto r1 = averaged_improvement(s, 2, 0.95, 1000, 11);
  const auto r2 = averaged_improvement(s, 2, 0.95, 1000, 11);
  const auto r3 = averaged_improvement(s, 2, 0.95, 1000, 12);
  EXPECT_EQ(r1[0].ci_low, r1[1].ci_low);
  EXPECT_EQ(r1[0].ci_high, r1[1].ci_high);
  EXPECT_EQ(r1[0].ci_low, r2[0].ci_low);
  EXPECT_NE(r1[0].ci_low, r3[0].ci_low);
  EXPECT_LT(r1[0].ci_low, r1[0].improvement_pct);
  EXPECT_GT(r1[0].ci_high, r1[0].improvement_pct);
}

TEST(AveragedImprovement, TooFewPairsGiveNaNNotAnError) {
  const std::vector<PairedStratum> one = {stratum({1, 2}, {1, 1}), stratum({3}, {2})};
  const auto r = averaged_improvement(one, 1, 0.95, 200, 1);
  EXPECT_TRUE(std::isfinite(r[0].improvement_pct));
  EXPECT_TRUE(std::isnan(r[0].ci_low));
  const std::vector<PairedStratum> none = {stratum({1, 2}, {1, 1}), stratum({}, {})};
  EXPECT_TRUE(std::isnan(averaged_improvement(none, 1, 0.95, 200, 1)[0].improvement_pct));
  EXPECT_THROW(averaged_improvement(one, 1, 1.5, 200, 1), std::invalid_argument);
  EXPECT_THROW(averaged_improvement({{stratum({1, 2}, {1})}}, 1, 0.95, 200, 1), std::invalid_argument);
}

TEST(AveragedImprovement, CoversTheTrueAverageImprovementAtAboutTheNominalRate) {
  // b ~ U(1, 2), c = b r with r ~ U(lo_t, lo_t + 0.4) independent of b: stratum t's true ratio
  // of means is E[r] = lo_t + 0.2. Strata 0.4 and 0.7: improvements 40 % and 10 %, average 25 %.
  Rng rng(20240101);
  int covered = 0;
  const int trials = 300;
  for (int k = 0; k < trials; ++k) {
    std::vector<PairedStratum> s(2);
    for (int t = 0; t < 2; ++t) {
      const double lo = t == 0 ? 0.4 : 0.7;
      for (int i = 0; i < 40; ++i) {
        const double x = rng.uniform(1, 2);
        s[t].baseline.push_back(x);
        s[t].candidate.push_back(x * rng.uniform(lo, lo + 0.4));
      }
    }
    const auto r = averaged_improvement(s, 1, 0.95, 400, static_cast<std::uint64_t>(k) + 1);
    covered += r[0].ci_low <= 25.0 && 25.0 <= r[0].ci_high;
  }
  // Binomial(300, 0.95): 95 % of outcomes within about +-3.8 points; percentile intervals
  // undercover slightly at n = 40.
  EXPECT_GE(covered, static_cast<int>(0.89 * trials));
  EXPECT_LE(covered, static_cast<int>(0.99 * trials));
}

// --- paper.toml ------------------------------------------------------------------------------

TEST(StudyConfig, TheShippedFileLoadsAndQuickReplacesOnlyWhatItNames) {
  const StudyConfig full = load_study_config(kPaperToml, false);
  const StudyConfig quick = load_study_config(kPaperToml, true);
  EXPECT_GE(full.verify.runs, 100);  // issue 9: at least 100 held-out runs per controller and trajectory
  EXPECT_EQ(full.study.experiments.size(), 3u);
  EXPECT_LT(quick.tune.budget, full.tune.budget);
  EXPECT_LT(quick.verify.runs, full.verify.runs);
  EXPECT_EQ(quick.tune.algorithm, full.tune.algorithm);  // not in [quick.tune]
  EXPECT_EQ(quick.verify.seed, full.verify.seed);
  EXPECT_EQ(quick.study.experiments, full.study.experiments);  // the same trajectories
  EXPECT_DOUBLE_EQ(full.table1.pct[2][6], -238.9);             // paper Table 1, yaw IAC
  EXPECT_DOUBLE_EQ(full.table2.pct[0][4], -6.3);               // paper Table 2, roll ITAE
  EXPECT_TRUE(quick.quick);
  EXPECT_FALSE(full.quick);
}

TEST(StudyConfig, UnknownKeysAndBadValuesNameTheFileLineKeyAndWhatIsExpected) {
  const fs::path d = temp_dir("config");
  const std::string base = slurp(kPaperToml);
  auto expect_error = [&](const std::string& text, const std::string& needle) {
    const fs::path f = d / "paper.toml";
    std::ofstream(f) << text;
    try {
      load_study_config(f, false);
      ADD_FAILURE() << "no error for: " << needle;
    } catch (const ConfigError& e) {
      EXPECT_NE(std::string(e.what()).find(needle), std::string::npos) << e.what();
    }
  };
  expect_error(base + "\n[tune2]\nx = 1\n", "paper.toml:");
  expect_error(base + "\n[tune2]\nx = 1\n", "tune2: found an unknown key");
  std::string bad = base;
  bad.replace(bad.find("runs = 100"), 10, "runs = 1");
  expect_error(bad, "verify.runs: found 1, expected an integer in [2,");
  bad = base;
  bad.replace(bad.find("budget = 200"), 12, "budget = \"many\"");
  expect_error(bad, "tune.budget: found string \"many\", expected an integer");
  bad = base;
  bad.replace(bad.find("yaw = [86.2"), 11, "yaw = [86.2, 1");
  expect_error(bad, "paper.table1.yaw: found an array of 8, expected an array of 7");
  bad = base;
  bad.replace(bad.find("[quick.verify]\n"), 15, "[quick.verify]\nrunz = 3\n");
  expect_error(bad, "quick.verify.runz: found an unknown key");
  expect_error("[study]\nexperiments = [\"conical.toml\"]\n", "paper.table1");
  fs::remove_all(d);
}

// --- reproduce --quick end to end --------------------------------------------------------------

bool all_finite(const std::vector<std::string>& row, std::size_t first, std::size_t last) {
  for (std::size_t i = first; i <= last; ++i) {
    const double v = std::strtod(row[i].c_str(), nullptr);
    if (!std::isfinite(v) || row[i].empty()) return false;
  }
  return true;
}

// One quick study per thread count, shared by the checks below: ctest runs every TEST in its own
// process, so the checks are one TEST (a study takes tens of seconds).
struct QuickRuns {
  fs::path dir;
  CmdResult r1;  // the shipped quick study into dir/t1
  double seconds = 0.0;
};

void check_files(const QuickRuns& q) {
  const fs::path o = q.dir / "t1";
  for (const char* f :
       {"README.md", "manifest.json", "table1.csv", "table1.md", "table2.csv", "table2.md",
        "table1_by_trajectory.csv", "table1_by_trajectory.md", "table2_by_trajectory.csv",
        "table2_by_trajectory.md", "conditions.csv", "conditions_by_trajectory.csv", "conditions.md",
        "tuning/position/history.csv", "tuning/position/best.toml", "table3.csv", "table3.md"})
    EXPECT_TRUE(fs::is_regular_file(o / f)) << f;
  for (const char* t : {"conical", "square", "spiral"}) {
    for (const char* f : {"runs.csv", "summary.csv", "comparison.csv"})
      EXPECT_TRUE(fs::is_regular_file(o / "verify" / t / f)) << t << "/" << f;
    for (const char* c : {"pid", "fuzzy_pid", "fel"})
      for (const char* f : {"history.csv", "best.toml", "report.md", "params.toml"})
        EXPECT_TRUE(fs::is_regular_file(o / "tuning" / t / c / f)) << t << "/" << c << "/" << f;
  }
  // The manifest vouches for every file it lists, and every file is listed.
  const auto m = nlohmann::json::parse(slurp(o / "manifest.json"));
  std::set<std::string> listed;
  for (const auto& f : m["outputs"]) listed.insert(f.get<std::string>());
  for (const auto& e : fs::recursive_directory_iterator(o)) {
    if (!e.is_regular_file()) continue;
    const std::string rel = fs::relative(e.path(), o).string();
    EXPECT_TRUE(listed.count(rel)) << rel << " is not in the manifest";
    if (rel != "manifest.json") {
      EXPECT_EQ(m["sha256"][rel].get<std::string>(), file_sha256(e.path())) << rel;
    }
  }
  EXPECT_TRUE(m["reproduce"]["quick"].get<bool>());
  EXPECT_TRUE(m["reproduce"]["figure_errors"].empty()) << m["reproduce"]["figure_errors"].dump();
  EXPECT_FALSE(m["reproduce"]["seeds"]["run_seeds"].empty());
  EXPECT_TRUE(m["wall_seconds"].contains("tuning"));
  EXPECT_EQ(m["tool"]["name"], "quadtune");
  // No held-out run flies a training seed.
  std::set<std::int64_t> training;
  for (const auto& s : m["reproduce"]["seeds"]["training"]) training.insert(s.get<std::int64_t>());
  for (const auto& s : m["reproduce"]["seeds"]["run_seeds"])
    EXPECT_FALSE(training.count(s.get<std::int64_t>()));
  std::cout << "reproduce --quick --threads 1: " << q.seconds << " s\n";
}

#ifdef QUADTUNE_HAVE_ZLIB
// How many pixel columns of a PNG (8-bit RGB or RGBA, not interlaced, as gnuplot's pngcairo
// writes) hold a saturated pixel (max - min channel > 60): curves and bars in the controllers'
// and metrics' colours. Axes, grid and text are grey or black; a frame without data has colour
// only in its key samples (about 40 columns at the right). -1 if the file is not such a PNG.
long coloured_columns(const fs::path& p) {
  const std::string d = slurp(p);
  if (d.size() < 8 || d.compare(1, 3, "PNG") != 0) return -1;
  auto u32 = [&](std::size_t i) {
    return (static_cast<std::uint32_t>(static_cast<unsigned char>(d[i])) << 24) |
           (static_cast<std::uint32_t>(static_cast<unsigned char>(d[i + 1])) << 16) |
           (static_cast<std::uint32_t>(static_cast<unsigned char>(d[i + 2])) << 8) |
           static_cast<std::uint32_t>(static_cast<unsigned char>(d[i + 3]));
  };
  std::uint32_t w = 0, h = 0;
  int bpp = 0;
  std::string idat;
  for (std::size_t i = 8; i + 8 <= d.size();) {
    const std::uint32_t len = u32(i);
    const std::string type = d.substr(i + 4, 4);
    if (type == "IHDR") {
      w = u32(i + 8);
      h = u32(i + 12);
      const int depth = static_cast<unsigned char>(d[i + 16]), colour = static_cast<unsigned char>(d[i + 17]);
      const int interlace = static_cast<unsigned char>(d[i + 20]);
      if (depth != 8 || interlace != 0 || (colour != 2 && colour != 6)) return -1;
      bpp = colour == 2 ? 3 : 4;
    } else if (type == "IDAT") {
      idat += d.substr(i + 8, len);
    }
    i += 12 + len;
  }
  const std::size_t stride = static_cast<std::size_t>(w) * static_cast<std::size_t>(bpp);
  std::vector<unsigned char> raw((stride + 1) * h);
  uLongf n = static_cast<uLongf>(raw.size());
  if (uncompress(raw.data(), &n, reinterpret_cast<const Bytef*>(idat.data()),
                 static_cast<uLong>(idat.size())) != Z_OK ||
      n != raw.size())
    return -1;
  std::vector<unsigned char> prev(stride, 0), row(stride);
  std::vector<bool> coloured(w, false);
  for (std::uint32_t y = 0; y < h; ++y) {
    const unsigned char* in = raw.data() + y * (stride + 1);
    const int filter = in[0];
    for (std::size_t x = 0; x < stride; ++x) {
      const int a = x >= static_cast<std::size_t>(bpp) ? row[x - static_cast<std::size_t>(bpp)] : 0,
                b = prev[x];
      const int c = x >= static_cast<std::size_t>(bpp) ? prev[x - static_cast<std::size_t>(bpp)] : 0;
      int pr = 0;
      switch (filter) {
        case 1: pr = a; break;
        case 2: pr = b; break;
        case 3: pr = (a + b) / 2; break;
        case 4: {
          const int pa = std::abs(b - c), pb = std::abs(a - c), pc = std::abs(a + b - 2 * c);
          pr = (pa <= pb && pa <= pc) ? a : (pb <= pc ? b : c);
          break;
        }
        default: break;
      }
      row[x] = static_cast<unsigned char>((in[1 + x] + pr) & 255);
    }
    for (std::uint32_t x = 0; x < w; ++x) {
      const unsigned char* px = row.data() + static_cast<std::size_t>(x) * static_cast<std::size_t>(bpp);
      const int hi = std::max({px[0], px[1], px[2]}), lo = std::min({px[0], px[1], px[2]});
      if (hi - lo > 60) coloured[x] = true;
    }
    std::swap(prev, row);
  }
  return static_cast<long>(std::count(coloured.begin(), coloured.end(), true));
}
#endif

void check_figures(const QuickRuns& q) {
  const fs::path o = q.dir / "t1";
  std::vector<fs::path> figs;
  for (const char* t : {"conical", "square", "spiral"})
    for (const char* f : {"path3d", "positions", "position_errors", "angles", "attitude_errors", "controls",
                          "metrics", "cumulative_iac"})
      figs.push_back(o / "figures" / (std::string(t) + "_" + f + ".png"));
  for (const char* f : {"noise_std", "pid_gain_scale", "fel_learning_rate_scale", "retuned_noise_std",
                        "shipped_pid_gain_scale"})
    figs.push_back(o / ("conditions_" + std::string(f) + ".png"));
  figs.push_back(o / "tuning" / "conical" / "fel" / "convergence.png");
  for (const auto& f : figs) {
    ASSERT_TRUE(fs::is_regular_file(f)) << f;
    EXPECT_EQ(slurp(f).substr(1, 3), "PNG") << f;
#ifdef QUADTUNE_HAVE_ZLIB
    // A frame without data: about 40 coloured columns (its key); with data: 400-840 of 1000.
    EXPECT_GT(coloured_columns(f), 200) << f;
#else
    EXPECT_GT(fs::file_size(f), 30000u) << f;  // weaker without zlib: an empty 3-panel frame is about 35 kB
#endif
  }
}

void check_tables(const QuickRuns& q) {
  const fs::path o = q.dir / "t1";
  const StudyConfig c = load_study_config(kPaperToml, true);
  for (const auto& [file, paper] : {std::pair{"table1.csv", c.table1}, std::pair{"table2.csv", c.table2}}) {
    const auto rows = read_csv(o / file);
    ASSERT_EQ(rows.size(), 22u) << file;
    EXPECT_EQ(rows[0], (std::vector<std::string>{"channel", "metric", "improvement_pct", "ci_low", "ci_high",
                                                 "paper_pct", "paper_inside_ci"}));
    const char* ch[] = {"roll", "pitch", "yaw"};
    const char* mt[] = {"RMSE", "MAE", "IAE", "ISE", "ITAE", "ITSE", "IAC"};
    for (int i = 0; i < 21; ++i) {
      const auto& r = rows[static_cast<std::size_t>(i + 1)];
      ASSERT_EQ(r.size(), 7u);
      EXPECT_EQ(r[0], ch[i / 7]);
      EXPECT_EQ(r[1], mt[i % 7]);
      EXPECT_TRUE(all_finite(r, 2, 5)) << file << " row " << i;
      const double v = std::stod(r[2]), lo = std::stod(r[3]), hi = std::stod(r[4]), p = std::stod(r[5]);
      EXPECT_LE(lo, v);
      EXPECT_LE(v, hi);
      EXPECT_DOUBLE_EQ(p, paper.pct[static_cast<std::size_t>(i / 7)][static_cast<std::size_t>(i % 7)]);
      EXPECT_EQ(r[6], (lo <= p && p <= hi) ? "true" : "false");
    }
  }
  const auto by = read_csv(o / "table1_by_trajectory.csv");
  EXPECT_EQ(by.size(), 1u + 3 * 21);
  EXPECT_EQ(by[0][0], "trajectory");
  // conditions.csv: 21 rows per level flown, finite improvements.
  const auto cond = read_csv(o / "conditions.csv");
  ASSERT_GE(cond.size(), 2u);
  EXPECT_EQ(std::vector<std::string>(cond[0].begin(), cond[0].begin() + 8),
            (std::vector<std::string>{"factor", "level", "channel", "metric", "n_pairs", "improvement_pct",
                                      "ci_low", "ci_high"}));
  std::set<std::string> factors;
  std::size_t levels = 0;
  for (const auto& l :
       {c.conditions.noise_levels, c.conditions.learning_rate_multipliers, c.conditions.retune_noise_levels})
    levels += l.size();
  const auto m = nlohmann::json::parse(slurp(o / "manifest.json"));
  const auto& not_flown = m["reproduce"]["conditions"]["not_flown"];
  levels += c.conditions.gain_scales.size() -
            (not_flown.contains("pid_gain_scale") ? not_flown["pid_gain_scale"].size() : 0);
  levels += c.conditions.shipped_gain_scales.size() -
            (not_flown.contains("shipped_pid_gain_scale") ? not_flown["shipped_pid_gain_scale"].size() : 0);
  // (f)-(k): every level twice (fel_arm tuned, learning).
  const auto& k = c.conditions;
  levels +=
      2 * (k.actuator_lags.size() + k.inertia_factors.size() + k.disturbance_units.size() +
           2 * k.prior_flight_counts.size() + k.derivative_sources.size() * k.derivative_noise_levels.size());
  EXPECT_EQ(cond.size(), 1 + 21 * levels);
  EXPECT_EQ(cond[0].back(), "fel_arm");
  // An averaged improvement is finite when every trajectory has at least 2 pairs (a trajectory
  // whose runs all fail, e.g. below divergence.min_altitude at a halved PID gain, makes it nan;
  // reproduce.h); per FEL arm (the last column), since both arms share factor and level.
  const auto by_t = read_csv(o / "conditions_by_trajectory.csv");
  ASSERT_GE(by_t.size(), 2u);
  EXPECT_EQ(by_t[0].back(), "fel_arm");
  std::map<std::string, long> min_pairs;  // factor,level,channel,metric,arm -> fewest pairs of a trajectory
  for (std::size_t i = 1; i < by_t.size(); ++i) {
    const auto& r = by_t[i];
    const std::string key = r[0] + "," + r[1] + "," + r[3] + "," + r[4] + "," + r.back();
    const long n = std::stol(r[5]);
    min_pairs[key] = min_pairs.count(key) ? std::min(min_pairs[key], n) : n;
  }
  std::map<std::string, std::set<std::string>> arms;
  for (std::size_t i = 1; i < cond.size(); ++i) {
    factors.insert(cond[i][0]);
    arms[cond[i][0]].insert(cond[i].back());
    if (min_pairs.at(cond[i][0] + "," + cond[i][1] + "," + cond[i][2] + "," + cond[i][3] + "," +
                     cond[i].back()) >= 2) {
      EXPECT_TRUE(all_finite(cond[i], 5, 7)) << "conditions.csv row " << i;
    }
  }
  EXPECT_EQ(factors, (std::set<std::string>{"noise_std", "pid_gain_scale", "fel_learning_rate_scale",
                                            "retuned_noise_std", "shipped_pid_gain_scale", "actuator_lag",
                                            "inertia_factor", "disturbance_unit", "prior_flights_on",
                                            "prior_flights_frozen", "derivative_source"}));
  EXPECT_EQ(arms["noise_std"], (std::set<std::string>{"tuned"}));
  for (const char* f : {"actuator_lag", "inertia_factor", "disturbance_unit", "prior_flights_on",
                        "prior_flights_frozen", "derivative_source"})
    EXPECT_EQ(arms[f], (std::set<std::string>{"tuned", "learning"})) << f;
  // Table 3: the fuzzy PID against the PID, 21 cells with intervals around the estimate.
  const auto t3 = read_csv(o / "table3.csv");
  ASSERT_EQ(t3.size(), 22u);
  EXPECT_EQ(t3[0], (std::vector<std::string>{"channel", "metric", "improvement_pct", "ci_low", "ci_high"}));
  for (std::size_t i = 1; i < t3.size(); ++i) {
    ASSERT_EQ(t3[i].size(), 5u);
    EXPECT_TRUE(all_finite(t3[i], 2, 4)) << "table3.csv row " << i;
    EXPECT_LE(std::stod(t3[i][3]), std::stod(t3[i][2]));
    EXPECT_LE(std::stod(t3[i][2]), std::stod(t3[i][4]));
  }
  // The README shows Table 1 and the conditions' findings.
  const std::string readme = slurp(o / "README.md");
  for (const char* s :
       {"Table 1", "Table 2", "When does FEL win", "reproduced in sign and size",
        "Values the paper leaves open", "Quick mode", "Table 3", "Where the fuzzy PID's search started",
        "Position channels", "Per trajectory (RMSE", "learning FEL", "Tuned values at the edge of their box"})
    EXPECT_NE(readme.find(s), std::string::npos) << s;
  // A line per tuning stage in the box-edge list, each naming its keys at a bound or "none".
  const std::string edges = readme.substr(readme.find("Tuned values at the edge of their box"));
  for (const char* stage : {"- position (", "- conical pid: ", "- conical fuzzy_pid: ", "- conical fel: "})
    EXPECT_NE(edges.find(stage), std::string::npos) << stage;
}

void check_threads_do_not_matter(const QuickRuns& q) {
  const fs::path a = q.dir / "s1", b = q.dir / "s2";
  long compared = 0;
  for (const auto& e : fs::recursive_directory_iterator(a)) {
    const std::string rel = fs::relative(e.path(), a).string();
    const std::string ext = e.path().extension().string();
    // Every table and CSV, the override files and the README; not the tuning stages' report.md
    // (they state wall times) or the figures.
    const bool text = ext == ".csv" || ext == ".toml" || (ext == ".md" && e.path().filename() != "report.md");
    if (!e.is_regular_file() || !text) continue;
    ASSERT_TRUE(fs::exists(b / rel)) << rel;
    EXPECT_EQ(slurp(e.path()), slurp(b / rel)) << rel;
    ++compared;
  }
  EXPECT_GT(compared, 50);
}

void check_bad_input_and_sigint(const QuickRuns& q) {
  const fs::path d = temp_dir("bad");
  std::ofstream(d / "paper.toml") << slurp(kPaperToml) << "\n[verify2]\n";
  const CmdResult bad =
      run("reproduce --quick --config " + (d / "paper.toml").string() + " --out " + (d / "out").string());
  EXPECT_EQ(bad.rc, 2);
  EXPECT_NE(bad.err.find("verify2: found an unknown key"), std::string::npos) << bad.err;
  EXPECT_FALSE(fs::exists(d / "out"));
  // SIGINT in the middle of a run into t1: exit 130, t1 still holds the complete first result.
  const fs::path o = q.dir / "t1";
  const std::string before = slurp(o / "manifest.json");
  const pid_t pid = ::fork();
  if (pid == 0) {
    const std::string cfg = kPaperToml.string(), out = o.string();
    ::execl(QUADTUNE_BIN, QUADTUNE_BIN, "reproduce", "--quick", "--quiet", "--config", cfg.c_str(), "--out",
            out.c_str(), "--threads", "1", static_cast<char*>(nullptr));
    ::_exit(127);
  }
  std::this_thread::sleep_for(std::chrono::milliseconds(3000));
  ::kill(pid, SIGINT);
  int st = 0;
  ::waitpid(pid, &st, 0);
  ASSERT_TRUE(WIFEXITED(st));
  EXPECT_EQ(WEXITSTATUS(st), 130);
  EXPECT_EQ(slurp(o / "manifest.json"), before);
  for (const auto& e : fs::directory_iterator(q.dir))
    EXPECT_EQ(e.path().filename().string().find(".t1.staging"), std::string::npos) << e.path();
  fs::remove_all(d);
}

TEST(QuickStudy, WritesEveryFileFiguresWithDataTablesWithTheirRowsTheSameBytesForAnyThreadsAndStopsCleanly) {
  QuickRuns q;
  q.dir = temp_dir("quick");
  // The shipped study. Under the sanitizers (every flight about 5x slower) its three trajectories
  // fly 33 s instead of 60 s -- past the first disturbance windows (pitch and yaw 20-23.1 s, z
  // 30-32.1 s) -- through files that extend the shipped ones: every stage, table and figure as in
  // Release at about half the cost (the run was a fifth of the sanitizer pass's test time).
  fs::path config = kPaperToml;
#ifdef QUADTUNE_SANITIZED_BUILD
  for (const char* t : {"conical", "square", "spiral"})
    std::ofstream(q.dir / (std::string(t) + ".toml"))
        << "extends = \"" << (kSource / "experiments" / (std::string(t) + ".toml")).string()
        << "\"\n[experiment]\nduration = 33.0\n";
  config = q.dir / "paper.toml";
  std::ofstream(config) << slurp(kPaperToml);
#endif
  const auto t0 = std::chrono::steady_clock::now();
  q.r1 = run("reproduce --quick --quiet --config " + config.string() + " --out " + (q.dir / "t1").string() +
             " --threads 1");
  q.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  ASSERT_EQ(q.r1.rc, 0) << q.r1.err;
  // The thread counts compared on the shipped study flown on one 2-s trajectory (short_study):
  // every stage, condition and table of the study, at a fifth of the cost of a second full run.
  std::ofstream(q.dir / "short_study.toml") << short_study(q.dir);
  const std::string short_common =
      "reproduce --quick --quiet --config " + (q.dir / "short_study.toml").string() + " --out ";
  for (const char* threads : {"1", "2"}) {
    const CmdResult r =
        run(short_common + (q.dir / (std::string("s") + threads)).string() + " --threads " + threads);
    ASSERT_EQ(r.rc, 0) << r.err;
  }
  {
    SCOPED_TRACE("files and manifest");
    check_files(q);
  }
  {
    SCOPED_TRACE("figures");
    check_figures(q);
  }
  {
    SCOPED_TRACE("tables");
    check_tables(q);
  }
  {
    SCOPED_TRACE("--threads 1 and 2");
    check_threads_do_not_matter(q);
  }
  {
    SCOPED_TRACE("bad input, SIGINT");
    check_bad_input_and_sigint(q);
  }
  fs::remove_all(q.dir);
}

}  // namespace
}  // namespace quadtune

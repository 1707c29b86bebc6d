#include "experiments/study/reproduce.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <map>
#include <set>
#include <sstream>
#include <thread>

#include <omp.h>
#include <toml++/toml.h>

#include "experiments/workflows/settings.h"
#include "experiments/io/output.h"
#include "experiments/io/output_folder.h"
#include "experiments/study/paper_figures.h"
#include "experiments/io/plot.h"
#include "experiments/io/provenance.h"
#include "experiments/io/toml_section.h"
#include "experiments/workflows/tune_run.h"
#include "experiments/workflows/verify_run.h"
#include "sim/keys.h"
#include "sim/rng.h"
#include "tuning/search.h"
#include "verification/statistics.h"
#include "verification/summary.h"

namespace quadtune {
namespace fs = std::filesystem;
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr std::array<const char*, 3> kTableChannels = {"roll", "pitch", "yaw"};  // phi, theta, psi
constexpr std::array<int, 3> kAttitudeChannels = {kChPhi, kChTheta, kChPsi};
constexpr std::size_t kCells = 21;  // 3 attitude channels x 7 metrics, cell = channel * 7 + metric
constexpr int kErrorMetrics = 6;    // RMSE .. ITSE; IAC (index 6) is the control effort

std::string num(double v) { return number_text(v); }

// "+12.3", "-4.0", "nan"; below 0.05 in size three decimals, so that a small change does not
// print as zero ("-0.003").
std::string pct(double v, int decimals = 1) {
  if (!std::isfinite(v)) return "nan";
  char b[48];
  std::snprintf(b, sizeof b, "%+.*f", std::abs(v) < 0.05 ? 3 : decimals, v);
  return b;
}
std::string interval(double lo, double hi) { return "[" + pct(lo) + ", " + pct(hi) + "]"; }
std::string g4(double v) {
  if (!std::isfinite(v)) return "nan";
  char b[48];
  std::snprintf(b, sizeof b, "%.4g", v);
  return b;
}

std::string ctrl(ControllerKind k) { return std::string(to_string(k)); }

// ---------------------------------------------------------------------------------------------
// paper.toml

// paper.toml is read like an experiment file (experiments/toml_section.h): unknown keys and bad
// values are "file:line: key: found X, expected Y".
using toml_section::Section;

const auto kPositive = [](double v) { return v > 0.0; };
const auto kNonNegative = [](double v) { return v >= 0.0; };
const auto kAny = [](double) { return true; };
constexpr long kMaxCount = 1000000;
// The study's verify tables: at most the campaign's bounds (verification/campaign.h); at least 2
// runs, because every table cell is a mean with an interval.
constexpr long kMinStudyRuns = 2;
constexpr long kMaxSeed = 4000000000000000000L;

StudySettings read_study(Section r, StudySettings d, const fs::path& dir, bool allow_files) {
  if (allow_files) {
    std::vector<std::string> files;
    for (const auto& p : d.experiments) files.push_back(p.string());
    files = r.texts("experiments", files);
    d.experiments.clear();
    for (const auto& f : files) d.experiments.push_back(dir / f);
    d.position_experiment = dir / r.text("position_experiment", d.position_experiment.string());
  }
  d.confidence = r.number("confidence", d.confidence, {[](double v) { return v > 0.0 && v < 1.0; }, "a number in (0, 1)"});
  d.bootstrap_resamples = static_cast<int>(r.integer("bootstrap_resamples", d.bootstrap_resamples, 100, 1000000));
  d.bootstrap_seed = static_cast<std::uint64_t>(r.integer("bootstrap_seed", static_cast<long>(d.bootstrap_seed), 0, kMaxSeed));
  d.figure_run = r.integer("figure_run", d.figure_run, 0, kMaxCount);
  d.keep_timeseries = r.boolean("keep_timeseries", d.keep_timeseries);
  r.finish();
  return d;
}

StudyTuneSettings read_tune(Section r, StudyTuneSettings d) {
  std::vector<std::string> algorithms = known_algorithms();
  d.algorithm = r.text("algorithm", d.algorithm, algorithms);
  algorithms.push_back("none");
  d.local_algorithm = r.text("local_algorithm", d.local_algorithm, algorithms);
  d.budget = r.integer("budget", d.budget, 1, kMaxCount);
  d.position_budget = r.integer("position_budget", d.position_budget, 1, kMaxCount);
  d.seed = static_cast<std::uint64_t>(r.integer("seed", static_cast<long>(d.seed), 0, kMaxSeed));
  d.train_seed_first = r.integer("train_seed_first", d.train_seed_first, 0, kMaxSeed);
  d.train_seed_count = r.integer("train_seed_count", d.train_seed_count, 1, kMaxCount);
  d.validation_seed_first = r.integer("validation_seed_first", d.validation_seed_first, 0, kMaxSeed);
  d.validation_seed_count = r.integer("validation_seed_count", d.validation_seed_count, 1, kMaxCount);
  d.mass_factors = r.numbers("mass_factors", d.mass_factors, {kPositive, "numbers > 0 (true mass / nominal)"});
  r.finish();
  return d;
}

StudyVerifySettings read_verify(Section r, StudyVerifySettings d) {
  d.runs = r.integer("runs", d.runs, kMinStudyRuns, kMaxRuns);
  d.seed = static_cast<std::uint64_t>(r.integer("seed", static_cast<long>(d.seed), 0, kMaxSeed));
  const std::string kind = r.text("mass", d.mass.kind == MassDistribution::Kind::kUniform ? "uniform" : "list", {"list", "uniform"});
  d.mass.kind = kind == "uniform" ? MassDistribution::Kind::kUniform : MassDistribution::Kind::kList;
  d.mass.list = r.numbers("mass_factors", d.mass.list, {kPositive, "numbers > 0 (true mass / nominal)"});
  d.mass.lo = r.number("mass_lo", d.mass.lo, {kPositive, "a number > 0"});
  d.mass.hi = r.number("mass_hi", d.mass.hi, {kPositive, "a number > 0"});
  if (d.mass.kind == MassDistribution::Kind::kUniform && !(d.mass.lo < d.mass.hi))
    r.fail(nullptr, "mass_hi", num(d.mass.hi), "a number > mass_lo (" + num(d.mass.lo) + ")");
  d.batch = r.integer("batch", d.batch, kMinBatch, kMaxBatch);
  r.finish();
  return d;
}

StudyConditionSettings read_conditions(Section r, StudyConditionSettings d) {
  d.runs = r.integer("runs", d.runs, kMinStudyRuns, kMaxRuns);
  d.noise_levels = r.numbers("noise_levels", d.noise_levels, {kNonNegative, "numbers >= 0 (std: rad on the angles, m on the position)"});
  d.gain_scales = r.numbers("gain_scales", d.gain_scales, {kPositive, "numbers > 0 (x the tuned PID gains)"});
  d.shipped_gain_scales = r.numbers("shipped_gain_scales", d.shipped_gain_scales, {kPositive, "numbers > 0 (x the experiment files' PID gains)"});
  d.gain_stop_failure_rate =
      r.number("gain_stop_failure_rate", d.gain_stop_failure_rate, {[](double v) { return v > 0.0 && v <= 1.0; }, "a number in (0, 1]"});
  d.learning_rate_multipliers =
      r.numbers("learning_rate_multipliers", d.learning_rate_multipliers, {kPositive, "numbers > 0 (x the tuned learning rates)"});
  d.retune_noise_levels = r.numbers("retune_noise_levels", d.retune_noise_levels, {kNonNegative, "numbers >= 0 (std)"});
  d.retune_budget = r.integer("retune_budget", d.retune_budget, 1, kMaxCount);
  d.runs_csv = r.boolean("runs_csv", d.runs_csv);
  r.finish();
  return d;
}

PaperTable read_paper_table(Section r) {
  if (!r.present()) r.fail(nullptr, "", "nothing", "a table with roll, pitch, yaw (7 numbers each) and source");
  PaperTable p;
  for (std::size_t c = 0; c < 3; ++c) {
    if (!r.has(kTableChannels[c])) r.fail(nullptr, kTableChannels[c], "nothing", "an array of 7 numbers (RMSE MAE IAE ISE ITAE ITSE IAC, %)");
    const auto v = r.numbers(kTableChannels[c], {}, {kAny, "numbers (%)"}, 7);
    for (std::size_t m = 0; m < 7; ++m) p.pct[c][m] = v[m];
  }
  p.source = r.text("source", "");
  r.finish();
  return p;
}

}  // namespace

StudyConfig load_study_config(const fs::path& file, bool quick) {
  const std::string text = read_text_file(file, "study configuration");
  toml::table root_table;
  try {
    root_table = toml::parse(text, file.string());
  } catch (const toml::parse_error& e) {
    throw ConfigError(file.string() + ":" + std::to_string(e.source().begin.line) + ": " + std::string(e.description()) +
                      " (expected a TOML file)");
  }
  StudyConfig c;
  c.file = file;
  c.sha256 = sha256_hex(text);
  c.quick = quick;
  const fs::path dir = file.parent_path();
  Section root(&root_table, "", file.string());
  StudySettings base_study;
  base_study.experiments = {"conical.toml", "square.toml", "spiral.toml"};
  base_study.position_experiment = "conical.toml";
  c.study = read_study(root.sub("study"), base_study, dir, true);
  c.tune = read_tune(root.sub("tune"), c.tune);
  c.verify = read_verify(root.sub("verify"), c.verify);
  c.conditions = read_conditions(root.sub("conditions"), c.conditions);
  {
    Section v = root.sub("verdict");
    c.sign_cells_min = static_cast<int>(v.integer("sign_cells_min", c.sign_cells_min, 0, 18));
    c.size_cells_min = static_cast<int>(v.integer("size_cells_min", c.size_cells_min, 0, 18));
    v.finish();
  }
  {
    Section p = root.sub("paper");
    c.table1 = read_paper_table(p.sub("table1"));
    c.table2 = read_paper_table(p.sub("table2"));
    p.finish();
  }
  // [quick]: the same keys (experiment files excepted), read and checked whether or not --quick.
  Section q = root.sub("quick");
  const StudySettings qs = read_study(q.sub("study"), c.study, dir, false);
  const StudyTuneSettings qt = read_tune(q.sub("tune"), c.tune);
  const StudyVerifySettings qv = read_verify(q.sub("verify"), c.verify);
  const StudyConditionSettings qc = read_conditions(q.sub("conditions"), c.conditions);
  q.finish();
  root.finish();
  if (quick) {
    c.study = qs;
    c.tune = qt;
    c.verify = qv;
    c.conditions = qc;
  }
  const std::string where = file.string() + (quick ? " (with [quick])" : "");
  if (c.study.figure_run >= c.verify.runs)
    throw ConfigError(where + ": study.figure_run: found " + std::to_string(c.study.figure_run) + ", expected a run index below verify.runs (" +
                      std::to_string(c.verify.runs) + ")");
  if (c.study.experiments.empty()) throw ConfigError(where + ": study.experiments: found an empty list, expected the trajectories' files");
  return c;
}

// ---------------------------------------------------------------------------------------------
// The averaged tables' bootstrap

namespace {

__extension__ typedef unsigned __int128 u128;  // GCC and Clang; the product of two 64-bit words

// Uniform index in {0, ..., n-1}: Lemire (2019), exact (as verification/statistics.cpp).
std::uint64_t uniform_index(Rng& rng, std::uint64_t n) {
  u128 m = static_cast<u128>(rng.next_u64()) * n;
  std::uint64_t lo = static_cast<std::uint64_t>(m);
  if (lo < n) {
    const std::uint64_t threshold = (0 - n) % n;
    while (lo < threshold) {
      m = static_cast<u128>(rng.next_u64()) * n;
      lo = static_cast<std::uint64_t>(m);
    }
  }
  return static_cast<std::uint64_t>(m >> 64);
}

}  // namespace

std::vector<AveragedCell> averaged_improvement(std::span<const PairedStratum> strata, std::size_t n_cells, double confidence,
                                               int resamples, std::uint64_t seed) {
  if (!(confidence > 0.0 && confidence < 1.0)) throw std::invalid_argument("averaged_improvement: confidence must lie in (0, 1)");
  if (resamples < 100) throw std::invalid_argument("averaged_improvement: resamples must be >= 100");
  std::vector<AveragedCell> out(n_cells);
  if (strata.empty() || n_cells == 0) return out;
  const std::size_t T = strata.size();
  std::vector<std::size_t> n(T);
  bool any_empty = false, any_small = false;
  for (std::size_t t = 0; t < T; ++t) {
    if (strata[t].baseline.size() != strata[t].candidate.size() || strata[t].baseline.size() % n_cells != 0)
      throw std::invalid_argument("averaged_improvement: stratum " + std::to_string(t) + " has unequal or ragged samples");
    n[t] = strata[t].baseline.size() / n_cells;
    any_empty |= n[t] == 0;
    any_small |= n[t] < 2;
  }
  auto improvement = [](double sb, double sc) { return sb == 0.0 ? kNaN : 100.0 * (1.0 - sc / sb); };
  for (std::size_t k = 0; k < n_cells; ++k) {
    long pairs = 0;
    double acc = 0.0;
    for (std::size_t t = 0; t < T; ++t) {
      double sb = 0.0, sc = 0.0;
      for (std::size_t i = 0; i < n[t]; ++i) {
        sb += strata[t].baseline[i * n_cells + k];
        sc += strata[t].candidate[i * n_cells + k];
      }
      acc += improvement(sb, sc);
      pairs += static_cast<long>(n[t]);
    }
    out[k].n_pairs = pairs;
    out[k].improvement_pct = any_empty ? kNaN : acc / static_cast<double>(T);
  }
  if (any_small) return out;
  Rng rng = Rng::for_stream(seed, "bootstrap");
  const std::size_t B = static_cast<std::size_t>(resamples);
  std::vector<double> reps(n_cells * B);  // cell-major
  std::vector<double> sb(n_cells), sc(n_cells), acc(n_cells);
  for (std::size_t b = 0; b < B; ++b) {
    std::fill(acc.begin(), acc.end(), 0.0);
    for (std::size_t t = 0; t < T; ++t) {
      std::fill(sb.begin(), sb.end(), 0.0);
      std::fill(sc.begin(), sc.end(), 0.0);
      const double* pb = strata[t].baseline.data();
      const double* pc = strata[t].candidate.data();
      for (std::size_t j = 0; j < n[t]; ++j) {
        const std::size_t i = static_cast<std::size_t>(uniform_index(rng, n[t]));
        for (std::size_t k = 0; k < n_cells; ++k) {
          sb[k] += pb[i * n_cells + k];
          sc[k] += pc[i * n_cells + k];
        }
      }
      for (std::size_t k = 0; k < n_cells; ++k) acc[k] += improvement(sb[k], sc[k]);
    }
    for (std::size_t k = 0; k < n_cells; ++k) reps[k * B + b] = acc[k] / static_cast<double>(T);
  }
  const double lo_p = (1.0 - confidence) / 2.0, hi_p = (1.0 + confidence) / 2.0;
  for (std::size_t k = 0; k < n_cells; ++k) {
    std::span<double> r(reps.data() + k * B, B);
    if (std::any_of(r.begin(), r.end(), [](double v) { return !std::isfinite(v); })) continue;
    std::sort(r.begin(), r.end());
    out[k].ci_low = stats::quantile_sorted(r, lo_p);
    out[k].ci_high = stats::quantile_sorted(r, hi_p);
  }
  return out;
}

// ---------------------------------------------------------------------------------------------
// The study

namespace {

struct Stop {};  // the stop flag was seen: unwind without committing

// Overrides in the loader's "--set" form, kept as (key, TOML value) so that a later one replaces.
using Overrides = std::vector<std::pair<std::string, std::string>>;

void put(Overrides& o, const std::string& key, const std::string& value) {
  for (auto& [k, v] : o)
    if (k == key) {
      v = value;
      return;
    }
  o.emplace_back(key, value);
}
Overrides merged(Overrides a, const Overrides& b) {
  for (const auto& [k, v] : b) put(a, k, v);
  return a;
}
std::vector<std::string> flatten(const Overrides& o) {
  std::vector<std::string> v;
  for (const auto& [k, val] : o) v.push_back(k + "=" + val);
  return v;
}

// Relative cost of one flight (ms single-threaded, measured: README "Tests, sanitizers,
// benchmarks"); only for the progress display's ETA.
long flight_units(ControllerKind k) {
  switch (k) {
    case ControllerKind::kPid: return 4;
    case ControllerKind::kFuzzyPid: return 6;
    case ControllerKind::kFel: return 10;
  }
  return 10;
}

struct TunedStage {
  std::string name, dir;
  Overrides tuned;  // the tuned keys (a vector key whole) as overrides
  Scenario best;    // the stage's scenario with the best parameters
  TuneResult result;
  std::string objective;
};

struct CampaignResult {
  std::string name, dir, trajectory;
  VerifySetup setup;
  long runs = 0;
  std::vector<RunRecord> records;  // records[run * n_controllers + j]
  std::vector<SummaryRow> summary;
  std::vector<ComparisonRow> comparisons;
  int index_of(ControllerKind k) const {
    for (std::size_t j = 0; j < setup.settings.controllers.size(); ++j)
      if (setup.settings.controllers[j] == k) return static_cast<int>(j);
    return -1;
  }
  long failures(ControllerKind k) const {
    const int j = index_of(k);
    const long nc = static_cast<long>(setup.settings.controllers.size());
    long f = 0;
    for (long r = 0; r < runs; ++r) f += records[static_cast<std::size_t>(r * nc + j)].status != RunStatus::kOk;
    return f;
  }
};

struct ConditionLevel {
  std::string factor;
  double level = 0.0;
  std::vector<AveragedCell> cells;  // FEL vs PID, averaged over the trajectories
  long runs = 0, pid_failures = 0, fel_failures = 0;  // pooled over the trajectories
  std::string note;                 // e.g. "learning rate clipped at 1"
  std::string by_trajectory_csv;    // rows of conditions_by_trajectory.csv
};

struct Verdict {
  int sign = 0, opposite = 0, size = 0;  // of the 18 error cells
  int iac_sign = 0, iac_size = 0;        // of the 3 IAC cells
};

Verdict verdict_of(const std::vector<AveragedCell>& cells, const PaperTable& p) {
  Verdict v;
  for (std::size_t c = 0; c < 3; ++c)
    for (std::size_t m = 0; m < 7; ++m) {
      const AveragedCell& a = cells[c * 7 + m];
      const double pv = p.pct[c][m];
      const bool same = (pv > 0 && a.ci_low > 0) || (pv < 0 && a.ci_high < 0);
      const bool opp = (pv > 0 && a.ci_high < 0) || (pv < 0 && a.ci_low > 0);
      const bool inside = a.ci_low <= pv && pv <= a.ci_high;
      if (m < kErrorMetrics) {
        v.sign += same;
        v.opposite += opp;
        v.size += inside;
      } else {
        v.iac_sign += same;
        v.iac_size += inside;
      }
    }
  return v;
}

class Study {
 public:
  Study(const ReproduceOptions& o, OutputFolder& folder) : o_(o), c_(o.config), folder_(folder) {}

  ReproduceOutcome run();

 private:
  // Progress ------------------------------------------------------------------------------
  void report(const std::string& detail) {
    if (o_.progress) o_.progress(done_, std::max(total_, done_), label_ + (detail.empty() ? "" : ", " + detail));
  }
  void check_stop() {
    if (o_.stop && o_.stop->load()) throw Stop{};
  }
  long n_train() const { return c_.tune.train_seed_count * static_cast<long>(c_.tune.mass_factors.size()); }
  long n_validation() const { return c_.tune.validation_seed_count * static_cast<long>(c_.tune.mass_factors.size()); }
  long tune_units(long budget, ControllerKind k) const { return (budget * n_train() + 2 * n_validation()) * flight_units(k); }
  long campaign_units(long runs, const std::vector<ControllerKind>& ks) const {
    long u = 0;
    for (auto k : ks) u += runs * flight_units(k);
    return u;
  }
  void mkdir(const std::string& dir) {
    std::error_code ec;
    fs::create_directories(folder_.path(dir), ec);
    if (ec) throw std::runtime_error(folder_.path(dir).string() + ": cannot create: " + ec.message());
  }
  double since_start() const { return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0_).count(); }

  // Steps -----------------------------------------------------------------------------------
  TunedStage tune_stage(const std::string& name, const std::string& dir, const fs::path& experiment, ControllerKind k,
                        const std::string& space, long budget, const Overrides& base);
  CampaignResult campaign(const std::string& name, const std::string& dir, std::size_t traj, const std::vector<ControllerKind>& kinds,
                          const std::vector<Overrides>& overrides, long runs, bool runs_csv);
  std::vector<AveragedCell> averaged(const std::vector<const CampaignResult*>& cs, ControllerKind b, ControllerKind c,
                                     const std::string& tag) const;
  void figure_flights(const CampaignResult& cr);
  void draw_figures();
  ConditionLevel condition_level(const std::string& factor, double level, const std::vector<Overrides>& pid,
                                 const std::vector<Overrides>& fel, const std::string& note);
  std::string table_csv(const std::vector<AveragedCell>& cells, const PaperTable& p) const;
  std::string table_md(const std::string& title, const std::vector<AveragedCell>& cells, const PaperTable& p,
                       const std::string& versus) const;
  std::string by_trajectory(const std::vector<CampaignResult>& cs, ControllerKind b, ControllerKind c, const PaperTable& p,
                            bool markdown) const;
  void conditions_outputs();
  void draw_condition_figure(const std::string& factor, const std::string& xlabel, const std::vector<const ConditionLevel*>& levels);
  std::string readme() const;
  nlohmann::json manifest() const;
  static Overrides scaled_pid(const Scenario& from, double s);
  Overrides scaled_learning_rate(std::size_t t, double m, bool* clipped) const;
  Overrides noise(double level) const {
    return {{"noise.attitude_std", num(level)}, {"noise.position_std", num(level)}};
  }

  const ReproduceOptions& o_;
  const StudyConfig& c_;
  OutputFolder& folder_;
  std::chrono::steady_clock::time_point t0_ = std::chrono::steady_clock::now();
  long done_ = 0, total_ = 0;
  std::string label_;
  int stage_no_ = 0, stages_ = 0;  // the step shown by the progress line, of how many
  std::string step(const std::string& what) {
    ++stage_no_;
    return "step " + std::to_string(stage_no_) + "/" + std::to_string(std::max(stages_, stage_no_)) + ": " + what;
  }

  std::vector<Experiment> shipped_;  // one per trajectory, as shipped (pid)
  std::vector<std::string> traj_;    // their names
  TunedStage position_;
  Overrides pos_;                    // the tuned k1..k6
  std::vector<TunedStage> pid_, fuzzy_, fel_;  // per trajectory
  std::vector<CampaignResult> main_;           // per trajectory: pid, fuzzy_pid, fel
  std::vector<AveragedCell> table1_, table2_;
  std::vector<ConditionLevel> levels_;
  std::map<std::string, std::vector<double>> skipped_;  // gain sweeps: the levels not flown
  std::map<std::string, std::vector<RunRecord>> flights_;  // (configuration hash | campaign draws) -> runs 0..n-1
  nlohmann::json stage_log_ = nlohmann::json::array(), campaign_log_ = nlohmann::json::array();
  nlohmann::json seconds_ = nlohmann::json::object();
  std::vector<std::string> figure_errors_;
  long flown_ = 0, reused_ = 0;  // campaign flights flown / taken from earlier campaigns
};

TunedStage Study::tune_stage(const std::string& name, const std::string& dir, const fs::path& experiment, ControllerKind k,
                             const std::string& space, long budget, const Overrides& base) {
  check_stop();
  const auto t_start = std::chrono::steady_clock::now();
  label_ = step("tune " + name);
  Overrides ov = base;
  put(ov, "experiment.controller", "\"" + ctrl(k) + "\"");
  const std::vector<std::string> list = flatten(ov);
  const Experiment ex = load_checked_experiment(experiment, list);
  TuneSettings t = read_tune_settings(ex);  // the objective of the experiment's [tune] section
  t.spaces = {space};
  t.params.clear();
  t.experiments.clear();
  t.algorithm = c_.tune.algorithm;
  t.local_algorithm = c_.tune.local_algorithm;
  t.budget = budget;
  t.max_time_s = 0.0;  // a wall-clock stop would make the study depend on the machine
  t.seed = c_.tune.seed;
  t.train_seed_first = c_.tune.train_seed_first;
  t.train_seed_count = c_.tune.train_seed_count;
  t.validation_seed_first = c_.tune.validation_seed_first;
  t.validation_seed_count = c_.tune.validation_seed_count;
  t.mass_factors = c_.tune.mass_factors;
  TuneSetup setup = make_tune_setup(ex, t, list, {}, o_.threads);
  setup.problem.search.stop = o_.stop;
  const long per_eval = n_train() * flight_units(k), planned = tune_units(budget, k), base_done = done_;
  std::string history = history_header(setup.problem.params);
  TunedStage s;
  s.name = name;
  s.dir = dir;
  s.result = run_tuning(setup.problem, [&](const EvaluationRecord& rec) {
    append_history_row(history, rec);
    done_ = base_done + std::min(planned, (rec.index + 1) * per_eval);
    report("evaluation " + std::to_string(rec.index + 1) + "/" + std::to_string(budget) + ", best " + g4(rec.best_cost));
  });
  if (s.result.search.interrupted) throw Stop{};
  check_stop();
  done_ = base_done + planned;
  s.objective = setup.problem.objective.describe();
  const std::string command = "quadtune reproduce" + std::string(c_.quick ? " --quick" : "") + " (stage " + name + ")";
  mkdir(dir);
  folder_.write(dir + "/history.csv", history);
  folder_.write(dir + "/best.toml", best_toml(setup, s.result, command));
  const std::string plot_error = run_gnuplot(folder_.path(dir), convergence_plot_script(setup.problem.params));
  if (plot_error.empty()) folder_.add(dir + "/convergence.png");
  else figure_errors_.push_back(dir + "/convergence.png: " + plot_error);
  folder_.write(dir + "/report.md", tune_report(setup, s.result, command, false, plot_error));
  s.best = ex.scenario;
  apply(setup.problem.params, s.result.best, s.best);
  std::vector<const KeySpec*> written;
  for (const auto& p : setup.problem.params) {
    if (std::find(written.begin(), written.end(), p.key.spec) != written.end()) continue;
    written.push_back(p.key.spec);
    put(s.tuned, p.key.spec->name, format_value(s.best, *p.key.spec));
  }
  nlohmann::json m = tune_manifest(setup, s.result, false);
  m["name"] = name;
  m["folder"] = dir;
  m["experiment"] = experiment.string();
  m["controller"] = ctrl(k);
  m["config_sha256"] = ex.config_sha256;
  m["overrides"] = list;
  m["wall_seconds"] = std::chrono::duration<double>(std::chrono::steady_clock::now() - t_start).count();
  stage_log_.push_back(std::move(m));
  return s;
}

std::string draws_key(const CampaignSettings& s) {
  std::string k = "seed=" + std::to_string(s.seed) + ";mass=";
  if (s.mass.kind == MassDistribution::Kind::kList) {
    k += "list";
    for (double v : s.mass.list) k += "," + num(v);
  } else {
    k += (s.mass.kind == MassDistribution::Kind::kUniform ? "uniform," : "normal,") + num(s.mass.lo) + "," + num(s.mass.hi) + "," +
         num(s.mass.mean) + "," + num(s.mass.std);
  }
  k += ";wct=" + std::string(s.weight_change_time.uniform ? "uniform," + num(s.weight_change_time.lo) + "," + num(s.weight_change_time.hi) : "fixed");
  k += ";noise=" + std::to_string(s.noise) + "," + num(s.noise_scale) + ";dist=" + std::to_string(s.disturbances);
  return k;
}

CampaignResult Study::campaign(const std::string& name, const std::string& dir, std::size_t traj, const std::vector<ControllerKind>& kinds,
                               const std::vector<Overrides>& overrides, long runs, bool runs_csv) {
  check_stop();
  const auto t_start = std::chrono::steady_clock::now();
  label_ = step("verify " + name);
  CampaignResult cr;
  cr.name = name;
  cr.dir = dir;
  cr.trajectory = traj_[traj];
  cr.runs = runs;
  VerifySetup& s = cr.setup;
  for (std::size_t j = 0; j < kinds.size(); ++j) {
    Overrides ov = overrides[j];
    put(ov, "experiment.controller", "\"" + ctrl(kinds[j]) + "\"");
    s.experiments.push_back(load_checked_experiment(c_.study.experiments[traj], flatten(ov)));
    s.bases.push_back(s.experiments.back().scenario);
  }
  CampaignSettings& cs = s.settings;
  cs = read_verify_settings(s.experiments.front());
  cs.controllers = kinds;
  cs.runs = runs;
  cs.seed = c_.verify.seed;
  cs.mass = c_.verify.mass;
  cs.confidence = c_.study.confidence;
  cs.bootstrap_resamples = c_.study.bootstrap_resamples;
  cs.ci = CiMethod::kBoth;
  cs.batch = c_.verify.batch;
  cs.until_halfwidth = 0.0;
  cs.max_runs = 0;
  std::string err;
  if (!cs.IsValid(&err)) throw ConfigError(name + ": verify: " + err);
  s.params_for.assign(kinds.size(), {});
  s.out = o_.out / dir;

  // Flights already flown by an earlier campaign (same resolved configuration, same draws) are
  // taken from it: a flight is a function of its scenario alone.
  const std::string dk = draws_key(cs);
  std::vector<std::string> keys;
  std::vector<ControllerKind> missing;
  std::vector<Scenario> missing_bases;
  for (std::size_t j = 0; j < kinds.size(); ++j) {
    keys.push_back(s.experiments[j].config_sha256 + "|" + dk);
    const auto it = flights_.find(keys.back());
    if (it != flights_.end() && static_cast<long>(it->second.size()) >= runs) {
      done_ += runs * flight_units(kinds[j]);
      reused_ += runs;
    } else {
      missing.push_back(kinds[j]);
      missing_bases.push_back(s.bases[j]);
    }
  }
  if (!missing.empty()) {
    CampaignSettings sub = cs;
    sub.controllers = missing;
    std::vector<RunRecord> got;
    got.reserve(static_cast<std::size_t>(runs) * missing.size());
    for (long first = 0; first < runs; first += cs.batch) {
      check_stop();
      const long last = std::min(runs, first + cs.batch);
      std::vector<RunRecord> part;
      try {
        part = fly_runs(sub, missing_bases, first, last, o_.threads);
      } catch (const std::invalid_argument& e) {
        throw ConfigError(name + ": " + e.what());
      }
      got.insert(got.end(), part.begin(), part.end());
      done_ += campaign_units(last - first, missing);
      report("runs " + std::to_string(last) + "/" + std::to_string(runs));
    }
    flown_ += runs * static_cast<long>(missing.size());
    for (std::size_t m = 0; m < missing.size(); ++m) {
      std::vector<RunRecord> mine;
      for (long r = 0; r < runs; ++r) mine.push_back(got[static_cast<std::size_t>(r) * missing.size() + m]);
      const std::size_t j = static_cast<std::size_t>(std::find(kinds.begin(), kinds.end(), missing[m]) - kinds.begin());
      flights_[keys[j]] = std::move(mine);
    }
  }
  const long nc = static_cast<long>(kinds.size());
  cr.records.resize(static_cast<std::size_t>(runs * nc));
  for (long r = 0; r < runs; ++r)
    for (long j = 0; j < nc; ++j) {
      RunRecord rec = flights_.at(keys[static_cast<std::size_t>(j)])[static_cast<std::size_t>(r)];
      rec.controller = static_cast<int>(j);
      cr.records[static_cast<std::size_t>(r * nc + j)] = rec;
    }
  cr.summary = summarize(cs, cr.records, runs, o_.threads);
  cr.comparisons = compare_controllers(cs, cr.records, runs, o_.threads);
  mkdir(dir);
  if (runs_csv) {
    write_runs_csv(folder_.path(dir + "/runs.csv"), s, cr.records, runs);
    folder_.add(dir + "/runs.csv");
  }
  folder_.write(dir + "/summary.csv", summary_csv(s, cr.summary));
  folder_.write(dir + "/comparison.csv", comparison_csv(s, cr.comparisons));
  nlohmann::json m;
  m["name"] = name;
  m["folder"] = dir;
  m["experiment"] = c_.study.experiments[traj].string();
  m["runs"] = runs;
  m["campaign_seed"] = cs.seed;
  m["mass"] = cs.mass.describe();
  nlohmann::json ctrls = nlohmann::json::array();
  for (std::size_t j = 0; j < kinds.size(); ++j)
    ctrls.push_back({{"controller", ctrl(kinds[j])},
                     {"config_sha256", s.experiments[j].config_sha256},
                     {"overrides", flatten(overrides[j])},
                     {"failures", cr.failures(kinds[j])}});
  m["controllers"] = ctrls;
  m["runs_csv"] = runs_csv;
  m["wall_seconds"] = std::chrono::duration<double>(std::chrono::steady_clock::now() - t_start).count();
  campaign_log_.push_back(std::move(m));
  return cr;
}

std::vector<AveragedCell> Study::averaged(const std::vector<const CampaignResult*>& cs, ControllerKind b, ControllerKind c,
                                          const std::string& tag) const {
  std::vector<PairedStratum> strata;
  for (const CampaignResult* cr : cs) {
    const int jb = cr->index_of(b), jc = cr->index_of(c);
    const long nc = static_cast<long>(cr->setup.settings.controllers.size());
    PairedStratum st;
    for (long r = 0; r < cr->runs; ++r) {
      const RunRecord& rb = cr->records[static_cast<std::size_t>(r * nc + jb)];
      const RunRecord& rc = cr->records[static_cast<std::size_t>(r * nc + jc)];
      if (rb.status != RunStatus::kOk || rc.status != RunStatus::kOk) continue;
      std::array<double, kCells> vb{}, vc{};
      bool finite = true;
      for (std::size_t ch = 0; ch < 3; ++ch)
        for (int m = 0; m < 7; ++m) {
          vb[ch * 7 + m] = rb.metrics.channel[kAttitudeChannels[ch]][m];
          vc[ch * 7 + m] = rc.metrics.channel[kAttitudeChannels[ch]][m];
          finite = finite && std::isfinite(vb[ch * 7 + m]) && std::isfinite(vc[ch * 7 + m]);
        }
      if (!finite) continue;
      st.baseline.insert(st.baseline.end(), vb.begin(), vb.end());
      st.candidate.insert(st.candidate.end(), vc.begin(), vc.end());
    }
    strata.push_back(std::move(st));
  }
  return averaged_improvement(strata, kCells, c_.study.confidence, c_.study.bootstrap_resamples,
                              bootstrap_seed(c_.study.bootstrap_seed, "reproduce/" + tag + "/" + ctrl(b) + "/" + ctrl(c)));
}

bool same_bits(double a, double b) { return std::memcmp(&a, &b, sizeof a) == 0; }

// The flights the figures show: run figure_run of every controller, re-flown through simulate()
// with a sink (the campaign's metrics must come out bit for bit), into <campaign>/runs/.
void Study::figure_flights(const CampaignResult& cr) {
  check_stop();
  const long run = c_.study.figure_run;
  const auto& ks = cr.setup.settings.controllers;
  const long nc = static_cast<long>(ks.size());
  std::vector<std::string> errors(ks.size());
  for (auto k : ks) mkdir(cr.dir + "/runs/" + std::to_string(run) + "-" + ctrl(k));
#pragma omp parallel for schedule(dynamic, 1) num_threads(o_.threads > 0 ? o_.threads : omp_get_max_threads())
  for (long j = 0; j < nc; ++j) {
    const auto uj = static_cast<std::size_t>(j);
    const std::string dir = cr.dir + "/runs/" + std::to_string(run) + "-" + ctrl(ks[uj]);
    try {
      const RunRecord& rec = cr.records[static_cast<std::size_t>(run * nc + j)];
      TimeseriesCsvSink sink(folder_.path(dir + "/timeseries.csv"));
      const RunResult res = simulate(run_scenario(cr.setup.settings, cr.setup.bases[uj], rec.draw), &sink);
      sink.commit();
      bool same = res.status == rec.status;
      for (int ch = 0; ch < kNumChannels && same; ++ch)
        for (int m = 0; m < 7; ++m) same = same && same_bits(res.metrics.channel[ch][m], rec.metrics.channel[ch][m]);
      if (!same) errors[uj] = dir + ": the re-flown run does not reproduce the campaign's metrics (internal error)";
    } catch (const std::exception& e) {
      errors[uj] = dir + ": " + e.what();
    }
  }
  for (const auto& e : errors)
    if (!e.empty()) throw std::runtime_error(e);
  done_ += 3 * 30;
}

// The paper's figures of every trajectory. gnuplot runs in a scratch folder per trajectory
// (figures/.<trajectory>/, it writes its script there), so the trajectories are drawn in parallel
// (up to --threads gnuplot processes); the PNGs then move to figures/<trajectory>_<figure>.png.
void Study::draw_figures() {
  check_stop();
  label_ = step("figures");
  report("drawing");
  const long run = c_.study.figure_run;
  mkdir("figures");
  struct Job {
    std::string scratch, title, summary;
    std::vector<FigureSeries> series;
    double h = 0.01;
    std::vector<std::string> names, errors;
  };
  std::vector<Job> jobs;
  for (const auto& cr : main_) {
    Job j;
    j.scratch = "figures/." + cr.trajectory;
    mkdir(j.scratch);
    const auto& ks = cr.setup.settings.controllers;
    for (auto k : ks) j.series.push_back({ctrl(k), "../../" + cr.dir + "/runs/" + std::to_string(run) + "-" + ctrl(k) + "/timeseries.csv"});
    const RunDraw d = cr.records[static_cast<std::size_t>(run) * ks.size()].draw;
    j.title = cr.trajectory + ", held-out run " + std::to_string(run) + " (seed " + std::to_string(d.seed) + ", mass x" + g4(d.mass_factor) + ")";
    j.summary = "../../" + cr.dir + "/summary.csv";
    j.h = cr.setup.bases.front().control_period_s;
    jobs.push_back(std::move(j));
  }
  const std::size_t workers = std::max<std::size_t>(1, std::min<std::size_t>(jobs.size(), o_.threads > 0 ? static_cast<std::size_t>(o_.threads)
                                                                                                       : static_cast<std::size_t>(omp_get_max_threads())));
  std::atomic<std::size_t> next{0};
  auto work = [&] {
    for (std::size_t i = next++; i < jobs.size(); i = next++) {
      Job& j = jobs[i];
      try {
        j.names = draw_trajectory_figures(folder_.path(j.scratch), traj_[i], j.title, j.series, j.summary, j.h, j.errors);
      } catch (const std::exception& e) {
        j.errors.push_back(e.what());
      }
    }
  };
  std::vector<std::thread> pool;
  for (std::size_t w = 1; w < workers; ++w) pool.emplace_back(work);
  work();
  for (auto& t : pool) t.join();
  for (const auto& j : jobs) {
    for (const auto& n : j.names) {
      std::error_code ec;
      fs::rename(folder_.path(j.scratch + "/" + n), folder_.path("figures/" + n), ec);
      if (ec) throw std::runtime_error(folder_.path("figures/" + n).string() + ": cannot move into place: " + ec.message());
      folder_.add("figures/" + n);
    }
    for (const auto& e : j.errors) figure_errors_.push_back("figures/" + e);
    std::error_code ec;
    fs::remove_all(folder_.path(j.scratch), ec);
  }
  for (const auto& cr : main_)
    for (auto k : cr.setup.settings.controllers) {
      const std::string dir = cr.dir + "/runs/" + std::to_string(run) + "-" + ctrl(k);
      if (c_.study.keep_timeseries) {
        folder_.add(dir + "/timeseries.csv");
      } else {
        std::error_code ec;
        fs::remove_all(folder_.path(dir), ec);
        fs::remove(folder_.path(cr.dir + "/runs"), ec);  // once empty
      }
    }
  done_ += static_cast<long>(main_.size()) * 3 * 30;
}

// Every PID gain of `from` x s, as overrides.
Overrides Study::scaled_pid(const Scenario& from, double s) {
  Overrides o;
  for (const char* axis : {"phi", "theta", "psi"})
    for (const char* g : {"kp", "ki", "kd"}) {
      const std::string key = std::string("attitude.pid.") + axis + "." + g;
      o.emplace_back(key, num(s * get_number(from, parse_key_ref(key))));
    }
  return o;
}

Overrides Study::scaled_learning_rate(std::size_t t, double m, bool* clipped) const {
  std::string v = "[";
  for (int i = 0; i < 3; ++i) {
    const double lr = m * get_number(fel_[t].best, parse_key_ref("attitude.fel.learning_rate[" + std::to_string(i) + "]"));
    if (lr > 1.0) *clipped = true;
    v += (i ? ", " : "") + num(std::min(1.0, lr));  // the key's range: eta in [0, 1] (paper)
  }
  return {{"attitude.fel.learning_rate", v + "]"}};
}

ConditionLevel Study::condition_level(const std::string& factor, double level, const std::vector<Overrides>& pid,
                                      const std::vector<Overrides>& fel, const std::string& note) {
  ConditionLevel L;
  L.factor = factor;
  L.level = level;
  L.note = note;
  std::vector<CampaignResult> cs;
  const std::vector<ControllerKind> kinds = {ControllerKind::kPid, ControllerKind::kFel};
  for (std::size_t t = 0; t < traj_.size(); ++t) {
    const std::string dir = "conditions/" + factor + "/" + num(level) + "/" + traj_[t];
    cs.push_back(campaign(factor + "=" + num(level) + " " + traj_[t], dir, t, kinds, {pid[t], fel[t]}, c_.conditions.runs,
                          c_.conditions.runs_csv));
  }
  std::vector<const CampaignResult*> ptrs;
  for (const auto& cr : cs) {
    ptrs.push_back(&cr);
    L.runs += cr.runs;
    L.pid_failures += cr.failures(ControllerKind::kPid);
    L.fel_failures += cr.failures(ControllerKind::kFel);
    for (const auto& row : cr.comparisons) {
      const int ch = row.cell.channel;
      if (ch < kChPhi) continue;
      L.by_trajectory_csv += factor + "," + num(level) + "," + cr.trajectory + "," + kTableChannels[static_cast<std::size_t>(ch - kChPhi)] +
                             "," + std::string(kMetricNames[row.cell.metric]) + "," + std::to_string(row.result.n_pairs);
      for (double v : {row.result.improvement_pct, row.result.ci_low, row.result.ci_high, row.result.p_value}) L.by_trajectory_csv += "," + num(v);
      L.by_trajectory_csv += "," + std::to_string(cr.runs) + "," + std::to_string(cr.failures(ControllerKind::kPid)) + "," +
                             std::to_string(cr.failures(ControllerKind::kFel)) + "\n";
    }
  }
  L.cells = averaged(ptrs, ControllerKind::kPid, ControllerKind::kFel, "conditions/" + factor + "/" + num(level));
  return L;
}

std::string Study::table_csv(const std::vector<AveragedCell>& cells, const PaperTable& p) const {
  std::string out = "channel,metric,improvement_pct,ci_low,ci_high,paper_pct,paper_inside_ci\n";
  for (std::size_t c = 0; c < 3; ++c)
    for (std::size_t m = 0; m < 7; ++m) {
      const AveragedCell& a = cells[c * 7 + m];
      const double pv = p.pct[c][m];
      out += std::string(kTableChannels[c]) + "," + std::string(kMetricNames[m]) + "," + num(a.improvement_pct) + "," + num(a.ci_low) + "," +
             num(a.ci_high) + "," + num(pv) + "," + (a.ci_low <= pv && pv <= a.ci_high ? "true" : "false") + "\n";
    }
  return out;
}

std::string Study::table_md(const std::string& title, const std::vector<AveragedCell>& cells, const PaperTable& p,
                            const std::string& versus) const {
  std::ostringstream o;
  o << "# " << title << "\n\n";
  o << "FEL against " << versus << ": the average over the trajectories (" ;
  for (std::size_t t = 0; t < traj_.size(); ++t) o << (t ? ", " : "") << traj_[t];
  o << ") of the paired improvement 100 (1 - mean(FEL) / mean(" << versus
    << ")) over held-out runs; positive = FEL better (the paper's sign). Interval: " << num(100 * c_.study.confidence)
    << " % percentile interval of a joint paired bootstrap (" << c_.study.bootstrap_resamples
    << " replicates; runs resampled within each trajectory, the same draws for every cell). Paper: " << p.source << ".\n\n";
  o << "| channel | metric | ours (%) | " << num(100 * c_.study.confidence) << " % interval | paper (%) | paper inside | pairs |\n";
  o << "|---|---|---|---|---|---|---|\n";
  for (std::size_t c = 0; c < 3; ++c)
    for (std::size_t m = 0; m < 7; ++m) {
      const AveragedCell& a = cells[c * 7 + m];
      const double pv = p.pct[c][m];
      o << "| " << kTableChannels[c] << " | " << kMetricNames[m] << " | " << pct(a.improvement_pct) << " | " << interval(a.ci_low, a.ci_high)
        << " | " << pct(pv) << " | " << (a.ci_low <= pv && pv <= a.ci_high ? "yes" : "no") << " | " << a.n_pairs << " |\n";
    }
  return o.str();
}

std::string Study::by_trajectory(const std::vector<CampaignResult>& cs, ControllerKind b, ControllerKind c, const PaperTable& p,
                                 bool markdown) const {
  std::ostringstream o;
  if (markdown) {
    o << "# FEL against " << ctrl(b) << ", per trajectory\n\n"
      << "Paired improvement 100 (1 - mean(fel) / mean(" << ctrl(b) << ")) over the held-out runs ok for both, with its "
      << num(100 * c_.study.confidence) << " % BCa interval and Wilcoxon signed-rank p-value (as the trajectory's comparison.csv). "
      << "The paper gives only the average over the trajectories; its value is shown beside each for reference.\n\n";
    o << "| trajectory | channel | metric | ours (%) | interval | paper avg (%) | paper inside | pairs | p |\n|---|---|---|---|---|---|---|---|---|\n";
  } else {
    o << "trajectory,channel,metric,improvement_pct,ci_low,ci_high,paper_pct,paper_inside_ci,n_pairs,p_value\n";
  }
  for (const auto& cr : cs) {
    const int jb = cr.index_of(b), jc = cr.index_of(c);
    for (std::size_t ch = 0; ch < 3; ++ch)
      for (int m = 0; m < 7; ++m) {
        const ComparisonRow* row = nullptr;
        for (const auto& r : cr.comparisons)
          if (r.baseline == jb && r.candidate == jc && r.cell.channel == kAttitudeChannels[ch] && r.cell.metric == m) row = &r;
        if (!row) throw std::logic_error("reproduce: missing comparison row");
        const auto& x = row->result;
        const double pv = p.pct[ch][static_cast<std::size_t>(m)];
        const bool inside = x.ci_low <= pv && pv <= x.ci_high;
        if (markdown)
          o << "| " << cr.trajectory << " | " << kTableChannels[ch] << " | " << kMetricNames[static_cast<std::size_t>(m)] << " | "
            << pct(x.improvement_pct) << " | " << interval(x.ci_low, x.ci_high) << " | " << pct(pv) << " | " << (inside ? "yes" : "no")
            << " | " << x.n_pairs << " | " << g4(x.p_value) << " |\n";
        else
          o << cr.trajectory << "," << kTableChannels[ch] << "," << kMetricNames[static_cast<std::size_t>(m)] << "," << num(x.improvement_pct)
            << "," << num(x.ci_low) << "," << num(x.ci_high) << "," << num(pv) << "," << (inside ? "true" : "false") << "," << x.n_pairs
            << "," << num(x.p_value) << "\n";
      }
  }
  return o.str();
}

struct FactorInfo {
  const char* name;
  const char* xlabel;
  const char* what;
};
constexpr std::array<FactorInfo, 5> kFactors = {{
    {"noise_std", "attitude and position noise std (rad, m); both as tuned at 0.1",
     "(a) measurement noise: attitude and position std set to the level (the paper: 0.1), both controllers as tuned at 0.1"},
    {"pid_gain_scale", "PID gains (x the tuned gains); FEL built on the same scaled PID",
     "(b) a weaker baseline: every PID gain x the level, FEL's feedback part the same scaled PID, FEL's own parameters as tuned"},
    {"fel_learning_rate_scale", "FEL learning rate (x the tuned rates, clipped at 1)",
     "(c) FEL's learning rate: the tuned eta of every axis x the level (clipped at the paper's bound 1)"},
    {"retuned_noise_std", "attitude and position noise std (rad, m); both re-tuned at each level",
     "(d) measurement noise with both controllers re-tuned at each level (PID, then FEL on it)"},
    {"shipped_pid_gain_scale", "PID gains (x the hand-set gains of the experiment files); all else as shipped",
     "(e) a hand-set baseline: the experiment files as shipped (their gains and FEL settings come from earlier quadtune tune "
     "runs, the commands beside the values, not from this study), every PID gain x the level, for the PID and for FEL's feedback part"},
}};

void Study::draw_condition_figure(const std::string& factor, const std::string& xlabel, const std::vector<const ConditionLevel*>& levels) {
  if (levels.empty()) return;
  const std::string dat = ".conditions_" + factor + ".dat", png = "conditions_" + factor + ".png";
  std::string d = "# index level, then per channel (roll pitch yaw): RMSE pct lo hi, IAC pct lo hi\n";
  std::string xt;
  for (std::size_t i = 0; i < levels.size(); ++i) {
    d += std::to_string(i) + " " + num(levels[i]->level);
    for (std::size_t ch = 0; ch < 3; ++ch)
      for (int m : {0, 6}) {
        const AveragedCell& a = levels[i]->cells[ch * 7 + static_cast<std::size_t>(m)];
        d += " " + num(a.improvement_pct) + " " + num(a.ci_low) + " " + num(a.ci_high);
      }
    d += "\n";
    xt += (i ? ", " : "") + std::string("'") + num(levels[i]->level) + "' " + std::to_string(i);
  }
  write_text_atomic(folder_.path(dat), d);
  std::string s = png_terminal(png, 1000, 1100);
  s += "set datafile missing 'nan'\nset grid\nset key outside right top\nset termoption noenhanced\n";
  s += "set xtics (" + xt + ")\nset xrange [-0.5:" + std::to_string(static_cast<double>(levels.size()) - 0.5) + "]\n";
  s += "set xlabel '" + xlabel + "'\n";
  s += "set multiplot layout 3,1 title 'FEL against the same PID: paired improvement averaged over the trajectories, " +
       num(100 * c_.study.confidence) + " % bands (" + factor + ")'\n";
  for (std::size_t ch = 0; ch < 3; ++ch) {
    const int base = 3 + static_cast<int>(ch) * 6;
    auto col = [](int i) { return std::to_string(i); };
    s += "set title '" + std::string(kTableChannels[ch]) + "'\nset ylabel 'improvement (%)'\n";
    s += "plot '" + dat + "' using 1:" + col(base + 1) + ":" + col(base + 2) +
         " with filledcurves fc rgb '#2ca02c' fs transparent solid 0.25 noborder title 'RMSE interval', \\\n";
    s += "     '' using 1:" + col(base) + ":" + col(base + 1) + ":" + col(base + 2) +
         " with yerrorlines lc rgb '#2ca02c' lw 2 pt 7 title 'RMSE', \\\n";
    s += "     '' using 1:" + col(base + 4) + ":" + col(base + 5) +
         " with filledcurves fc rgb '#8c564b' fs transparent solid 0.15 noborder title 'IAC interval', \\\n";
    s += "     '' using 1:" + col(base + 3) + ":" + col(base + 4) + ":" + col(base + 5) +
         " with yerrorlines lc rgb '#8c564b' lw 1 pt 5 title 'IAC (control effort)', \\\n";
    s += "     " + num(c_.table1.pct[ch][0]) + " with lines dt 2 lw 2 lc rgb '#000000' title 'paper Table 1 RMSE', \\\n";
    s += "     " + num(c_.table1.pct[ch][6]) + " with lines dt 3 lw 1 lc rgb '#8c564b' title 'paper Table 1 IAC', \\\n";
    s += "     0 with lines lw 1 lc rgb '#7f7f7f' notitle\n";
  }
  s += "unset multiplot\n";
  const std::string e = run_gnuplot(folder_.path(""), s);
  std::error_code ec;
  fs::remove(folder_.path(dat), ec);
  if (e.empty()) folder_.add(png);
  else figure_errors_.push_back(png + ": " + e);
}

void Study::conditions_outputs() {
  std::string csv = "factor,level,channel,metric,n_pairs,improvement_pct,ci_low,ci_high,runs,baseline_failures,candidate_failures\n";
  std::string by = "factor,level,trajectory,channel,metric,n_pairs,improvement_pct,ci_low,ci_high,p_value,runs,baseline_failures,candidate_failures\n";
  for (const auto& L : levels_) {
    for (std::size_t c = 0; c < 3; ++c)
      for (std::size_t m = 0; m < 7; ++m) {
        const AveragedCell& a = L.cells[c * 7 + m];
        csv += L.factor + "," + num(L.level) + "," + kTableChannels[c] + "," + std::string(kMetricNames[m]) + "," + std::to_string(a.n_pairs) +
               "," + num(a.improvement_pct) + "," + num(a.ci_low) + "," + num(a.ci_high) + "," + std::to_string(L.runs) + "," +
               std::to_string(L.pid_failures) + "," + std::to_string(L.fel_failures) + "\n";
      }
    by += L.by_trajectory_csv;
  }
  folder_.write("conditions.csv", csv);
  folder_.write("conditions_by_trajectory.csv", by);

  std::ostringstream md;
  md << "# Conditions: when does FEL beat the PID it is built on?\n\n"
     << "FEL's paired improvement over the same PID (positive = FEL better), averaged over the trajectories, with "
     << num(100 * c_.study.confidence) << " % percentile intervals of the joint paired bootstrap (as Table 1); " << c_.conditions.runs
     << " held-out runs per controller and trajectory at every level. `sign`: error cells (of 18: roll, pitch, yaw x RMSE .. ITSE) "
     << "whose interval lies on the paper's side of 0; `opposite`: on the other side; `size`: cells whose interval holds the paper's "
     << "Table 1 value. Failures: diverged runs of PID / FEL, pooled over the trajectories.\n\n";
  for (const auto& f : kFactors) {
    std::vector<const ConditionLevel*> ls;
    for (const auto& L : levels_)
      if (L.factor == f.name) ls.push_back(&L);
    if (ls.empty()) continue;
    md << "## " << f.name << "\n\n" << f.what << ".\n\n![" << f.name << "](conditions_" << f.name << ".png)\n\n";
    md << "| level | roll RMSE | pitch RMSE | yaw RMSE | roll IAC | pitch IAC | yaw IAC | sign | opposite | size | failures PID / FEL (of runs) |\n";
    md << "|---|---|---|---|---|---|---|---|---|---|---|\n";
    for (const ConditionLevel* L : ls) {
      const Verdict v = verdict_of(L->cells, c_.table1);
      md << "| " << num(L->level) << (L->note.empty() ? "" : " (" + L->note + ")");
      for (int m : {0, 6})
        for (std::size_t ch = 0; ch < 3; ++ch) {
          const AveragedCell& a = L->cells[ch * 7 + static_cast<std::size_t>(m)];
          md << " | " << pct(a.improvement_pct) << " " << interval(a.ci_low, a.ci_high);
        }
      md << " | " << v.sign << " | " << v.opposite << " | " << v.size << " | " << L->pid_failures << " / " << L->fel_failures << " (" << L->runs
         << ") |\n";
    }
    if (skipped_.count(f.name)) {
      md << "\nNot flown (the PID's failure rate reached " << num(c_.conditions.gain_stop_failure_rate) << " at the previous level):";
      for (double s : skipped_.at(f.name)) md << " " << num(s);
      md << ".\n";
    }
    md << "\n";
    draw_condition_figure(f.name, f.xlabel, ls);
  }
  md << "Every cell of every level: `conditions.csv`; per trajectory with BCa intervals and p-values: `conditions_by_trajectory.csv`; "
        "each campaign's summary.csv and comparison.csv: `conditions/<factor>/<level>/<trajectory>/`.\n";
  folder_.write("conditions.md", md.str());
}

ReproduceOutcome Study::run() {
  ReproduceOutcome out;
  auto stamp = [&](const std::string& what, std::chrono::steady_clock::time_point t) {
    seconds_[what] = std::chrono::duration<double>(std::chrono::steady_clock::now() - t).count();
  };
  // Load and check everything first: a bad file fails before any flight.
  for (const auto& f : c_.study.experiments) {
    shipped_.push_back(load_checked_experiment(f));
    traj_.push_back(shipped_.back().name);
  }
  for (std::size_t i = 0; i < traj_.size(); ++i)
    for (std::size_t j = 0; j < i; ++j)
      if (traj_[i] == traj_[j]) throw ConfigError(c_.file.string() + ": study.experiments: two files are named \"" + traj_[i] + "\"");
  const Experiment position_ex = load_checked_experiment(c_.study.position_experiment);
  {
    // No campaign run seed may be a training or validation seed (held-out means disjoint).
    const long runs = std::max(c_.verify.runs, c_.conditions.runs);
    auto in = [](std::uint64_t s, std::int64_t first, long count) {
      return s >= static_cast<std::uint64_t>(first) && s < static_cast<std::uint64_t>(first + count);
    };
    for (long r = 0; r < runs; ++r) {
      const std::uint64_t s = derive_seed(c_.verify.seed, static_cast<std::uint64_t>(r));
      if (in(s, c_.tune.train_seed_first, c_.tune.train_seed_count) || in(s, c_.tune.validation_seed_first, c_.tune.validation_seed_count))
        throw ConfigError(c_.file.string() + ": verify.seed: campaign run " + std::to_string(r) + " flies seed " + std::to_string(s) +
                          ", a training or validation seed; expected held-out seeds (choose another verify.seed)");
    }
  }

  // The plan, in work units, for the ETA.
  const std::vector<ControllerKind> all = {ControllerKind::kPid, ControllerKind::kFuzzyPid, ControllerKind::kFel};
  const std::vector<ControllerKind> pf = {ControllerKind::kPid, ControllerKind::kFel};
  const long T = static_cast<long>(traj_.size());
  total_ = tune_units(c_.tune.position_budget, ControllerKind::kPid);
  for (auto k : all) total_ += T * tune_units(c_.tune.budget, k);
  total_ += T * campaign_units(c_.verify.runs, all) + T * 3 * 60;
  const long levels = static_cast<long>(c_.conditions.noise_levels.size() + c_.conditions.gain_scales.size() + c_.conditions.shipped_gain_scales.size() +
                                        c_.conditions.learning_rate_multipliers.size() + c_.conditions.retune_noise_levels.size());
  total_ += levels * T * campaign_units(c_.conditions.runs, pf);
  const Scenario& s0 = shipped_.front().scenario;
  auto is_base_noise = [&](double level, const Scenario& s) { return level == s.noise.attitude_std_rad && level == s.noise.position_std_m; };
  long retuned = 0;
  for (double l : c_.conditions.retune_noise_levels)
    if (!is_base_noise(l, s0)) {
      total_ += T * (tune_units(c_.conditions.retune_budget, ControllerKind::kPid) + tune_units(c_.conditions.retune_budget, ControllerKind::kFel));
      ++retuned;
    }
  // Steps: the tuning stages, one campaign per trajectory and level, the figures, the conditions' outputs.
  stages_ = static_cast<int>(1 + 3 * T + 2 * T * retuned + T + levels * T + 2);

  // 1. Tuning.
  auto t = std::chrono::steady_clock::now();
  position_ = tune_stage("position (" + position_ex.name + ", pid)", "tuning/position", c_.study.position_experiment, ControllerKind::kPid,
                         "position", c_.tune.position_budget, {});
  pos_ = position_.tuned;
  for (std::size_t i = 0; i < traj_.size(); ++i) {
    const fs::path& f = c_.study.experiments[i];
    const std::string d = "tuning/" + traj_[i] + "/";
    pid_.push_back(tune_stage(traj_[i] + " pid", d + "pid", f, ControllerKind::kPid, "pid", c_.tune.budget, pos_));
    fuzzy_.push_back(tune_stage(traj_[i] + " fuzzy_pid", d + "fuzzy_pid", f, ControllerKind::kFuzzyPid, "fuzzy_pid", c_.tune.budget, pos_));
    fel_.push_back(tune_stage(traj_[i] + " fel", d + "fel", f, ControllerKind::kFel, "fel", c_.tune.budget, merged(pos_, pid_[i].tuned)));
  }
  stamp("tuning", t);

  // 2. Verification, the complete override files, the figures.
  t = std::chrono::steady_clock::now();
  std::vector<std::vector<Overrides>> main_over(traj_.size());
  for (std::size_t i = 0; i < traj_.size(); ++i) {
    main_over[i] = {merged(pos_, pid_[i].tuned), merged(pos_, fuzzy_[i].tuned), merged(merged(pos_, pid_[i].tuned), fel_[i].tuned)};
    main_.push_back(campaign("main " + traj_[i], "verify/" + traj_[i], i, all, main_over[i], c_.verify.runs, true));
    for (std::size_t j = 0; j < all.size(); ++j) {
      std::string p = "# quadtune reproduce: every key the study tuned for " + ctrl(all[j]) + " on " + traj_[i] +
                      " (position gains, the controller's space" + (all[j] == ControllerKind::kFel ? ", FEL's feedback PID" : "") +
                      "), as one override file.\n# Replay held-out run i (from the repository root): quadtune simulate experiments/" +
                      c_.study.experiments[i].filename().string() + " --controller " + ctrl(all[j]) + " --params <this file> --seed <seed>"
                      " --set plant.true_mass_factor=<mass_factor>, with run i's seed and mass_factor from verify/" + traj_[i] +
                      "/runs.csv of this study.\n";
      for (const auto& [k, v] : main_over[i][j]) p += k + " = " + v + "\n";
      folder_.write("tuning/" + traj_[i] + "/" + ctrl(all[j]) + "/params.toml", p);
    }
  }
  stamp("verification", t);
  t = std::chrono::steady_clock::now();
  for (const auto& cr : main_) figure_flights(cr);
  draw_figures();
  stamp("figures", t);

  // 3. Tables 1 and 2.
  t = std::chrono::steady_clock::now();
  std::vector<const CampaignResult*> mp;
  for (const auto& cr : main_) mp.push_back(&cr);
  table1_ = averaged(mp, ControllerKind::kPid, ControllerKind::kFel, "table1");
  table2_ = averaged(mp, ControllerKind::kFuzzyPid, ControllerKind::kFel, "table2");
  folder_.write("table1.csv", table_csv(table1_, c_.table1));
  folder_.write("table2.csv", table_csv(table2_, c_.table2));
  out.table1_md = table_md("Table 1: FEL against the fixed-gain PID", table1_, c_.table1, "pid");
  out.table2_md = table_md("Table 2: FEL against the fuzzy gain-scheduled PID", table2_, c_.table2, "fuzzy_pid");
  folder_.write("table1.md", out.table1_md);
  folder_.write("table2.md", out.table2_md);
  folder_.write("table1_by_trajectory.csv", by_trajectory(main_, ControllerKind::kPid, ControllerKind::kFel, c_.table1, false));
  folder_.write("table2_by_trajectory.csv", by_trajectory(main_, ControllerKind::kFuzzyPid, ControllerKind::kFel, c_.table2, false));
  folder_.write("table1_by_trajectory.md", by_trajectory(main_, ControllerKind::kPid, ControllerKind::kFel, c_.table1, true));
  folder_.write("table2_by_trajectory.md", by_trajectory(main_, ControllerKind::kFuzzyPid, ControllerKind::kFel, c_.table2, true));
  stamp("tables", t);

  // 4. Conditions.
  t = std::chrono::steady_clock::now();
  std::vector<Overrides> pid_base(traj_.size()), fel_base(traj_.size());
  for (std::size_t i = 0; i < traj_.size(); ++i) {
    pid_base[i] = main_over[i][0];
    fel_base[i] = main_over[i][2];
  }
  for (double l : c_.conditions.noise_levels) {  // (a)
    std::vector<Overrides> p = pid_base, f = fel_base;
    for (std::size_t i = 0; i < traj_.size(); ++i) {
      p[i] = merged(p[i], noise(l));
      f[i] = merged(f[i], noise(l));
    }
    levels_.push_back(condition_level("noise_std", l, p, f, ""));
  }
  // A gain sweep: every PID gain of `from` x the level, for the PID and for FEL's feedback part;
  // it stops after the first level at which the PID diverges in gain_stop_failure_rate of the runs.
  auto sweep = [&](const std::string& factor, const std::vector<double>& scales, const std::vector<const Scenario*>& from,
                   const std::vector<Overrides>& pbase, const std::vector<Overrides>& fbase) {
    for (std::size_t li = 0; li < scales.size(); ++li) {
      std::vector<Overrides> p = pbase, f = fbase;
      for (std::size_t i = 0; i < traj_.size(); ++i) {
        p[i] = merged(p[i], scaled_pid(*from[i], scales[li]));
        f[i] = merged(f[i], scaled_pid(*from[i], scales[li]));
      }
      levels_.push_back(condition_level(factor, scales[li], p, f, ""));
      const ConditionLevel& L = levels_.back();
      if (static_cast<double>(L.pid_failures) >= c_.conditions.gain_stop_failure_rate * static_cast<double>(L.runs)) {
        for (std::size_t k = li + 1; k < scales.size(); ++k) {
          skipped_[factor].push_back(scales[k]);
          total_ -= T * campaign_units(c_.conditions.runs, pf);
          stages_ -= static_cast<int>(T);
        }
        break;
      }
    }
  };
  {  // (b) this study's tuned PID, weakened
    std::vector<const Scenario*> from;
    for (const auto& st : pid_) from.push_back(&st.best);
    sweep("pid_gain_scale", c_.conditions.gain_scales, from, pid_base, fel_base);
  }
  for (double m : c_.conditions.learning_rate_multipliers) {  // (c)
    std::vector<Overrides> f = fel_base;
    bool clipped = false;
    for (std::size_t i = 0; i < traj_.size(); ++i) f[i] = merged(f[i], scaled_learning_rate(i, m, &clipped));
    levels_.push_back(condition_level("fel_learning_rate_scale", m, pid_base, f, clipped ? "clipped at 1" : ""));
  }
  for (double l : c_.conditions.retune_noise_levels) {  // (d)
    std::vector<Overrides> p(traj_.size()), f(traj_.size());
    for (std::size_t i = 0; i < traj_.size(); ++i) {
      if (is_base_noise(l, shipped_[i].scenario)) {  // the main study's tuning is exactly this one
        p[i] = pid_base[i];
        f[i] = fel_base[i];
        continue;
      }
      const fs::path& file = c_.study.experiments[i];
      const std::string d = "tuning/retuned_noise_std-" + num(l) + "/" + traj_[i] + "/";
      const Overrides base = merged(pos_, noise(l));
      const TunedStage sp = tune_stage(traj_[i] + " pid at noise " + num(l), d + "pid", file, ControllerKind::kPid, "pid",
                                       c_.conditions.retune_budget, base);
      const TunedStage sf = tune_stage(traj_[i] + " fel at noise " + num(l), d + "fel", file, ControllerKind::kFel, "fel",
                                       c_.conditions.retune_budget, merged(base, sp.tuned));
      p[i] = merged(base, sp.tuned);
      f[i] = merged(merged(base, sp.tuned), sf.tuned);
    }
    levels_.push_back(condition_level("retuned_noise_std", l, p, f, ""));
  }
  {  // (e) the experiment files as shipped (hand-set gains, not tuned here), weakened
    std::vector<const Scenario*> from;
    for (const auto& e : shipped_) from.push_back(&e.scenario);
    sweep("shipped_pid_gain_scale", c_.conditions.shipped_gain_scales, from, std::vector<Overrides>(traj_.size()),
          std::vector<Overrides>(traj_.size()));
  }
  label_ = step("conditions: tables and figures");
  report("");
  conditions_outputs();
  stamp("conditions", t);

  // 5. README, manifest.
  check_stop();
  folder_.write("README.md", readme());
  seconds_["total"] = since_start();
  out.figure_errors = figure_errors_;
  out.wall_seconds = since_start();
  folder_.commit(manifest());
  return out;
}

nlohmann::json Study::manifest() const {
  nlohmann::json m = command_provenance(o_.command_line);
  std::vector<std::int64_t> train, val;
  for (long i = 0; i < c_.tune.train_seed_count; ++i) train.push_back(c_.tune.train_seed_first + i);
  for (long i = 0; i < c_.tune.validation_seed_count; ++i) val.push_back(c_.tune.validation_seed_first + i);
  std::vector<std::uint64_t> run_seeds;
  for (long r = 0; r < std::max(c_.verify.runs, c_.conditions.runs); ++r) run_seeds.push_back(derive_seed(c_.verify.seed, static_cast<std::uint64_t>(r)));
  nlohmann::json ex = nlohmann::json::array();
  for (const auto& e : shipped_) ex.push_back({{"file", e.path.string()}, {"name", e.name}, {"config_sha256_as_shipped", e.config_sha256}});
  m["reproduce"] = {
      {"config", c_.file.string()},
      {"config_sha256", c_.sha256},
      {"quick", c_.quick},
      {"threads", o_.threads > 0 ? o_.threads : omp_get_max_threads()},
      {"experiments", ex},
      {"position_experiment", c_.study.position_experiment.string()},
      {"seeds",
       {{"training", train},
        {"validation", val},
        {"training_mass_factors", c_.tune.mass_factors},
        {"search_seed", c_.tune.seed},
        {"campaign_seed", c_.verify.seed},
        {"run_seed_rule", "run i flies derive_seed(campaign_seed, i) (sim/rng.h)"},
        {"run_seeds", run_seeds},
        {"bootstrap_seed", c_.study.bootstrap_seed}}},
      {"budgets",
       {{"algorithm", c_.tune.algorithm},
        {"local_algorithm", c_.tune.local_algorithm},
        {"position", c_.tune.position_budget},
        {"attitude", c_.tune.budget},
        {"retune", c_.conditions.retune_budget}}},
      {"verify", {{"runs", c_.verify.runs}, {"mass", c_.verify.mass.describe()}}},
      {"conditions",
       {{"runs", c_.conditions.runs},
        {"noise_levels", c_.conditions.noise_levels},
        {"gain_scales", c_.conditions.gain_scales},
        {"shipped_gain_scales", c_.conditions.shipped_gain_scales},
        {"not_flown", skipped_},
        {"gain_stop_failure_rate", c_.conditions.gain_stop_failure_rate},
        {"learning_rate_multipliers", c_.conditions.learning_rate_multipliers},
        {"retune_noise_levels", c_.conditions.retune_noise_levels}}},
      {"table_interval", "percentile, joint paired bootstrap stratified by trajectory (experiments/study/reproduce.h)"},
      {"confidence", c_.study.confidence},
      {"bootstrap_resamples", c_.study.bootstrap_resamples},
      {"stages", stage_log_},
      {"campaigns", campaign_log_},
      {"flights", {{"flown", flown_}, {"reused", reused_}}},
      {"figure_errors", figure_errors_},
  };
  m["wall_seconds"] = seconds_;
  m["threads"] = o_.threads > 0 ? o_.threads : omp_get_max_threads();
  m["status"] = "ok";
  return m;
}

// The README: generated from the numbers (never edited by hand), so a rerun rewrites it whole.
std::string Study::readme() const {
  std::ostringstream o;
  const Verdict v1 = verdict_of(table1_, c_.table1), v2 = verdict_of(table2_, c_.table2);
  const Scenario& s = shipped_.front().scenario;
  auto cell = [](const std::vector<AveragedCell>& t, std::size_t ch, std::size_t m) { return t[ch * 7 + m]; };
  auto trajs = [&] {
    std::string r;
    for (std::size_t i = 0; i < traj_.size(); ++i) r += (i ? (i + 1 == traj_.size() ? " and " : ", ") : "") + traj_[i];
    return r;
  };
  o << "# Reproducing Baghelani, Roshanian and Teshnehlab: Tables 1-2, Figures 2-17, and when FEL wins\n\n";
  if (c_.quick)
    o << "**Quick mode (`--quick`): tiny budgets and run counts, the same code path. These numbers test the pipeline; they are not "
         "the study. The full study: `quadtune reproduce`.**\n\n";
  o << "Written by `quadtune reproduce" << (c_.quick ? " --quick" : "") << "` from `" << c_.file.filename().string()
    << "` (configuration SHA-256 " << c_.sha256.substr(0, 12) << "...; `manifest.json` holds the tool version, commit, compiler, "
    << "libraries, every seed, budget, experiment hash and the wall time of every stage). Generated from the numbers: rerunning "
       "rewrites it.\n\n";
  o << "## Rerun\n\n```sh\n./build/experiments/quadtune reproduce            # the full study into results/paper (see manifest.json: wall_seconds)\n"
    << "./build/experiments/quadtune reproduce --quick    # the same steps with tiny budgets, into results/paper-quick (< 1 min)\n```\n\n"
    << "Same command, same bytes: every table and CSV is identical for any `--threads`.\n\n";

  // What was run.
  o << "## What was run\n\n";
  o << "1. **Tuning**, every stage from the values in the experiment files, with the same search: " << c_.tune.algorithm << " then "
    << c_.tune.local_algorithm << " (search seed " << c_.tune.seed << "), minimising the "
    << position_.objective << " (a diverged flight costs more than any completed one: tuning/objective.h). Training: seeds "
    << c_.tune.train_seed_first << ".." << c_.tune.train_seed_first + c_.tune.train_seed_count - 1 << " x true-mass factors [";
  for (std::size_t i = 0; i < c_.tune.mass_factors.size(); ++i) o << (i ? ", " : "") << num(c_.tune.mass_factors[i]);
  o << "] = " << n_train() << " flights per candidate, with the paper's noise, disturbances (eq. 43-47) and the weight change; "
    << "validation (reported, not used): seeds " << c_.tune.validation_seed_first << ".."
    << c_.tune.validation_seed_first + c_.tune.validation_seed_count - 1 << ".\n";
  o << "   - the backstepping gains k1..k6 once, with the PID attitude loop, on " << traj_.front() << " (" << c_.tune.position_budget
    << " evaluations);\n";
  o << "   - then per trajectory (" << trajs() << ") each attitude controller's own space with " << c_.tune.budget
    << " evaluations: `pid` (9 gains), `fuzzy_pid` (18 ranges and universes), `fel` (learning rates, output scale, output-layer "
       "initial range) with FEL's feedback gains = that trajectory's tuned PID.\n\n";
  o << "| stage | evaluations | training cost start -> best | validation cost start -> best |\n|---|---|---|---|\n";
  auto stage_row = [&](const TunedStage& st) {
    o << "| " << st.name << " | " << st.result.search.evaluations << " | " << g4(st.result.train_start.cost) << " -> "
      << g4(st.result.train_best.cost) << " | " << g4(st.result.validation_start.cost) << " -> " << g4(st.result.validation_best.cost) << " |\n";
  };
  stage_row(position_);
  for (std::size_t i = 0; i < traj_.size(); ++i) {
    stage_row(pid_[i]);
    stage_row(fuzzy_[i]);
    stage_row(fel_[i]);
  }
  o << "\n2. **Verification** on held-out seeds: " << c_.verify.runs << " runs per controller and trajectory, run i flying seed "
    << "derive_seed(" << c_.verify.seed << ", i) (none is a training or validation seed; checked) with a true-mass factor "
    << c_.verify.mass.describe() << ", every controller on the same noise, mass and disturbances (common random numbers). "
    << "Campaign files: `verify/<trajectory>/` (runs.csv, summary.csv, comparison.csv).\n\n";
  o << "| trajectory | diverged runs pid | fuzzy_pid | fel |\n|---|---|---|---|\n";
  for (const auto& cr : main_)
    o << "| " << cr.trajectory << " | " << cr.failures(ControllerKind::kPid) << " / " << cr.runs << " | " << cr.failures(ControllerKind::kFuzzyPid)
      << " / " << cr.runs << " | " << cr.failures(ControllerKind::kFel) << " / " << cr.runs << " |\n";
  o << "\n3. **Tables 1-2**: each cell is the average over the trajectories of the paired improvement 100 (1 - mean(FEL) / mean(baseline)) "
    << "(positive = FEL better, the paper's sign), with a " << num(100 * c_.study.confidence) << " % **percentile** interval from a joint "
    << "paired bootstrap (" << c_.study.bootstrap_resamples << " replicates; runs resampled within each trajectory, the same draws for "
    << "all 21 cells). Per trajectory (BCa intervals, as comparison.csv): `table1_by_trajectory.*`, `table2_by_trajectory.*`.\n";
  o << "4. **Conditions** (`conditions.md`, `conditions.csv`, `conditions_*.png`): FEL against the same PID as (a) the noise, (b) the "
       "tuned PID's gains scaled down, (c) FEL's learning rate, (d) the noise with both re-tuned, (e) the experiment files' hand-set "
       "gains scaled down, change; "
    << c_.conditions.runs << " held-out runs (the same seeds) per controller, trajectory and level; in (d) the PID and then FEL on it are "
       "re-tuned at each noise level with "
    << c_.conditions.retune_budget << " evaluations each on the same training flights (at the paper's 0.1 the main tuning is used).\n";
  o << "5. **Figures** (`figures/`): per trajectory the paper's Figures 2-9 / 10-17 from held-out run " << c_.study.figure_run
    << " of every controller (path, positions, position errors, Euler angles, attitude errors, controls, metric bars with "
       "intervals, cumulative IAC); pid blue, fuzzy_pid orange, fel green.\n\n";

  // Tables.
  auto wide = [&](const std::vector<AveragedCell>& t, const PaperTable& p, const char* title) {
    o << "### " << title << "\n\n| | RMSE | MAE | IAE | ISE | ITAE | ITSE | IAC |\n|---|---|---|---|---|---|---|---|\n";
    for (std::size_t ch = 0; ch < 3; ++ch) {
      o << "| " << kTableChannels[ch];
      for (std::size_t m = 0; m < 7; ++m) {
        const AveragedCell a = cell(t, ch, m);
        const bool inside = a.ci_low <= p.pct[ch][m] && p.pct[ch][m] <= a.ci_high;
        o << " | " << pct(a.improvement_pct) << " " << interval(a.ci_low, a.ci_high) << "<br>paper " << pct(p.pct[ch][m]) << (inside ? " (inside)" : "");
      }
      o << " |\n";
    }
    o << "\n";
  };
  o << "## Tables 1 and 2: ours against the paper's\n\n";
  wide(table1_, c_.table1, "Table 1: FEL against the fixed-gain PID (%, positive = FEL better)");
  wide(table2_, c_.table2, "Table 2: FEL against the fuzzy PID (%, positive = FEL better)");

  // Findings.
  o << "## Findings in plain words\n\n";
  auto sentence = [&](const std::vector<AveragedCell>& t, const PaperTable& p, const Verdict& v, const std::string& base) {
    o << "- **FEL against " << base << "**: ";
    for (std::size_t ch = 0; ch < 3; ++ch) {
      const AveragedCell a = cell(t, ch, 0);
      o << (ch ? "; " : "") << kTableChannels[ch] << " RMSE " << pct(a.improvement_pct) << " % " << interval(a.ci_low, a.ci_high)
        << " (paper " << pct(p.pct[ch][0]) << " %)";
    }
    o << ". Of the 18 error cells (RMSE .. ITSE), " << v.sign << " have an interval on the paper's side of zero, " << v.opposite
      << " on the other side, " << 18 - v.sign - v.opposite << " include zero; the paper's value lies inside our interval in " << v.size
      << ". Control effort (IAC): ";
    for (std::size_t ch = 0; ch < 3; ++ch) {
      const AveragedCell a = cell(t, ch, 6);
      o << (ch ? ", " : "") << kTableChannels[ch] << " " << pct(a.improvement_pct) << " % " << interval(a.ci_low, a.ci_high) << " (paper "
        << pct(p.pct[ch][6]) << ")";
    }
    o << ". Verdict: the paper's table is " << (v.sign >= c_.sign_cells_min ? (v.size >= c_.size_cells_min ? "reproduced in sign and size" : "reproduced in sign, not in size") : "not reproduced")
      << " (criterion: sign in >= " << c_.sign_cells_min << " and the paper's value inside in >= " << c_.size_cells_min << " of the 18 error cells, "
      << "fixed in paper.toml before the study ran).\n";
  };
  // One line each in plain words: better, worse or indistinguishable, and by how much.
  auto plain = [&](const std::vector<AveragedCell>& t, const Verdict& v, const std::string& base, const std::string& paper_range) {
    double lo = std::numeric_limits<double>::infinity(), hi = -lo;
    for (std::size_t ch = 0; ch < 3; ++ch)
      for (std::size_t m = 0; m < kErrorMetrics; ++m) {
        lo = std::min(lo, cell(t, ch, m).improvement_pct);
        hi = std::max(hi, cell(t, ch, m).improvement_pct);
      }
    int better = 0, worse = 0;
    for (std::size_t ch = 0; ch < 3; ++ch)
      for (std::size_t m = 0; m < kErrorMetrics; ++m) {
        better += cell(t, ch, m).ci_low > 0;
        worse += cell(t, ch, m).ci_high < 0;
      }
    o << "- In plain words: FEL is ";
    if (better == 18) o << "better than " << base << " on every error metric";
    else if (worse == 18) o << "worse than " << base << " on every error metric";
    else if (better == 0 && worse == 0) o << "indistinguishable from " << base << " on every error metric";
    else o << "better than " << base << " in " << better << ", worse in " << worse << " and indistinguishable in " << 18 - better - worse << " of the 18 error cells";
    o << ": its error metrics change by " << pct(lo) << " % to " << pct(hi) << " % (the paper: " << paper_range << "); the paper's value lies in our interval in "
      << v.size << " of 18.\n";
  };
  sentence(table1_, c_.table1, v1, "the PID it is built on (Table 1)");
  plain(table1_, v1, "the PID", "+49.4 % to +98.3 %");
  sentence(table2_, c_.table2, v2, "the fuzzy PID (Table 2)");
  plain(table2_, v2, "the fuzzy PID", "-21.6 % to +86.3 %");

  // Conditions paragraph.
  o << "\n### When does FEL win? (conditions.md)\n\n";
  std::vector<std::string> both, sign_only;
  for (const auto& f : kFactors) {
    std::vector<const ConditionLevel*> ls;
    for (const auto& L : levels_)
      if (L.factor == f.name) ls.push_back(&L);
    if (ls.empty()) continue;
    o << "- **" << f.name << "** " << f.what << ": ";
    for (std::size_t i = 0; i < ls.size(); ++i) {
      const Verdict v = verdict_of(ls[i]->cells, c_.table1);
      const AveragedCell r = cell(ls[i]->cells, 0, 0), p = cell(ls[i]->cells, 1, 0), y = cell(ls[i]->cells, 2, 0);
      o << (i ? "; " : "") << "at " << num(ls[i]->level) << (ls[i]->note.empty() ? "" : " (" + ls[i]->note + ")") << " RMSE roll "
        << pct(r.improvement_pct) << " " << interval(r.ci_low, r.ci_high) << ", pitch " << pct(p.improvement_pct) << " " << interval(p.ci_low, p.ci_high)
        << ", yaw " << pct(y.improvement_pct) << " " << interval(y.ci_low, y.ci_high) << " %, sign " << v.sign << "/18, opposite " << v.opposite
        << ", size " << v.size << "/18, diverged PID " << ls[i]->pid_failures << " FEL " << ls[i]->fel_failures << " of " << ls[i]->runs;
      const std::string tag = std::string(f.name) + " = " + num(ls[i]->level);
      if (v.sign >= c_.sign_cells_min && v.size >= c_.size_cells_min) both.push_back(tag);
      else if (v.sign >= c_.sign_cells_min) sign_only.push_back(tag);
    }
    if (skipped_.count(f.name))
      o << "; below " << num(ls.back()->level) << " not flown (the PID diverged in at least " << num(100 * c_.conditions.gain_stop_failure_rate)
        << " % of the runs)";
    o << ".\n";
  }
  auto list = [](const std::vector<std::string>& v) {
    std::string r;
    for (std::size_t i = 0; i < v.size(); ++i) r += (i ? "; " : "") + v[i];
    return r.empty() ? std::string("none of the conditions tried") : r;
  };
  {
    // The level where FEL did best against the PID: the most error cells significantly better.
    const ConditionLevel* best = nullptr;
    int best_better = -1;
    double best_rmse = -std::numeric_limits<double>::infinity();
    for (const auto& L : levels_) {
      int better = 0;
      double rmse = 0.0;
      for (std::size_t ch = 0; ch < 3; ++ch) {
        for (std::size_t m = 0; m < kErrorMetrics; ++m) better += cell(L.cells, ch, m).ci_low > 0;
        rmse += cell(L.cells, ch, 0).improvement_pct / 3.0;
      }
      if (better > best_better || (better == best_better && rmse > best_rmse)) {
        best = &L;
        best_better = better;
        best_rmse = rmse;
      }
    }
    if (best)
      o << "\nWhere FEL did best against the PID: " << best->factor << " = " << num(best->level) << ", with " << best_better
        << " of 18 error cells significantly better and a mean RMSE change over roll, pitch and yaw of " << pct(best_rmse) << " %.\n";
  }
  o << "\nIn one sentence: the paper's Table 1 (FEL +49 % to +98 % better than the PID on every error metric) is **reproduced in sign and "
       "size** under: "
    << list(both) << "; **in sign only** under: " << list(sign_only)
    << ". (Criterion as above; every level's numbers are in `conditions.csv`, so another criterion can be applied to the same data.)\n\n";

  // Disagreement.
  o << "## Where ours disagree with the paper, and why that may be\n\n";
  o << "In Table 1 the paper's value lies outside our interval in " << 21 - (v1.size + v1.iac_size) << " of 21 cells, in Table 2 in "
    << 21 - (v2.size + v2.iac_size) << " of 21. Possible reasons, none of which we can check from the paper:\n\n"
    << "- **Gains.** The paper gives no PID, fuzzy or FEL parameters (\"finely tuned\"). Here every controller's free parameters come "
       "from the same search with the same budget on the same training flights. A baseline that is tuned less carefully than the "
       "controller it is compared with makes any learning controller look better; condition (b) measures how much.\n"
    << "- **Noise handling.** The paper adds white noise of variance 0.01 (std 0.1 rad on the angles, 0.1 m on the position) and "
       "says nothing of filtering. Fed unfiltered at 100 Hz, the noise bounds the PID's derivative gain and FEL's useful learning "
       "rate; the search then prefers a network that barely learns. Condition (a) and (d) vary it.\n"
    << "- **FEL's output scale.** Taken literally (+-1 weights, 100 tanh units, u_nn = net2) the network commands torques hundreds "
       "of times the AR.Drone's range and every flight diverges; the scale we add (`attitude.fel.output_scale`, tuned) is not in "
       "the paper.\n"
    << "- **Single runs.** The paper's tables come from one flight per trajectory, without intervals; ours are averages over "
    << c_.verify.runs << " held-out runs with the weight change, disturbances and a mass spread. One flight can differ from the mean "
       "by more than the effect.\n"
    << "- **The spiral** is never defined in the paper (ours: a helix, see below), the square's size and timing neither; the paper's "
       "averages may be over different trajectories.\n"
    << "- **Disturbance units.** Eq. 45-47 carry no unit; read as torques, eq. 47 would exceed the yaw authority. We read them as "
       "angular accelerations (assumed).\n\n";

  // Open values.
  o << "## Values the paper leaves open (from the experiment files; each there with its source or `assumed`)\n\n"
    << "| value | here | source |\n|---|---|---|\n"
    << "| control period h | " << num(s.control_period_s) << " s (100 Hz) | assumed |\n"
    << "| flight duration | " << num(s.duration_s) << " s | assumed (the paper's figures span about a minute) |\n"
    << "| integration | RK4, " << s.integration_substeps << " steps per control period | convergence test (tests/test_convergence.cpp) |\n"
    << "| disturbance units | d_z (eq. 43-44) an acceleration in g on dv_z/dt; eq. 45-47 angular accelerations on dp/dt, dq/dt, dr/dt (logged as torques I x value) | eq. 43-44 paper; eq. 45-47 assumed |\n"
    << "| disturbance timing | sampled mid-period and held, so a window (a, b) acts over [a, b) | assumed |\n"
    << "| measurement noise | Gaussian std " << num(s.noise.position_std_m) << " m on x, y, z and " << num(s.noise.attitude_std_rad)
    << " rad on phi, theta, psi, one draw per control sample, fed to the controllers unfiltered; velocity std " << num(s.noise.velocity_std_mps)
    << " m/s | variance 0.01 from the paper; no filtering and noise-free velocity assumed |\n"
    << "| weight change | x" << num(s.weight_change.factor) << " at t = " << num(s.weight_change.time_s) << " s | assumed (the paper: \"sudden weight changes\") |\n"
    << "| plant | AR.Drone 2.0: m = " << num(s.plant.mass) << " kg, Ix, Iy, Iz = " << num(s.plant.Ix) << ", " << num(s.plant.Iy) << ", "
    << num(s.plant.Iz) << " kg m^2 | UFES/UFV ArDrone2 model |\n"
    << "| actuator limits | thrust [" << num(s.limits.thrust_min_N) << ", " << num(s.limits.thrust_max_N) << "] N, torques +-"
    << num(s.limits.torque_max_Nm[0]) << "/" << num(s.limits.torque_max_Nm[1]) << "/" << num(s.limits.torque_max_Nm[2]) << " N m, tilt reference +-"
    << num(s.limits.tilt_max_rad) << " rad | paparazzi model; torques assumed from the motor model; ardrone_autonomy default |\n"
    << "| square | 2 m side at 2 m, 5 s legs, 3 laps, linear interpolation | assumed (square.toml) |\n"
    << "| spiral | helix, radius 2 m, one turn per 20 s, climbing 0.1 m/s, the conical yaw reference | assumed: the paper never defines it (spiral.toml) |\n"
    << "| initial state | on the reference at t = 0, level, at rest in rotation | assumed |\n"
    << "| gains | none in the paper: backstepping k1..k6, PID, fuzzy ranges and FEL's hyperparameters all tuned here (start: the experiment files) | tuned (this study) |\n"
    << "| FEL output scale, output-layer init range | not in the paper | tuned (this study); hidden layer as the paper: H = 100, +-1 |\n"
    << "| FEL look-ahead for phi_ref, theta_ref | today's value plus the feed-forward attitude's change | assumed (README) |\n"
    << "| verification mass | true mass x " << c_.verify.mass.describe() << " | assumed (model error; not in the paper) |\n\n";

  // Files.
  o << "## Files\n\n"
    << "| file | what |\n|---|---|\n"
    << "| `table1.csv`, `table1.md`, `table2.csv`, `table2.md` | the averaged tables (columns: docs/outputs.md, \"reproduce\") |\n"
    << "| `table1_by_trajectory.*`, `table2_by_trajectory.*` | per trajectory, BCa intervals and Wilcoxon p-values |\n"
    << "| `conditions.csv`, `conditions_by_trajectory.csv`, `conditions.md`, `conditions_*.png` | the conditions (factor, level) |\n"
    << "| `figures/<trajectory>_*.png` | the paper's Figures 2-17 per trajectory |\n"
    << "| `tuning/position/`, `tuning/<trajectory>/<controller>/` | history.csv, best.toml, report.md, convergence.png of every stage; "
       "`params.toml`: every key the study set for that controller, for `simulate --params` |\n"
    << "| `tuning/retuned_noise_std-<level>/` | the re-tuning of condition (d) |\n"
    << "| `verify/<trajectory>/` | the main campaigns: runs.csv, summary.csv, comparison.csv |\n"
    << "| `conditions/<factor>/<level>/<trajectory>/` | each condition campaign's summary.csv and comparison.csv"
    << (c_.conditions.runs_csv ? " and runs.csv" : " (runs.csv not kept: `conditions.runs_csv` in paper.toml)") << " |\n"
    << "| `manifest.json` | provenance, seeds, budgets, experiment hashes, wall times, SHA-256 of every file |\n";
  if (!figure_errors_.empty()) {
    o << "\nFigures that could not be drawn:\n\n";
    for (const auto& e : figure_errors_) o << "- " << e << "\n";
  }
  return o.str();
}

}  // namespace

ReproduceOutcome run_reproduce(const ReproduceOptions& options) {
  OutputFolder folder(options.out);
  Study study(options, folder);
  try {
    return study.run();
  } catch (const Stop&) {
    ReproduceOutcome o;
    o.interrupted = true;
    return o;
  }
}

}  // namespace quadtune

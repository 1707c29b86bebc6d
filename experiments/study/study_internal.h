// The paper study's private parts, shared by the files of experiments/study/ (no other folder
// includes it): the Study class, whose steps those files define, the records it keeps, and the
// study's text formatters (num, pct, interval, g4, ctrl).
//
//   reproduce.cpp         Study::run (the steps in order), the input checks and the plan; run_reproduce
//   study_config.cpp      paper.toml: load_study_config
//   study_tables.cpp      averaged_improvement (the joint paired bootstrap), Tables 1-2 and per trajectory
//   study_stages.cpp      the tuning stages and the verification campaigns (flights reused between them)
//   study_conditions.cpp  the conditions (a)-(e): their campaigns, conditions.csv/.md, their figures
//   study_model_error.cpp the model-error conditions (issue 13 §4) with both FEL arms; Table 3
//   study_figures.cpp     the figures' flights and the paper's figures per trajectory
//   study_readme.cpp      README.md
//   study_manifest.cpp    manifest.json's reproduce part
//   study_ranks.cpp       the study over MPI ranks: StudyRanks
#pragma once

#include <array>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <map>
#include <sstream>
#include <stdexcept>
#include <string>
#include <system_error>
#include <utility>
#include <vector>

#include <nlohmann/json.hpp>

#include "experiments/io/output.h"
#include "experiments/io/output_folder.h"
#include "experiments/study/reproduce.h"
#include "experiments/workflows/settings.h"
#include "experiments/workflows/tune_run.h"
#include "experiments/workflows/verify_run.h"
#include "sim/keys.h"
#include "verification/summary.h"

namespace quadtune::study_detail {
namespace fs = std::filesystem;

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr std::array<const char*, 3> kTableChannels = {"roll", "pitch", "yaw"};  // phi, theta, psi
constexpr std::array<int, 3> kAttitudeChannels = {kChPhi, kChTheta, kChPsi};
constexpr std::size_t kCells = 21;  // 3 attitude channels x 7 metrics, cell = channel * 7 + metric
constexpr int kErrorMetrics = 6;    // RMSE .. ITSE; IAC (index 6) is the control effort

inline std::string num(double v) {
  std::string s;
  append_number(s, v);
  return s;
}

// "+12.3", "-4.0", "nan"; below 0.05 in size three decimals, so that a small change does not
// print as zero ("-0.003").
inline std::string pct(double v, int decimals = 1) {
  if (!std::isfinite(v)) return "nan";
  char b[48];
  std::snprintf(b, sizeof b, "%+.*f", std::abs(v) < 0.05 ? 3 : decimals, v);
  return b;
}
inline std::string interval(double lo, double hi) { return "[" + pct(lo) + ", " + pct(hi) + "]"; }
inline std::string g4(double v) {
  if (!std::isfinite(v)) return "nan";
  char b[48];
  std::snprintf(b, sizeof b, "%.4g", v);
  return b;
}

inline std::string ctrl(ControllerKind k) { return std::string(to_string(k)); }

struct Stop {};  // the stop flag was seen: unwind without committing

// Overrides in the loader's "--set" form, kept as (key, TOML value) so that a later one replaces.
using Overrides = std::vector<std::pair<std::string, std::string>>;

inline void put(Overrides& o, const std::string& key, const std::string& value) {
  for (auto& [k, v] : o)
    if (k == key) {
      v = value;
      return;
    }
  o.emplace_back(key, value);
}
inline Overrides merged(Overrides a, const Overrides& b) {
  for (const auto& [k, v] : b) put(a, k, v);
  return a;
}
inline std::vector<std::string> flatten(const Overrides& o) {
  std::vector<std::string> v;
  for (const auto& [k, val] : o) v.push_back(k + "=" + val);
  return v;
}

// Relative cost of one flight (ms single-threaded, measured: README "Tests, sanitizers,
// benchmarks"); only for the progress display's ETA.
inline long flight_units(ControllerKind k) {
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
  std::vector<TuneParameter> params;  // the searched keys and their boxes (result.best in this order)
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
    for (long r = 0; r < runs; ++r)
      f += records[static_cast<std::size_t>(r * nc + j)].status != RunStatus::kOk;
    return f;
  }
};

struct ConditionLevel {
  std::string factor;
  double level = 0.0;
  std::string level_text;         // written instead of the number when set (e.g. "torque", "gyro@0.03")
  std::string fel_arm = "tuned";  // tuned | learning (fixed hyperparameters shown to learn)
  std::string label() const { return level_text.empty() ? num(level) : level_text; }
  std::vector<AveragedCell> cells;                    // FEL vs PID, averaged over the trajectories
  long runs = 0, pid_failures = 0, fel_failures = 0;  // pooled over the trajectories
  std::string note;                                   // e.g. "learning rate clipped at 1"
  std::string by_trajectory_csv;                      // rows of conditions_by_trajectory.csv
};

struct Verdict {
  int sign = 0, opposite = 0, size = 0;  // of the 18 error cells
  int iac_sign = 0, iac_size = 0;        // of the 3 IAC cells
};

// The error cells (of 18) and IAC cells (of 3) whose interval agrees with the paper's table.
Verdict verdict_of(const std::vector<AveragedCell>& cells, const PaperTable& p);

// The conditions (conditions.md, the README): name, figure axis, what the level changes.
struct FactorInfo {
  const char* name;
  const char* xlabel;
  const char* what;
};
inline constexpr std::array<FactorInfo, 11> kFactors = {{
    {"noise_std", "attitude and position noise std (rad, m); both as tuned at 0.1",
     "(a) measurement noise: attitude and position std set to the level (the paper: 0.1), both controllers "
     "as tuned at 0.1"},
    {"pid_gain_scale", "PID gains (x the tuned gains); FEL built on the same scaled PID",
     "(b) a weaker baseline: every PID gain x the level, FEL's feedback part the same scaled PID, FEL's own "
     "parameters as tuned"},
    {"fel_learning_rate_scale", "FEL learning rate (x the tuned rates, clipped at 1)",
     "(c) FEL's learning rate: the tuned eta of every axis x the level (clipped at the paper's bound 1)"},
    {"retuned_noise_std", "attitude and position noise std (rad, m); both re-tuned at each level",
     "(d) measurement noise with both controllers re-tuned at each level (PID, then FEL on it)"},
    {"shipped_pid_gain_scale",
     "PID gains (x the hand-set gains of the experiment files); all else as shipped",
     "(e) a hand-set baseline: the experiment files as shipped (their gains and FEL settings come from "
     "earlier quadtune tune "
     "runs, the commands beside the values, not from this study), every PID gain x the level, for the PID "
     "and for FEL's feedback part"},
    {"actuator_lag", "actuator time constant (s); 1-step delay when > 0",
     "(f) actuator lag: a first-order lag of T and the torques with this time constant, and a transport "
     "delay when > 0; gains tuned "
     "without it"},
    {"inertia_factor", "plant Ix, Iy, Iz (x nominal)",
     "(g) inertia error: the plant's Ix, Iy, Iz x the level; gains tuned on the nominal plant"},
    {"disturbance_unit", "eq. 45-47 read as (0 acceleration, 1 torque)",
     "(h) the disturbance reading: eq. 45-47 as angular accelerations (I x value, today) or as torques (N "
     "m)"},
    {"prior_flights_on", "prior flights K (learning on during the held-out flight)",
     "(i) repeated flights: K training flights before each held-out flight, weights carried over, learning "
     "on during it; flown on "
     "the plant with an actuator lag and an inertia error (prior_actuator_lag, prior_inertia_factor)"},
    {"prior_flights_frozen", "prior flights K (weights frozen during the held-out flight)",
     "(j) as (i) with the weights frozen (eta = 0) during the held-out flight; K = 0 is FEL without "
     "learning"},
    {"derivative_source", "derivative source @ noise std",
     "(k) the D term's de/dt from the difference quotient, the gyro or the filtered difference, at each "
     "noise std (attitude and "
     "position; the gyro's too for gyro), the PID and FEL re-tuned in each cell"},
}};

// How condition_level flies a level: runs (0: [conditions] runs), FEL arm, level text, prior flights.
struct LevelOptions {
  long runs = 0;
  std::string arm = "tuned";
  std::string level_text;
  PriorFlights prior{};
};

// A tuning stage's training and validation seed counts (0: [tune]'s) and explicit parameters
// (replacing the space's entries for the same keys: bounds and start).
struct StageOptions {
  long train = 0, validation = 0;
  std::vector<ParamSetting> params;
};

// The study's controllers: all three (the main campaigns), PID and FEL (the conditions).
inline const std::vector<ControllerKind> kAllKinds = {ControllerKind::kPid, ControllerKind::kFuzzyPid,
                                                      ControllerKind::kFel};
inline const std::vector<ControllerKind> kPidFel = {ControllerKind::kPid, ControllerKind::kFel};

// The experiment's own noise is `level` (the main study's tuning is then the re-tuning at it).
inline bool is_base_noise(double level, const Scenario& s) {
  return level == s.noise.attitude_std_rad && level == s.noise.position_std_m;
}
// The study's messages between ranks (study_ranks.cpp); with no comm (one process) every call
// only does the local part. Every wait of a rank other than 0 starts with a broadcast from rank 0
// whose first byte says what follows, so that rank 0 can always end the study: a rank that is
// waiting for its next step receives the end instead.
class StudyRanks {
 public:
  explicit StudyRanks(CampaignComm* comm) : comm_(comm) {}
  bool root() const;
  int size() const;
  CampaignComm* comm() const { return comm_; }
  // Every rank reached this step (e.g. built the same tuning stage from its files); rank 0 throws
  // the error of a rank that did not.
  void sync();
  // Runs [first, last) of a campaign: this rank's contiguous share flown by fly(a, b), every
  // share gathered to rank 0 and all records sent back to every rank, in run order. Rank 0
  // throws its own error first, then that of the lowest rank that failed.
  std::vector<RunRecord> fly_batch(long first, long last, std::size_t n_draws,
                                   const std::function<std::vector<RunRecord>(long, long)>& fly);
  // A tuning stage's outcome, rank 0's on every rank: the best point and the training scores
  // that later steps read (the rest of a TuneResult is for rank 0's files only).
  void share_stage(TuneResult& r);
  // Rank 0, once: the study ended ('d' done, 's' stopped, 'a' failed); the others wait for it
  // after their last step (end_wait: Stop for 's', StudyRanksEnded for 'a').
  void end(char how);
  void end_wait();
  // A rank other than 0 whose step threw: answers rank 0 (its error for every gather) until rank
  // 0 ends the study.
  void drain(const std::string& error, bool bad_input);

 private:
  std::string receive();  // ranks other than 0: rank 0's next message (throws on an end)
  CampaignComm* comm_;
  bool ended_ = false;
};

// The study's state and steps; one instance per run_reproduce. Stop unwinds it without committing.
// `folder` is null on ranks other than 0: they write nothing and skip the steps that only write
// (tables, figures, README, manifest).
class Study {
 public:
  Study(const ReproduceOptions& o, OutputFolder* folder, StudyRanks& ranks)
      : o_(o), c_(o.config), folder_(folder), ranks_(ranks) {}

  ReproduceOutcome run();

 private:
  // Progress ------------------------------------------------------------------------------
  void report(const std::string& detail) {
    if (o_.progress)
      o_.progress(done_, std::max(total_, done_), label_ + (detail.empty() ? "" : ", " + detail));
  }
  void check_stop() {  // rank 0 decides; the others learn it at their next step (StudyRanks)
    if (ranks_.root() && o_.stop && o_.stop->load()) throw Stop{};
  }
  bool root() const { return ranks_.root(); }
  long n_train() const { return c_.tune.train_seed_count * static_cast<long>(c_.tune.mass_factors.size()); }
  long n_validation() const {
    return c_.tune.validation_seed_count * static_cast<long>(c_.tune.mass_factors.size());
  }
  long tune_units(long budget, ControllerKind k) const {
    return (budget * n_train() + 2 * n_validation()) * flight_units(k);
  }
  long campaign_units(long runs, const std::vector<ControllerKind>& ks) const {
    long u = 0;
    for (auto k : ks) u += runs * flight_units(k);
    return u;
  }
  void mkdir(const std::string& dir) {
    if (!folder_) return;
    std::error_code ec;
    fs::create_directories(folder_->path(dir), ec);
    if (ec) throw std::runtime_error(folder_->shown(dir).string() + ": cannot create: " + ec.message());
  }
  double since_start() const {
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0_).count();
  }
  // seconds_[what]: the wall time since t.
  void stamp(const std::string& what, std::chrono::steady_clock::time_point t) {
    seconds_[what] = std::chrono::duration<double>(std::chrono::steady_clock::now() - t).count();
  }

  // The run, in order (reproduce.cpp) -------------------------------------------------------
  Experiment load_inputs();
  void check_held_out() const;
  void plan();
  long plan_model_error();
  void tune_all(const std::string& position_name);  // study_stages.cpp
  void verify_all();                                // study_stages.cpp
  void tables(ReproduceOutcome& out);               // study_tables.cpp
  void run_conditions();                            // study_conditions.cpp

  // Steps -----------------------------------------------------------------------------------
  TunedStage tune_stage(const std::string& name, const std::string& dir, const fs::path& experiment,
                        ControllerKind k, const std::string& space, long budget, const Overrides& base,
                        const StageOptions& seeds = {});
  CampaignResult campaign(const std::string& name, const std::string& dir, std::size_t traj,
                          const std::vector<ControllerKind>& kinds, const std::vector<Overrides>& overrides,
                          long runs, bool runs_csv, const PriorFlights& prior = {});
  void campaign_setup(CampaignResult& cr, std::size_t traj, const std::vector<ControllerKind>& kinds,
                      const std::vector<Overrides>& overrides, const PriorFlights& prior);
  std::vector<std::string> fly_or_reuse(const CampaignResult& cr);
  void fly_missing(const CampaignResult& cr, const std::vector<std::string>& keys,
                   const std::vector<ControllerKind>& missing, const std::vector<Scenario>& missing_bases);
  void campaign_outputs(CampaignResult& cr, const std::vector<std::string>& keys, bool runs_csv);
  void log_campaign(const CampaignResult& cr, std::size_t traj, const std::vector<Overrides>& overrides,
                    bool runs_csv, std::chrono::steady_clock::time_point t_start);
  void write_params_files(std::size_t i);
  std::vector<AveragedCell> averaged(const std::vector<const CampaignResult*>& cs, ControllerKind b,
                                     ControllerKind c, const std::string& tag) const;
  void figure_flights(const CampaignResult& cr);
  void draw_figures();
  ConditionLevel condition_level(const std::string& factor, double level, const std::vector<Overrides>& pid,
                                 const std::vector<Overrides>& fel, const std::string& note,
                                 const LevelOptions& opt = {});
  void model_error_conditions();  // study_model_error.cpp
  void both_arms(const std::string& factor, double level, const std::string& text, const Overrides& extra,
                 const std::vector<Overrides>& pid, const std::vector<Overrides>& fel, long runs,
                 const PriorFlights& prior);
  void prior_flight_conditions();
  void derivative_conditions();
  Overrides learning_arm() const;
  std::vector<ParamSetting> fuzzy_near_pid(const Scenario& pid) const;  // study_stages.cpp
  StageOptions fuzzy_start(std::size_t traj, const fs::path& file);
  static std::string ki_ratio(const Scenario& pid);
  Overrides lag(double time_constant) const;
  Overrides inertia(std::size_t traj, double factor) const;
  void table3();
  std::string level_verdict(const ConditionLevel& L) const;  // study_model_error.cpp
  std::string per_flight_spread() const;
  std::string per_trajectory_rmse(ControllerKind b, ControllerKind c) const;
  void readme_fel_position(std::ostringstream& o) const;
  void readme_table3(std::ostringstream& o) const;
  void noise_conditions();
  void gain_sweep(const std::string& factor, const std::vector<double>& scales,
                  const std::vector<const Scenario*>& from, const std::vector<Overrides>& pbase,
                  const std::vector<Overrides>& fbase);
  void learning_rate_conditions();
  void retuned_noise_conditions();
  std::string table_csv(const std::vector<AveragedCell>& cells, const PaperTable& p) const;
  std::string table_md(const std::string& title, const std::vector<AveragedCell>& cells, const PaperTable& p,
                       const std::string& versus) const;
  std::string by_trajectory(const std::vector<CampaignResult>& cs, ControllerKind b, ControllerKind c,
                            const PaperTable& p, bool markdown) const;
  void conditions_outputs();
  struct Figure {
    std::string data, png, script;  // the data file (removed once drawn), the PNG, its gnuplot script
  };
  Figure condition_figure(const std::string& factor, const std::string& xlabel,
                          const std::vector<const ConditionLevel*>& levels);
  void draw_figures_here(const std::vector<Figure>& figures);  // in one gnuplot, in the folder's top
  nlohmann::json manifest() const;
  static Overrides scaled_pid(const Scenario& from, double s);
  Overrides scaled_learning_rate(std::size_t t, double m, bool* clipped) const;
  Overrides noise(double level) const {
    return {{"noise.attitude_std", num(level)}, {"noise.position_std", num(level)}};
  }

  // README.md (study_readme.cpp), section by section ----------------------------------------
  std::string readme() const;
  void readme_head(std::ostringstream& o) const;
  void readme_tuning(std::ostringstream& o) const;
  void readme_verification(std::ostringstream& o) const;
  void readme_findings(std::ostringstream& o) const;
  void readme_sentence(std::ostringstream& o, const std::vector<AveragedCell>& t, const PaperTable& p,
                       const Verdict& v, const std::string& base) const;
  void readme_conditions(std::ostringstream& o) const;
  void readme_best_condition(std::ostringstream& o) const;
  void readme_disagreement(std::ostringstream& o) const;
  void readme_open_values(std::ostringstream& o) const;
  void readme_files(std::ostringstream& o) const;
  std::string trajectory_list() const;

  const ReproduceOptions& o_;
  const StudyConfig& c_;
  OutputFolder* folder_;
  StudyRanks& ranks_;
  std::chrono::steady_clock::time_point t0_ = std::chrono::steady_clock::now();
  long done_ = 0, total_ = 0;
  std::string label_;
  int stage_no_ = 0, stages_ = 0;  // the step shown by the progress line, of how many
  std::string step(const std::string& what) {
    ++stage_no_;
    return "step " + std::to_string(stage_no_) + "/" + std::to_string(std::max(stages_, stage_no_)) + ": " +
           what;
  }

  std::vector<Experiment> shipped_;  // one per trajectory, as shipped (pid)
  std::vector<std::string> traj_;    // their names
  TunedStage position_;
  Overrides pos_;                                  // the tuned k1..k6
  std::vector<TunedStage> pid_, fuzzy_, fel_;      // per trajectory
  std::vector<std::string> fuzzy_start_;           // per trajectory: where the fuzzy search started, and why
  std::vector<std::vector<Overrides>> main_over_;  // per trajectory: pid, fuzzy_pid, fel's complete overrides
  std::vector<Overrides> pid_base_, fel_base_;     // per trajectory: main_over_[i][0], main_over_[i][2]
  std::vector<CampaignResult> main_;               // per trajectory: pid, fuzzy_pid, fel
  std::vector<AveragedCell> table1_, table2_, table3_;
  std::vector<ConditionLevel> levels_;
  std::map<std::string, std::vector<double>> skipped_;  // gain sweeps: the levels not flown
  std::map<std::string, std::vector<RunRecord>>
      flights_;  // (configuration hash | campaign draws) -> runs 0..n-1
  nlohmann::json stage_log_ = nlohmann::json::array(), campaign_log_ = nlohmann::json::array();
  nlohmann::json seconds_ = nlohmann::json::object();
  std::vector<std::string> figure_errors_;
  long flown_ = 0, reused_ = 0;  // campaign flights flown / taken from earlier campaigns
};

}  // namespace quadtune::study_detail

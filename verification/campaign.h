// Monte Carlo verification: a campaign flies every controller on the same N drawn scenarios
// (common random numbers) and reduces each flight to its metrics at once (memory flat in N).
//
// Run i of a campaign with seed S: seed_i = derive_seed(S, i) (sim/rng.h). The simulator derives
// the measurement-noise, velocity-noise and FEL-initialisation streams from seed_i by name; the
// campaign draws the mass factor and the weight-change time from the stream "mass_draw" of seed_i.
// So each source has its own stream, adding one never shifts another, every controller flies run
// i with the same noise, mass and disturbance, and `quadtune simulate --seed seed_i --set
// plant.true_mass_factor=... --set weight_change.time=...` replays run i alone.
#pragma once

#include <atomic>
#include <cstdint>
#include <functional>
#include <span>
#include <string>
#include <vector>

#include "sim/simulator.h"
#include "verification/prior_flights.h"

namespace quadtune {

// How a run's true mass factor (true mass / nominal, from t = 0) is drawn.
struct MassDistribution {
  enum class Kind { kList, kUniform, kNormal };
  Kind kind = Kind::kList;
  std::vector<double> list{1.0};  // kList: cycled over runs (run i takes list[i % size])
  double lo = 0.9, hi = 1.1;      // kUniform range; kNormal truncation bounds
  double mean = 1.0, std = 0.05;  // kNormal (truncated to [lo, hi] by rejection)
  bool IsValid(std::string* error) const;
  std::string describe() const;
};

// How a run's weight-change time is drawn: fixed (the experiment's) or uniform in [lo, hi].
struct TimeDistribution {
  bool uniform = false;
  double lo = 0.0, hi = 0.0;  // s
  bool IsValid(std::string* error) const;
};

enum class CiMethod { kT, kBca, kBoth };

// The bounds of the settings that count runs, declared once: CampaignSettings::IsValid, the
// [verify] table of an experiment file (experiments/workflows/settings.cpp), paper.toml's verify
// tables (experiments/study) and the verify command's flags (experiments/cli/verify.cpp) read them.
inline constexpr long kMinRuns = 1;          // runs (and max_runs) per controller
inline constexpr long kMaxRuns = 100000000;  // 10^8: runs.csv keeps 42 rows per run and controller
inline constexpr long kMinBatch = 1;         // runs per batch
inline constexpr long kMaxBatch = 1000000;

struct CampaignSettings {
  std::vector<ControllerKind> controllers{ControllerKind::kPid, ControllerKind::kFuzzyPid,
                                          ControllerKind::kFel};
  long runs = 100;         // in [kMinRuns, kMaxRuns]
  std::uint64_t seed = 1;  // campaign seed
  MassDistribution mass{};
  TimeDistribution weight_change_time{};
  bool noise = true;  // measurement noise on/off
  double noise_scale =
      1.0;  // multiplies the experiment's noise stds (position, attitude, velocity, gyro rate)
  bool disturbances = true;
  double confidence = 0.95;
  CiMethod ci = CiMethod::kBoth;
  int bootstrap_resamples = 2000;  // BCa and paired comparisons
  long batch = 50;               // runs per checkpoint / sequential-stopping batch, in [kMinBatch, kMaxBatch]
  double until_halfwidth = 0.0;  // > 0: add batches until every half-width < X |mean| or max_runs
  long max_runs = 0;
  // FEL's training flights before each held-out flight (verification/prior_flights.h); their
  // seeds come from the run seed's stream "prior_flights", so they shift no other draw.
  PriorFlights prior{};
  bool IsValid(std::string* error) const;
};

// The drawn conditions of run i (the same for every controller).
struct RunDraw {
  long run = 0;
  std::uint64_t seed = 0;
  double mass_factor = 1.0;
  double weight_change_time = 0.0;
};
RunDraw draw_run(const CampaignSettings& c, const Scenario& base, long run);

// base[controller] is the experiment as loaded for that controller (its --params-for file).
// Scenario of run i for controller j.
Scenario run_scenario(const CampaignSettings& c, const Scenario& base, const RunDraw& d);

// One flight reduced to what runs.csv keeps.
struct RunRecord {
  RunDraw draw;
  int controller = 0;  // index into CampaignSettings::controllers
  RunStatus status = RunStatus::kOk;
  double t_end = 0.0;
  Metrics metrics{};
  int prior_diverged = 0;  // of the run's prior flights (CampaignSettings::prior), how many diverged
};

// Flies runs [first, last) of every controller (each held-out flight after its prior flights), in parallel
// over (run, controller) with OpenMP; records indexed by (run - first) * n_controllers + controller, whatever
// the thread count. `flights_done`, when given, is incremented as each flight lands (for a progress
// display; it never changes a record).
std::vector<RunRecord> fly_runs(const CampaignSettings& c, const std::vector<Scenario>& bases, long first,
                                long last, int threads, std::atomic<long>* flights_done = nullptr);

}  // namespace quadtune

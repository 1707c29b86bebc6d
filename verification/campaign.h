// Monte Carlo verification: a campaign flies every controller on the same N drawn scenarios
// (common random numbers) and reduces each flight to its metrics at once (memory flat in N).
//
// Run i of a campaign with seed S: seed_i = derive_seed(S, i) (sim/rng.h). The simulator derives
// the measurement-noise, velocity-noise and FEL-initialisation streams from seed_i by name; the
// campaign draws the mass factor and the weight-change time from the stream "mass_draw" of seed_i,
// and every other drawn key (KeyDraw, --draw KEY=...) from its own stream "draw/<key>" of seed_i.
// So each source has its own stream, adding one never shifts another, every variant flies run
// i with the same noise, mass, drawn keys and disturbance, and `quadtune simulate --seed seed_i
// --set plant.true_mass_factor=... --set weight_change.time=... --set KEY=...` replays run i alone.
//
// A campaign compares variants: each is a controller with its own override files and a name
// (CampaignSettings::variants); `--controllers pid,fel` is the shorthand for variants named after
// their controllers.
#pragma once

#include <atomic>
#include <cstdint>
#include <functional>
#include <limits>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "sim/keys.h"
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

// A drawn experiment key: `--draw KEY=SPEC` and [verify.draw] (KEY = "SPEC"), SPEC one of
//   uniform:LO:HI               uniform in [LO, HI]
//   normal:MEAN:STD[:LO:HI]     normal, truncated to [LO, HI] by rejection when bounds are given
//   list:A,B,...                run i takes the (i mod n)-th value (cycled, like mass_factors)
// for any numeric key of the registry (sim/keys.h) or element of a vector key (an integer key
// takes the drawn value rounded to the nearest integer: what is recorded). Run i's value comes
// from the stream "draw/<key name>" of seed_i (one uniform, or normals until one is accepted), so
// adding or removing a draw never shifts another. The drawn value replaces the key's value in
// every variant's scenario of that run, before the campaign's own settings act (noise_scale
// multiplies a drawn noise std). experiment.seed is not drawn (the run seed is derived).
// plant.true_mass_factor and weight_change.time are not KeyDraws: they set CampaignSettings::mass and
// weight_change_time (stream "mass_draw"), see CampaignSettings::add_draw.
struct KeyDraw {
  enum class Kind { kList, kUniform, kNormal };
  KeyRef key;
  Kind kind = Kind::kUniform;
  std::vector<double> list;  // kList
  double lo = -std::numeric_limits<double>::infinity(), hi = std::numeric_limits<double>::infinity();
  double mean = 0.0, std = 1.0;  // kNormal
  std::string spec;              // as written, e.g. "uniform:0.002:0.003"
  std::string name() const { return key.name(); }
  // The support lies in the key's allowed range; a normal that needs bounds has them; the
  // truncation window holds >= 0.1 % of the normal's mass.
  bool IsValid(std::string* error) const;
  double sample(std::uint64_t run_seed, long run) const;
};
// Parses KEY and SPEC (above). Throws std::invalid_argument naming the text and what is allowed.
KeyDraw parse_key_draw(std::string_view key, std::string_view spec);

enum class CiMethod { kT, kBca, kBoth };

// The bounds of the settings that count runs, declared once: CampaignSettings::IsValid, the
// [verify] table of an experiment file (experiments/workflows/settings.cpp), paper.toml's verify
// tables (experiments/study) and the verify command's flags (experiments/cli/verify.cpp) read them.
inline constexpr long kMinRuns = 1;          // runs (and max_runs) per controller
inline constexpr long kMaxRuns = 100000000;  // 10^8: runs.csv keeps 42 rows per run and controller
inline constexpr long kMinBatch = 1;         // runs per batch
inline constexpr long kMaxBatch = 1000000;

// A variant's name: letters, digits, '_', '-', '.', at most 40 characters (it names folders and
// appears in every file); a controller's name only for that controller.
bool valid_variant_name(std::string_view name, std::string* error);

struct CampaignSettings {
  // One entry per variant, in comparison order (earlier = baseline).
  std::vector<ControllerKind> controllers{ControllerKind::kPid, ControllerKind::kFuzzyPid,
                                          ControllerKind::kFel};
  // The variants' names, one per controllers entry, unique; empty: each controller's own name
  // (then each controller at most once).
  std::vector<std::string> variants;
  std::vector<KeyDraw> draws;  // drawn keys, each key once, in the order given (runs.csv columns)
  long runs = 100;             // in [kMinRuns, kMaxRuns]
  std::uint64_t seed = 1;      // campaign seed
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
  std::string variant_name(std::size_t j) const;  // variants[j], or controllers[j]'s name
  // Adds a draw: plant.true_mass_factor sets `mass` (any SPEC; as for any key > 0, a normal
  // needs LO:HI), weight_change.time sets `weight_change_time` (uniform:LO:HI only: its
  // draw is the first uniform of the stream "mass_draw"), any other key is appended to `draws`.
  // Throws std::invalid_argument for a key drawn twice or a SPEC the key does not take.
  void add_draw(const KeyDraw& d);
};

// The drawn conditions of run i (the same for every controller).
struct RunDraw {
  long run = 0;
  std::uint64_t seed = 0;
  double mass_factor = 1.0;
  double weight_change_time = 0.0;
  std::vector<double> values;  // CampaignSettings::draws' values, in their order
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

// Checks the scenarios of runs [first, last) of every variant; throws std::invalid_argument
// "<variant>, run <i>: <why>; drawn: <key>=<value>, ..." for the first invalid one. Without drawn
// keys only run `first`: every run is valid when one is (the other draws only set a seed, a mass
// factor > 0 and a time); drawn keys may combine into an invalid scenario (thrust_max below
// thrust_min), so then every run.
void check_runs(const CampaignSettings& c, const std::vector<Scenario>& bases, long first, long last);

// Flies runs [first, last) of every controller (each held-out flight after its prior flights), in parallel
// over (run, controller) with OpenMP; records indexed by (run - first) * n_controllers + controller, whatever
// the thread count. `flights_done`, when given, is incremented as each flight lands (for a progress
// display; it never changes a record).
std::vector<RunRecord> fly_runs(const CampaignSettings& c, const std::vector<Scenario>& bases, long first,
                                long last, int threads, std::atomic<long>* flights_done = nullptr);

}  // namespace quadtune

// Tuning a controller: a parameter space of experiment keys, training and validation scenario
// sets, the objective of tuning/objective.h and a search of tuning/search.h. Every candidate flies
// every training scenario through simulate_batch() (the one path), so the cost is a deterministic
// function of the parameters, identical for any thread count.
#pragma once

#include <cstdint>
#include <functional>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "sim/keys.h"
#include "sim/simulator.h"
#include "tuning/constraint.h"
#include "tuning/objective.h"
#include "tuning/search.h"

namespace quadtune {

// A named parameter space: `position` (k1..k6), `pid` (the 9 gains), `fuzzy_pid` (its ranges and
// scalings, 18), `fel` (learning rates, output scale, output-layer initial range: 5), `fel+pid`
// (`fel` and its feedback gains). Bounds: each key's TuneRange (sim/keys.cpp).
struct NamedSpace {
  std::string name;
  std::string doc;
  std::vector<std::string> keys;  // key refs, e.g. "attitude.fel.learning_rate[0]"
};
const std::vector<NamedSpace>& named_spaces();
const NamedSpace* find_space(std::string_view name);
// The space used when none is named: `fel` for fel, `pid` for pid, `fuzzy_pid` for fuzzy_pid.
std::string default_space(ControllerKind k);

// One parameter as the user wrote it ([[tune.param]] or --param KEY=LO:HI[:log]); unset fields
// come from the key's TuneRange and the experiment's value.
struct ParamSetting {
  std::string key;
  std::optional<double> lo, hi, start;
  std::optional<bool> log;
  std::string origin;  // where it was written (file:line or --param), for messages
};

struct TuneParameter {
  KeyRef key;
  double lo = 0, hi = 0, start = 0;
  bool log = false;
};

// What a [tune] section and the flags of `quadtune tune` set. Defaults documented in README.
struct TuneSettings {
  std::vector<std::string> spaces;   // named spaces (empty: default_space of the controller)
  std::vector<ParamSetting> params;  // explicit parameters (added to, or replacing, a space's)
  ObjectiveOptions objective{};
  std::int64_t train_seed_first = 101;  // training seeds: first .. first + count - 1
  long train_seed_count = 16;
  std::int64_t validation_seed_first = 201;  // disjoint from training (checked)
  long validation_seed_count = 64;
  std::vector<double> mass_factors{1.0};  // true mass / nominal; each seed flies each factor
  std::vector<std::string>
      experiments;  // further experiment files (other trajectories), relative to the experiment
  std::string algorithm = "GN_DIRECT_L";      // global stage
  std::string local_algorithm = "LN_BOBYQA";  // polish from the global best ("none": no polish)
  long budget = 200;                          // evaluations over all stages
  double max_time_s = 0.0;                    // 0: no limit
  std::uint64_t seed = 1;                     // nlopt::srand
  std::vector<Constraint> constraints;        // [tune] constraints / --constraint (none: unconstrained)
  bool IsValid(std::string* error) const;     // seeds, counts, factors, overlap
};

// Resolves spaces and explicit parameters into bounds and starts on `base` (the experiment as
// loaded, with --params and --set). Throws std::invalid_argument naming the key or setting: unknown
// or non-numeric key, one the registry marks not tunable, no bounds, lo >= hi, log with lo <= 0,
// start outside the bounds.
std::vector<TuneParameter> resolve_parameters(const TuneSettings& t, ControllerKind controller,
                                              const Scenario& base);

// The training or validation set: every base scenario (one per experiment file) x seed x mass factor.
std::vector<Scenario> scenario_set(const std::vector<Scenario>& bases, std::int64_t seed_first,
                                   long seed_count, const std::vector<double>& mass_factors);

// Writes x into a copy of each scenario.
void apply(const std::vector<TuneParameter>& params, std::span<const double> x, Scenario& s);

// A candidate scored on a scenario set.
struct SetScore {
  double cost = 0;            // the aggregated objective
  long n_diverged = 0;        // flights that diverged
  long n_invalid = 0;         // flights the candidate could not start (invalid parameters)
  std::vector<double> costs;  // per scenario
  std::vector<double> terms;  // per scenario and term (scenario-major), the Ceres residuals
  std::array<std::array<double, 7>, kNumChannels> mean_metrics{};  // over ok flights (NaN if none)
  // Per constraint (tuning/constraint.h): g over the completed flights, and c (<= 0: feasible).
  std::vector<double> constraint_values, constraint_violations;
  bool feasible() const;  // every c <= 0 (true without constraints)
};
// The scenarios of `set` with x applied that a candidate can start (Scenario::IsValid), in set
// order: what score() flies. `valid[i]`: whether set[i] is among them.
std::vector<Scenario> candidate_scenarios(const std::vector<Scenario>& set, const std::vector<TuneParameter>& params,
                                          std::span<const double> x, std::vector<bool>* valid);

// Who flies a candidate's scenarios for score(). None (nullptr): simulate_batch in this process.
// experiments/workflows/tune_ranks.h spreads them over MPI ranks, each of which builds the same
// candidate_scenarios from the same problem. Each result depends on its scenario alone, so the
// scores are the same bytes whoever flies them.
class SetFlier {
 public:
  virtual ~SetFlier() = default;
  // One result per scenario of `flown` (= candidate_scenarios(set, params, x)), in order.
  // `set_index`: 0 for the problem's training set, 1 for its validation set.
  virtual std::vector<RunResult> fly(int set_index, std::span<const double> x,
                                     const std::vector<Scenario>& flown, int threads) = 0;
};

SetScore score(const std::vector<Scenario>& set, const std::vector<TuneParameter>& params,
               std::span<const double> x, const ObjectiveOptions& o, int threads,
               std::span<const Constraint> constraints = {}, SetFlier* flier = nullptr, int set_index = 0);

struct TuneProblem {
  std::vector<Scenario> training, validation;
  std::vector<TuneParameter> params;
  ObjectiveOptions objective{};
  SearchOptions search{};
  int threads = 0;  // 0: OpenMP's default
  // Score every new best on the validation set too (TuneEvaluation::validation_cost); costs
  // validation.size() flights per new best.
  bool validate_bests = false;
  // Feasible iff each holds on the training set; the search gets them natively or as the
  // penalty of tuning/constraint.h (search.n_constraints is set from them).
  std::vector<Constraint> constraints;
  SetFlier* flier = nullptr;  // who flies the candidates' scenarios (none: this process)
};

struct TuneResult {
  SearchSummary search;
  std::vector<double> start, best;
  SetScore train_start, train_best, validation_start, validation_best;
  double wall_seconds = 0;
  // With TuneProblem::validate_bests: every new best in order (the first evaluation is one).
  struct Best {
    long index = 0;  // EvaluationRecord::index
    double cost = 0, validation_cost = 0;
  };
  std::vector<Best> bests;
  long validation_flights = 0;  // bests.size() x validation.size(): what validating them costs
  long replayed = 0;            // evaluations answered from the record (run_tuning's `replay`)
  long flights_flown = 0;       // training and validation flights of the search flown by this call
};

// Runs the search; `observe` sees every evaluation in order (history.csv).
TuneResult run_tuning(const TuneProblem& p, const EvaluationObserver& observe = {});

// One evaluation as recorded for `tune --resume`: enough to answer the objective again bit for
// bit (the residuals only when a Ceres stage may ask for them) and to write its history row.
struct RecordedEvaluation {
  std::vector<double> x;                  // physical, as the search asked for it
  Evaluation eval;                        // cost, n_diverged, residuals (empty unless recorded)
  std::vector<double> terms;              // aggregate_terms of the training set, one per objective term
  std::optional<double> validation_cost;  // a new best's validation cost (validate_bests)
};

// What run_tuning's observer sees after every evaluation, in order.
struct TuneEvaluation {
  const EvaluationRecord& search;
  std::span<const double> terms;          // aggregate_terms of this evaluation (training set)
  std::optional<double> validation_cost;  // a new best with validate_bests: its validation cost
  bool replayed = false;                  // answered from the record, not flown
  double wall_seconds = 0;                // the training flights (0 when replayed)
  double validation_seconds = 0;          // the validation flights (0 when none or replayed)
};
using TuneObserver = std::function<void(const TuneEvaluation&)>;

// The search with a record to replay (tune --resume): while the k-th evaluation asks for exactly
// the x of replay[k] (bit for bit), the objective answers with the recorded evaluation (and a new
// best with its recorded validation cost) instead of flying; from the first mismatch or the end
// of the record on, every evaluation is flown. The search being deterministic (tuning/search.h),
// the result is the one an uninterrupted search would give.
TuneResult run_tuning(const TuneProblem& p, const TuneObserver& observe,
                      std::span<const RecordedEvaluation> replay);

// "NLopt x.y.z, Ceres a.b.c" (for manifests).
std::string tuning_library_versions();

}  // namespace quadtune

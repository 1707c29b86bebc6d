#include "tuning/tune.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstring>
#include <limits>
#include <sstream>
#include <stdexcept>

namespace quadtune {
namespace {

std::vector<NamedSpace> build_spaces() {
  std::vector<std::string> position, pid, fuzzy, fel;
  for (int i = 1; i <= 6; ++i) position.push_back("position_controller.k" + std::to_string(i));
  for (const char* a : {"phi", "theta", "psi"}) {
    for (const char* g : {"kp", "ki", "kd"}) pid.push_back(std::string("attitude.pid.") + a + "." + g);
    for (const char* f : {"kp_min", "kp_max", "kd_min", "kd_max", "e_max", "de_max"})
      fuzzy.push_back(std::string("attitude.fuzzy_pid.") + a + "." + f);
  }
  for (int i = 0; i < 3; ++i) fel.push_back("attitude.fel.learning_rate[" + std::to_string(i) + "]");
  fel.push_back("attitude.fel.output_scale");
  fel.push_back("attitude.fel.init_output_range");
  std::vector<std::string> fel_pid = fel;
  fel_pid.insert(fel_pid.end(), pid.begin(), pid.end());
  return {
      {"position", "backstepping gains k1..k6 (eq. 22-24)", position},
      {"pid", "the 9 PID gains of eq. 38 (kp, ki, kd per axis)", pid},
      {"fuzzy_pid", "the fuzzy PID's gain ranges and universes per axis (18)", fuzzy},
      {"fel", "FEL learning rates per axis, output scale, output-layer initial range (5)", fel},
      {"fel+pid", "`fel` and FEL's feedback PID gains (14)", fel_pid},
  };
}

}  // namespace

const std::vector<NamedSpace>& named_spaces() {
  static const std::vector<NamedSpace> spaces = build_spaces();  // immutable
  return spaces;
}

const NamedSpace* find_space(std::string_view name) {
  for (const auto& s : named_spaces())
    if (s.name == name) return &s;
  return nullptr;
}

std::string default_space(ControllerKind k) { return std::string(to_string(k)); }

bool TuneSettings::IsValid(std::string* error) const {
  auto fail = [&](const std::string& m) {
    if (error) *error = m;
    return false;
  };
  for (const auto& s : spaces)
    if (!find_space(s)) {
      std::string list;
      for (const auto& n : named_spaces()) list += (list.empty() ? "" : ", ") + n.name;
      return fail("space: found \"" + s + "\", expected one of " + list);
    }
  if (budget < 1) return fail("budget: found " + std::to_string(budget) + ", expected an integer >= 1");
  if (!(max_time_s >= 0.0)) return fail("max_time: found " + number_text(max_time_s) + ", expected >= 0 (s)");
  if (train_seed_first < 0 || train_seed_count < 1)
    return fail("train seeds: expected first >= 0 and count >= 1");
  if (validation_seed_first < 0 || validation_seed_count < 1)
    return fail("validation seeds: expected first >= 0 and count >= 1");
  const std::int64_t t0 = train_seed_first, t1 = train_seed_first + train_seed_count - 1;
  const std::int64_t v0 = validation_seed_first, v1 = validation_seed_first + validation_seed_count - 1;
  if (t0 <= v1 && v0 <= t1)
    return fail("validation seeds " + std::to_string(v0) + ".." + std::to_string(v1) +
                " overlap the training seeds " + std::to_string(t0) + ".." + std::to_string(t1) +
                ": expected disjoint sets (validation must be held out)");
  if (mass_factors.empty()) return fail("mass_factors: empty, expected at least one factor (e.g. [1.0])");
  for (double m : mass_factors)
    if (!(std::isfinite(m) && m > 0.0))
      return fail("mass_factors: found " + number_text(m) + ", expected finite numbers > 0");
  std::string sub;
  if (!objective.IsValid(&sub)) return fail(sub);
  return true;
}

std::vector<TuneParameter> resolve_parameters(const TuneSettings& t, ControllerKind controller,
                                              const Scenario& base) {
  std::vector<ParamSetting> wanted;
  const std::vector<std::string> spaces =
      t.spaces.empty() && t.params.empty() ? std::vector<std::string>{default_space(controller)} : t.spaces;
  for (const auto& name : spaces) {
    const NamedSpace* sp = find_space(name);
    if (!sp) throw std::invalid_argument("--space " + name + ": unknown space");
    for (const auto& k : sp->keys) wanted.push_back({k, {}, {}, {}, {}, "space " + name});
  }
  // An explicit parameter replaces the same key from a space, else it is added.
  for (const auto& p : t.params) {
    auto it =
        std::find_if(wanted.begin(), wanted.end(), [&](const ParamSetting& w) { return w.key == p.key; });
    if (it != wanted.end())
      *it = p;
    else
      wanted.push_back(p);
  }
  std::vector<TuneParameter> out;
  for (const auto& w : wanted) {
    const std::string who = w.origin.empty() ? w.key : w.origin + ": " + w.key;
    KeyRef ref;
    try {
      ref = parse_key_ref(w.key);
    } catch (const std::invalid_argument& e) {
      throw std::invalid_argument(w.origin.empty() ? e.what() : w.origin + ": " + e.what());
    }
    if (!ref.spec->not_tunable.empty())
      throw std::invalid_argument(who + ": not tunable (" + ref.spec->not_tunable + ")");
    for (const auto& o : out)
      if (o.key.spec == ref.spec && o.key.index == ref.index)
        throw std::invalid_argument(who + ": given twice");
    TuneParameter p;
    p.key = ref;
    const auto& def = ref.spec->tune;
    if ((!w.lo || !w.hi) && !def)
      throw std::invalid_argument(who + ": no default search range; give bounds, e.g. --param " + ref.name() +
                                  "=LO:HI");
    p.lo = w.lo ? *w.lo : def->lo;
    p.hi = w.hi ? *w.hi : def->hi;
    p.log = w.log ? *w.log : (def ? def->log : false);
    p.start = w.start ? *w.start : get_number(base, ref);
    if (!(std::isfinite(p.lo) && std::isfinite(p.hi) && p.lo < p.hi))
      throw std::invalid_argument(who + ": bounds LO:HI = " + number_text(p.lo) + ":" + number_text(p.hi) +
                                  ", expected finite LO < HI");
    if (p.log && !(p.lo > 0.0))
      throw std::invalid_argument(who + ": log scale needs LO > 0, found LO = " + number_text(p.lo));
    const KeyRange& r = ref.spec->range;
    if (!r.contains(p.lo) || !r.contains(p.hi))
      throw std::invalid_argument(who + ": bounds " + number_text(p.lo) + ":" + number_text(p.hi) +
                                  " leave the key's allowed values (" + ref.spec->allowed() + ")");
    if (!(p.start >= p.lo && p.start <= p.hi))
      throw std::invalid_argument(who + ": start " + number_text(p.start) + " lies outside the bounds [" +
                                  number_text(p.lo) + ", " + number_text(p.hi) +
                                  "] (the experiment's value; widen the bounds or give a start)");
    out.push_back(p);
  }
  if (out.empty()) throw std::invalid_argument("no parameters to tune: name a --space or a --param");
  return out;
}

std::vector<Scenario> scenario_set(const std::vector<Scenario>& bases, std::int64_t seed_first,
                                   long seed_count, const std::vector<double>& mass_factors) {
  std::vector<Scenario> out;
  out.reserve(bases.size() * static_cast<std::size_t>(seed_count) * mass_factors.size());
  for (const auto& b : bases)
    for (long i = 0; i < seed_count; ++i)
      for (double m : mass_factors) {
        Scenario s = b;
        s.seed = static_cast<std::uint64_t>(seed_first + i);
        s.true_mass_factor = m;
        out.push_back(std::move(s));
      }
  return out;
}

void apply(const std::vector<TuneParameter>& params, std::span<const double> x, Scenario& s) {
  for (std::size_t i = 0; i < params.size(); ++i) set_number(s, params[i].key, x[i]);
}

bool SetScore::feasible() const {
  return std::all_of(constraint_violations.begin(), constraint_violations.end(),
                     [](double c) { return c <= 0.0; });
}

namespace {
// g and c of each constraint (tuning/constraint.h) from the flights of a set; a scenario not flown
// (invalid candidate) counts as failed.
void score_constraints(std::span<const Constraint> constraints, const std::vector<RunResult>& results,
                       std::size_t n_set, const ObjectiveOptions& o, SetScore& r) {
  for (const Constraint& c : constraints) {
    std::vector<double> values;
    for (const RunResult& res : results)
      if (const double v = flight_constraint_value(res, c); !std::isnan(v)) values.push_back(v);
    const long n_failed = static_cast<long>(n_set - values.size());
    const double g = aggregate_constraint(values, c, o);
    r.constraint_values.push_back(g);
    r.constraint_violations.push_back(normalised_violation(g, n_failed, static_cast<long>(n_set), c));
  }
}
}  // namespace

std::vector<Scenario> candidate_scenarios(const std::vector<Scenario>& set, const std::vector<TuneParameter>& params,
                                          std::span<const double> x, std::vector<bool>* valid) {
  std::vector<Scenario> flown;
  valid->assign(set.size(), false);
  for (std::size_t i = 0; i < set.size(); ++i) {
    Scenario s = set[i];
    apply(params, x, s);
    (*valid)[i] = s.IsValid(nullptr);
    if ((*valid)[i]) flown.push_back(std::move(s));
  }
  return flown;
}

SetScore score(const std::vector<Scenario>& set, const std::vector<TuneParameter>& params,
               std::span<const double> x, const ObjectiveOptions& o, int threads,
               std::span<const Constraint> constraints, SetFlier* flier, int set_index) {
  SetScore r;
  std::vector<bool> valid;
  const std::vector<Scenario> flown = candidate_scenarios(set, params, x, &valid);
  std::vector<std::size_t> which;  // index in `set` of each flown scenario
  for (std::size_t i = 0; i < set.size(); ++i)
    if (valid[i]) which.push_back(i);
  const std::vector<RunResult> results =
      flier ? flier->fly(set_index, x, flown, threads) : simulate_batch(flown, threads);
  if (results.size() != flown.size())
    throw std::runtime_error("score: " + std::to_string(results.size()) + " results for " +
                             std::to_string(flown.size()) + " flights");
  r.costs.assign(set.size(), 0.0);
  const std::size_t nt = o.terms.size();
  r.terms.assign(set.size() * nt, 0.0);
  std::array<std::array<double, 7>, kNumChannels> sums{};
  long n_ok = 0;
  for (std::size_t i = 0; i < set.size(); ++i) {
    if (!valid[i]) {
      ++r.n_invalid;
      r.costs[i] = invalid_candidate_cost(set[i], o);
      for (std::size_t j = 0; j < nt; ++j) r.terms[i * nt + j] = r.costs[i] / static_cast<double>(nt);
    }
  }
  for (std::size_t f = 0; f < flown.size(); ++f) {
    const std::size_t i = which[f];
    const RunResult& res = results[f];
    const auto terms = flight_terms(flown[f], res, o);
    double c = 0.0;
    for (std::size_t j = 0; j < nt; ++j) {
      r.terms[i * nt + j] = terms[j];
      c += terms[j];
    }
    r.costs[i] = c;
    if (res.status == RunStatus::kDiverged) {
      ++r.n_diverged;
      continue;
    }
    ++n_ok;
    for (int ch = 0; ch < kNumChannels; ++ch)
      for (int m = 0; m < 7; ++m) sums[ch][m] += res.metrics.channel[ch][m];
  }
  for (int ch = 0; ch < kNumChannels; ++ch)
    for (int m = 0; m < 7; ++m)
      r.mean_metrics[ch][m] =
          n_ok ? sums[ch][m] / static_cast<double>(n_ok) : std::numeric_limits<double>::quiet_NaN();
  r.cost = aggregate(r.costs, o);
  score_constraints(constraints, results, set.size(), o, r);
  return r;
}

namespace {

// Answers the objective from the record while the search asks for the recorded points.
class Replay {
 public:
  explicit Replay(std::span<const RecordedEvaluation> record) : record_(record) {}
  // The record of the next evaluation when it was made at exactly x (bit for bit); null from the
  // first mismatch or the end of the record on.
  const RecordedEvaluation* next(std::span<const double> x) {
    const std::size_t k = next_++;
    if (!live_ || k >= record_.size() || record_[k].x.size() != x.size() ||
        std::memcmp(record_[k].x.data(), x.data(), x.size() * sizeof(double)) != 0)
      live_ = false;
    return live_ ? &record_[k] : nullptr;
  }

 private:
  std::span<const RecordedEvaluation> record_;
  std::size_t next_ = 0;
  bool live_ = true;
};

double seconds_since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

bool same_bits(std::span<const double> a, std::span<const double> b) {
  return a.size() == b.size() && std::memcmp(a.data(), b.data(), a.size() * sizeof(double)) == 0;
}

// A validation score kept for reuse by the final scoring (the same x gives the same bits).
struct KeptScore {
  std::vector<double> x;
  SetScore score;
};

}  // namespace

TuneResult run_tuning(const TuneProblem& p, const EvaluationObserver& observe) {
  TuneObserver o;
  if (observe) o = [&](const TuneEvaluation& e) { observe(e.search); };
  return run_tuning(p, o, {});
}

TuneResult run_tuning(const TuneProblem& p, const TuneObserver& observe,
                      std::span<const RecordedEvaluation> replay) {
  if (p.training.empty()) throw std::invalid_argument("the training set is empty");
  if (p.validation.empty()) throw std::invalid_argument("the validation set is empty");
  std::string err;
  if (!p.objective.IsValid(&err)) throw std::invalid_argument(err);
  const auto t0 = std::chrono::steady_clock::now();
  std::vector<SearchParameter> sp;
  for (const auto& q : p.params) sp.push_back({q.key.name(), q.lo, q.hi, q.start, q.log});
  TuneResult r;
  Replay record(replay);
  const RecordedEvaluation* answered = nullptr;  // the record that answered the last call, if any
  std::vector<double> terms;                     // aggregate_terms of the last call
  double wall = 0.0;
  const std::span<const Constraint> k = p.constraints;
  const double upper = p.constraints.empty() ? 0.0 : objective_upper_bound(p.training, p.objective);
  const Objective f = [&](std::span<const double> x) {
    const auto t = std::chrono::steady_clock::now();
    answered = record.next(x);
    if (answered) {
      terms = answered->terms;
      wall = 0.0;
      Evaluation e = answered->eval;
      e.infeasible_offset = upper;  // a function of the training set, not recorded
      return e;
    }
    SetScore s = score(p.training, p.params, x, p.objective, p.threads, k, p.flier, 0);
    r.flights_flown += static_cast<long>(p.training.size());
    terms = aggregate_terms(s.costs, s.terms, p.objective);
    Evaluation e;
    e.cost = s.cost;
    e.n_diverged = s.n_diverged + s.n_invalid;
    e.residuals = std::move(s.terms);
    e.constraints = std::move(s.constraint_violations);
    e.infeasible_offset = upper;
    // Ceres minimises 1/2 sum r^2: one more residual sqrt(2 P) adds the penalty P of ranked_cost.
    if (!p.constraints.empty()) e.residuals.push_back(std::sqrt(2.0 * (ranked_cost(e) - e.cost)));
    wall = seconds_since(t);
    return e;
  };
  std::optional<KeptScore> first_best, last_best;  // validation scores flown here
  const EvaluationObserver on_evaluation = [&](const EvaluationRecord& rec) {
    std::optional<double> validation;
    double vs = 0.0;
    if (p.validate_bests && rec.new_best) {
      if (answered && answered->validation_cost) {
        validation = answered->validation_cost;
      } else {
        const auto t = std::chrono::steady_clock::now();
        KeptScore kept{{rec.x.begin(), rec.x.end()},
                       score(p.validation, p.params, rec.x, p.objective, p.threads, k, p.flier, 1)};
        vs = seconds_since(t);
        r.flights_flown += static_cast<long>(p.validation.size());
        validation = kept.score.cost;
        (rec.index == 0 ? first_best : last_best) = std::move(kept);
      }
      r.bests.push_back({rec.index, rec.eval.cost, *validation});
    }
    if (answered) ++r.replayed;
    if (observe) observe(TuneEvaluation{rec, terms, validation, answered != nullptr, wall, vs});
  };
  SearchOptions so = p.search;
  so.n_constraints = p.constraints.size();
  for (const auto& q : p.params) r.start.push_back(q.start);
  r.search = run_search(sp, f, so, on_evaluation);
  r.best = r.search.best_x.empty() ? r.start : r.search.best_x;
  r.validation_flights = static_cast<long>(r.bests.size() * p.validation.size());
  r.train_start = score(p.training, p.params, r.start, p.objective, p.threads, k, p.flier, 0);
  r.train_best = score(p.training, p.params, r.best, p.objective, p.threads, k, p.flier, 0);
  auto validation_of = [&](const std::vector<double>& x) {
    for (const auto* kept : {&first_best, &last_best})
      if (*kept && same_bits((*kept)->x, x)) return (*kept)->score;
    return score(p.validation, p.params, x, p.objective, p.threads, k, p.flier, 1);
  };
  r.validation_start = validation_of(r.start);
  r.validation_best = validation_of(r.best);
  r.wall_seconds = seconds_since(t0);
  return r;
}

}  // namespace quadtune

#include "verification/prior_flights.h"

#include <atomic>
#include <cmath>
#include <utility>

#include "sim/rng.h"

namespace quadtune {
namespace {
bool all_finite(const std::array<FelWeights, 3>& w) {
  for (const FelWeights& n : w) {
    if (!std::isfinite(n.b2)) return false;
    for (const auto* v : {&n.w1, &n.b1, &n.w2})
      for (double x : *v)
        if (!std::isfinite(x)) return false;
  }
  return true;
}
}  // namespace

std::string_view to_string(PriorLearning l) { return l == PriorLearning::kOn ? "on" : "frozen"; }

std::optional<PriorLearning> prior_learning_from_string(std::string_view s) {
  if (s == "on") return PriorLearning::kOn;
  if (s == "frozen") return PriorLearning::kFrozen;
  return std::nullopt;
}

bool PriorFlights::IsValid(std::string* error) const {
  if (count >= 0 && count <= kMaxPriorFlights) return true;
  if (error)
    *error = "prior_flights: found " + std::to_string(count) + ", expected an integer in [0, " +
             std::to_string(kMaxPriorFlights) + "]";
  return false;
}

std::string prior_flights_text(const PriorFlights& p) {
  if (p.count == 0) return "none";
  return std::to_string(p.count) + " per held-out FEL flight, weights carried over, learning " +
         std::string(to_string(p.learning)) +
         " during the held-out flight; prior flight k of the run with seed S: seed derive_seed(S xor "
         "fnv1a64(\"prior_flights\"), k)";
}

std::uint64_t prior_flight_seed(std::uint64_t run_seed, long k) {
  return derive_seed(run_seed ^ fnv1a64(kStreamPriorFlights), static_cast<std::uint64_t>(k));
}

bool needs_prior_flights(const Scenario& held_out, const PriorFlights& p) {
  return held_out.controller.kind == ControllerKind::kFel && (p.count > 0 || p.learning != PriorLearning::kOn);
}

namespace {
// After prior flight `r` of a chain: count it, and carry its weights into `s` (a flight whose
// weights went non-finite, a numerical fault, passes on the weights it started from).
void carry(Scenario& s, RunResult& r, PriorOutcome& o) {
  ++o.flown;
  if (r.status != RunStatus::kOk) ++o.diverged;
  if (r.fel_final_weights && all_finite(*r.fel_final_weights)) s.controller.fel_initial_weights = std::move(r.fel_final_weights);
}
// The held-out flight of the chain: its own seed, eta = 0 when frozen.
void to_held_out(Scenario& s, const Scenario& held_out, const PriorFlights& p) {
  s.seed = held_out.seed;
  if (p.learning == PriorLearning::kFrozen) s.controller.fel.learning_rate = {0.0, 0.0, 0.0};
}
}  // namespace

RunResult fly_after_prior(const Scenario& held_out, const PriorFlights& p, PriorOutcome* outcome,
                          StepSink* sink) {
  PriorOutcome o;
  if (!needs_prior_flights(held_out, p)) {
    if (outcome) *outcome = o;
    return simulate(held_out, sink);
  }
  Scenario s = held_out;
  for (long k = 0; k < p.count; ++k) {
    s.seed = prior_flight_seed(held_out.seed, k);
    RunResult r = simulate(s);
    carry(s, r, o);
  }
  to_held_out(s, held_out, p);
  if (outcome) *outcome = o;
  return simulate(s, sink);
}

std::vector<RunResult> fly_after_prior_batch(std::span<const Scenario> held_out, const PriorFlights& p, int threads,
                                             std::vector<PriorOutcome>* outcomes, std::atomic<long>* flights_done) {
  const std::size_t n = held_out.size();
  std::vector<Scenario> s(held_out.begin(), held_out.end());
  std::vector<PriorOutcome> o(n);
  std::vector<std::size_t> chained;
  for (std::size_t i = 0; i < n; ++i)
    if (needs_prior_flights(held_out[i], p)) chained.push_back(i);
  std::vector<Scenario> stage;
  for (long k = 0; k < p.count && !chained.empty(); ++k) {
    stage.clear();
    for (const std::size_t i : chained) {
      stage.push_back(s[i]);
      stage.back().seed = prior_flight_seed(held_out[i].seed, k);
    }
    std::vector<RunResult> r = simulate_batch(stage, threads);
    for (std::size_t j = 0; j < chained.size(); ++j) carry(s[chained[j]], r[j], o[chained[j]]);
  }
  for (const std::size_t i : chained) to_held_out(s[i], held_out[i], p);
  if (outcomes) *outcomes = std::move(o);
  return simulate_batch(s, threads, {.flights_done = flights_done});
}

}  // namespace quadtune

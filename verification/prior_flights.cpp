#include "verification/prior_flights.h"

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
    ++o.flown;
    if (r.status != RunStatus::kOk) ++o.diverged;
    // A flight whose weights went non-finite (a numerical fault) passes on the weights it started from.
    if (r.fel_final_weights && all_finite(*r.fel_final_weights))
      s.controller.fel_initial_weights = std::move(r.fel_final_weights);
  }
  s.seed = held_out.seed;
  if (p.learning == PriorLearning::kFrozen) s.controller.fel.learning_rate = {0.0, 0.0, 0.0};
  if (outcome) *outcome = o;
  return simulate(s, sink);
}

}  // namespace quadtune

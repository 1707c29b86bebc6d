// Repeated flights (issue 13 §2): before each held-out flight of a campaign, FEL flies K training
// flights of the same run, each starting from the weights the one before ended with, and the
// held-out flight starts from the weights after the K-th, learning on or frozen during it.
//
// Prior flight k (k = 0..K-1) of the run with seed S flies the run's scenario (the same mass and
// weight-change draws, the same disturbances) with seed prior_flight_seed(S, k) (sim/rng.h:
// derive_seed(S ^ fnv1a64("prior_flights"), k)), so its noise and, for k = 0, its initial weights
// come from their own streams: adding prior flights never shifts another draw, and the held-out
// flight keeps seed S. Flight 0 draws its weights from its "fel_init" stream (eq. 30); flight
// k > 0 and the held-out flight start from the weights the flight before ended with, also when
// that flight diverged (the learning up to the divergence is kept; docs/outputs.md); a flight
// whose weights went non-finite passes on the weights it started from.
// Learning is on during the prior flights; "frozen" sets eta = 0 for the held-out flight only
// (eq. 37 with eta = 0 leaves every weight bit-equal: W - 0 * grad = W); with K = 0 it freezes
// the initial weights (FEL without learning: the PID plus a fixed network).
// By hand (run i, K = 2):
//   quadtune simulate E --controller fel --seed P0 --set ...draws...            -> fel_weights.json
//   quadtune simulate E --controller fel --seed P1 --init-weights w0 ...        -> fel_weights.json
//   quadtune simulate E --controller fel --seed S  --init-weights w1 ... [--set
//   attitude.fel.learning_rate=[0,0,0]]
// PID and fuzzy PID carry nothing from flight to flight: their held-out flight is flown alone.
#pragma once

#include <atomic>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "sim/simulator.h"

namespace quadtune {

enum class PriorLearning { kOn, kFrozen };
std::string_view to_string(PriorLearning l);
std::optional<PriorLearning> prior_learning_from_string(std::string_view s);  // "on" | "frozen"

// The one bound on K: [verify] prior_flights, --prior-flights and the study's conditions.
inline constexpr long kMaxPriorFlights = 1000;

struct PriorFlights {
  long count = 0;                               // K training flights before each held-out one (0 = none)
  PriorLearning learning = PriorLearning::kOn;  // during the held-out flight
  bool IsValid(std::string* error) const;       // the message names prior_flights
};

// What the prior flights of one run did.
struct PriorOutcome {
  int flown = 0;     // prior flights flown (K for FEL, 0 for the others)
  int diverged = 0;  // of which diverged
};

// "none", or "K per held-out FEL flight, learning on during it; seeds ..." (reports, manifests).
std::string prior_flights_text(const PriorFlights& p);

// The seed of prior flight k of the run with seed `run_seed`; below 2^63 (simulate --seed).
std::uint64_t prior_flight_seed(std::uint64_t run_seed, long k);

// The held-out flight of `held_out` (its seed is the run's) after the prior flights of `p`: for
// FEL, K flights carrying the weights, then the held-out one from their weights (eta = 0 when
// frozen); for PID and fuzzy PID (or K = 0 with learning on) simulate(held_out) itself. `sink` sees the
// held-out flight only. Throws as simulate().
// Whether fly_after_prior flies anything before `held_out` or changes it: FEL with K > 0, or with
// learning frozen. Otherwise the run is simulate(held_out) itself, which a batch may fly in lanes.
bool needs_prior_flights(const Scenario& held_out, const PriorFlights& p);

RunResult fly_after_prior(const Scenario& held_out, const PriorFlights& p, PriorOutcome* outcome = nullptr,
                          StepSink* sink = nullptr);

// fly_after_prior of every scenario of `held_out`, stage by stage: prior flight k of every chain
// flies in one simulate_batch (in lanes), then the held-out flights, so result i and outcome i are
// fly_after_prior(held_out[i], p)'s bit for bit. `flights_done` counts held-out flights. Throws as
// simulate_batch().
std::vector<RunResult> fly_after_prior_batch(std::span<const Scenario> held_out, const PriorFlights& p, int threads,
                                             std::vector<PriorOutcome>* outcomes = nullptr,
                                             std::atomic<long>* flights_done = nullptr);

}  // namespace quadtune

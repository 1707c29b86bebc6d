// The tuning objective: what a candidate's flights cost. Policy lives here, not in the writers.
//
//   flight cost   c = sum_i w_i m_i            m_i a metric (RMSE ... IAC) of a channel, w_i >= 0
//   diverged      c = B (2 - t_end / T)        B = sum_i w_i bound_i, T the flight's duration
//   candidate     J = aggregate(c_1 .. c_S)    over the training scenarios (common random numbers)
//
// bound_i is the largest value metric i can take on a flight that does not diverge: the divergence
// bounds (sim/simulator.h) cap every tracking error (position <= max_position_error, roll and pitch
// <= tilt_max + max_tilt, yaw <= max_yaw_error) and the actuator limits cap every command. So a
// diverged scenario always costs more than any completed one (c in [B, 2B]), and less the longer
// it flew: the search is pulled toward survival, and nothing ever throws through NLopt.
// A candidate the scenario rejects (Scenario::IsValid, e.g. fuzzy kp_max <= kp_min) costs 2B.
#pragma once

#include <span>
#include <string>
#include <vector>

#include "sim/simulator.h"

namespace quadtune {

struct MetricTerm {
  int channel = kChX;  // index into kChannelNames
  int metric = 0;      // index into kMetricNames
  double weight = 1.0;
};

enum class Aggregation {
  kMean,     // mean of the scenario costs
  kMeanStd,  // mean + std_weight * sample std
  kCvar,     // mean of the worst ceil((1 - cvar_level) S) scenario costs (conditional value at risk)
  kMax,      // the worst scenario
};
std::string_view to_string(Aggregation a);
std::optional<Aggregation> aggregation_from_string(std::string_view s);

struct ObjectiveOptions {
  // Default: the sum of RMSE over x, y, z, phi, theta, psi (what the first shipped defaults used).
  std::vector<MetricTerm> terms = default_terms();
  Aggregation aggregation = Aggregation::kMean;
  double std_weight = 1.0;  // kMeanStd
  double cvar_level = 0.9;  // kCvar: in [0, 1)
  static std::vector<MetricTerm> default_terms();
  bool IsValid(std::string* error) const;
  std::string describe() const;  // "mean of 1 RMSE(x) + 1 RMSE(y) + ..."
};

// B of the header: above the cost of every completed flight of `s`.
double divergence_penalty_scale(const Scenario& s, const ObjectiveOptions& o);

// The weighted terms of one flight (diverged: each term its share of the penalty).
std::vector<double> flight_terms(const Scenario& s, const RunResult& r, const ObjectiveOptions& o);
double flight_cost(const Scenario& s, const RunResult& r, const ObjectiveOptions& o);
// The cost of a candidate the scenario cannot even fly (invalid parameters).
double invalid_candidate_cost(const Scenario& s, const ObjectiveOptions& o);

double aggregate(std::span<const double> costs, const ObjectiveOptions& o);

// The aggregate split by term (history.csv's term columns): `terms` holds the weighted terms per
// scenario, scenario-major (costs.size() x o.terms.size(), flight_terms), `costs` their sums.
// Term j of the result is the same aggregation of term j over the scenarios that decide the cost:
//   mean      mean over all scenarios                     -> the terms sum to the cost
//   cvar      mean over the ceil((1 - level) S) costliest  -> the terms sum to the cost
//             (ties in cost: the earlier scenario first)
//   max       the costliest scenario (the first of equals) -> the terms sum to the cost
//   mean+std  mean over all scenarios                      -> the terms sum to the mean; the cost
//             adds std_weight x the sample std of the costs, which is not split by term
// ("sum to" up to rounding: a sum of means is not bit-equal to the mean of sums.)
std::vector<double> aggregate_terms(std::span<const double> costs, std::span<const double> terms,
                                    const ObjectiveOptions& o);

}  // namespace quadtune

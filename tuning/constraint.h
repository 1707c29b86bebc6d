// Constraints of `quadtune tune` (issue 15, item 5): METRIC[:CHANNEL]<=VALUE or >=VALUE on a
// tracking metric (sim/metrics.h, a channel required) or a requirement metric (sim/requirements.h;
// CHANNEL omitted means `all` for the vehicle metrics, required for the per-channel ones).
//
//   flight value    v_s = the flight's metric (RunResult::metrics or ::requirements)
//   candidate       g = aggregate(v_1 .. v_S) over the training scenarios, like the objective
//                   (tuning/objective.h), in the direction of violation: for >= the aggregate of -v,
//                   negated (max becomes min, CVaR the mean of the lowest, mean+std mean - std)
//   normalised      c = (g - VALUE) / scale for <=, (VALUE - g) / scale for >=,
//                   scale = |VALUE| (1 when VALUE = 0); feasible iff c <= 0
//   failed flights  a diverged or invalid flight, or a metric without a value (NaN: e.g. RISE on a
//                   flight that never reaches 90 %): g is taken over the other flights and
//                   c = max(c, 0) + (number of failed flights): infeasible, finite, and less so
//                   with fewer failures (never NaN into NLopt). No completed flight: c = S.
//
// Penalty (algorithms without native constraints, tuning/search.h): a candidate with
// V = sum_j max(0, c_j) > 0 is ranked at J + U (1 + V), U = objective_upper_bound(): above the cost
// of every feasible candidate, so the best evaluated point is feasible whenever one was.
#pragma once

#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "sim/simulator.h"
#include "tuning/objective.h"

namespace quadtune {

struct Constraint {
  bool requirement = false;  // metric indexes kRequirementNames (else kMetricNames)
  int metric = 0;
  int channel = kChAll;  // 0 .. kNumChannels - 1, or kChAll (requirement metrics only)
  bool at_most = true;   // METRIC <= value (else >=)
  double value = 0.0;
  std::string text;    // as written, for messages
  std::string origin;  // where it was written: "--constraint", "file:line: tune.constraints"
  // "PEAK_TILT:all", "RMSE:phi": names the history.csv column and the report's rows.
  std::string name() const;
  std::string describe() const;  // "PEAK_TILT:all <= 0.3"
};

// The text form is parsed where the [tune] settings are (experiments/workflows/settings.h,
// parse_constraint), with the loader's messages.

// The metric of one flight; NaN for a diverged run or where the metric has no value.
double flight_constraint_value(const RunResult& r, const Constraint& c);

// g of the header from the flight values of the completed flights (NaN if none).
double aggregate_constraint(std::span<const double> values, const Constraint& c, const ObjectiveOptions& o);

// c of the header: g from the completed flights' values, n_failed the failed ones, n_total all.
double normalised_violation(double g, long n_failed, long n_total, const Constraint& c);

// U of the header: above the aggregated cost of any candidate on `training` (2 B_max, times
// 1 + std_weight for mean+std: every scenario cost lies in [0, 2 B], so does the mean, and the
// sample std is below the range 2 B).
double objective_upper_bound(std::span<const Scenario> training, const ObjectiveOptions& o);

}  // namespace quadtune

#include "tuning/constraint.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "sim/keys.h"

namespace quadtune {

std::string Constraint::name() const {
  const std::string_view m = requirement ? kRequirementNames[metric] : kMetricNames[metric];
  return std::string(m) + ":" + std::string(requirement_channel_name(channel));
}

std::string Constraint::describe() const { return name() + (at_most ? " <= " : " >= ") + number_text(value); }

double flight_constraint_value(const RunResult& r, const Constraint& c) {
  if (r.status != RunStatus::kOk) return std::numeric_limits<double>::quiet_NaN();
  return c.requirement ? r.requirements(c.metric, c.channel) : r.metrics.channel[c.channel][c.metric];
}

double aggregate_constraint(std::span<const double> values, const Constraint& c, const ObjectiveOptions& o) {
  if (values.empty()) return std::numeric_limits<double>::quiet_NaN();
  if (c.at_most) return aggregate(values, o);
  std::vector<double> neg(values.begin(), values.end());
  for (double& v : neg) v = -v;
  return -aggregate(neg, o);
}

double normalised_violation(double g, long n_failed, long n_total, const Constraint& c) {
  if (n_failed >= n_total || std::isnan(g)) return static_cast<double>(std::max(n_total, 1L));
  const double scale = c.value != 0.0 ? std::abs(c.value) : 1.0;
  const double v = (c.at_most ? g - c.value : c.value - g) / scale;
  return n_failed > 0 ? std::max(v, 0.0) + static_cast<double>(n_failed) : v;
}

double objective_upper_bound(std::span<const Scenario> training, const ObjectiveOptions& o) {
  double b = 1.0;
  for (const Scenario& s : training) b = std::max(b, divergence_penalty_scale(s, o));
  return 2.0 * b * (o.aggregation == Aggregation::kMeanStd ? 1.0 + o.std_weight : 1.0);
}

}  // namespace quadtune

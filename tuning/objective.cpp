#include "tuning/objective.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numeric>
#include <sstream>

namespace quadtune {

std::string_view to_string(Aggregation a) {
  switch (a) {
    case Aggregation::kMean: return "mean";
    case Aggregation::kMeanStd: return "mean+std";
    case Aggregation::kCvar: return "cvar";
    case Aggregation::kMax: return "max";
  }
  return "?";
}

std::optional<Aggregation> aggregation_from_string(std::string_view s) {
  for (Aggregation a : {Aggregation::kMean, Aggregation::kMeanStd, Aggregation::kCvar, Aggregation::kMax})
    if (to_string(a) == s) return a;
  return std::nullopt;
}

std::vector<MetricTerm> ObjectiveOptions::default_terms() {
  std::vector<MetricTerm> t;
  for (int c = 0; c < kNumChannels; ++c) t.push_back({c, 0, 1.0});
  return t;
}

bool ObjectiveOptions::IsValid(std::string* error) const {
  auto fail = [&](const std::string& m) {
    if (error) *error = m;
    return false;
  };
  if (terms.empty()) return fail("objective terms: empty; give at least one channel/metric term");
  for (const auto& t : terms) {
    if (t.channel < 0 || t.channel >= kNumChannels || t.metric < 0 ||
        t.metric >= static_cast<int>(kMetricNames.size()))
      return fail("objective term: unknown channel or metric");
    if (t.metric == 6 && (t.channel == kChX || t.channel == kChY))
      return fail("objective term IAC(" + std::string(kChannelNames[t.channel]) +
                  "): IAC is defined for z, phi, theta, psi only");
    if (!(std::isfinite(t.weight) && t.weight >= 0.0))
      return fail("objective term weight: found " + std::to_string(t.weight) +
                  ", expected a finite number >= 0");
  }
  if (!(std::isfinite(std_weight) && std_weight >= 0.0))
    return fail("objective std_weight: expected a finite number >= 0");
  if (!(cvar_level >= 0.0 && cvar_level < 1.0))
    return fail("objective cvar_level: expected a number in [0, 1)");
  return true;
}

std::string ObjectiveOptions::describe() const {
  std::ostringstream o;
  o << to_string(aggregation);
  if (aggregation == Aggregation::kMeanStd) o << " (std weight " << std_weight << ")";
  if (aggregation == Aggregation::kCvar) o << " (level " << cvar_level << ")";
  o << " over scenarios of ";
  for (std::size_t i = 0; i < terms.size(); ++i)
    o << (i ? " + " : "") << terms[i].weight << " " << kMetricNames[terms[i].metric] << "("
      << kChannelNames[terms[i].channel] << ")";
  return o.str();
}

namespace {
// The largest value of metric m on channel c of a flight that did not diverge (header).
double metric_bound(const Scenario& s, int c, int m) {
  const double T = s.duration_s;
  double e = 0.0;
  if (c <= kChZ)
    e = s.divergence.max_position_error_m;
  else if (c == kChPsi)
    e = s.divergence.max_yaw_error_rad;
  else
    e = s.limits.tilt_max_rad + s.divergence.max_tilt_rad;
  switch (m) {
    case 0:                        // RMSE
    case 1: return e;              // MAE
    case 2: return e * T;          // IAE
    case 3: return e * e * T;      // ISE
    case 4: return e * T * T;      // ITAE (h sum t_k |e| <= T^2 e; a loose bound is fine)
    case 5: return e * e * T * T;  // ITSE
    case 6: {                      // IAC
      const double u = c == kChZ ? s.limits.thrust_max_N : s.limits.torque_max_Nm[c - kChPhi];
      return u * T;
    }
  }
  return 0.0;
}
}  // namespace

double divergence_penalty_scale(const Scenario& s, const ObjectiveOptions& o) {
  double b = 0.0;
  for (const auto& t : o.terms) b += t.weight * metric_bound(s, t.channel, t.metric);
  return std::max(b, 1.0);  // all-zero weights still rank survival
}

std::vector<double> flight_terms(const Scenario& s, const RunResult& r, const ObjectiveOptions& o) {
  std::vector<double> v(o.terms.size());
  if (r.status == RunStatus::kOk) {
    for (std::size_t i = 0; i < v.size(); ++i)
      v[i] = o.terms[i].weight * r.metrics.channel[o.terms[i].channel][o.terms[i].metric];
    return v;
  }
  const double share = (2.0 - std::clamp(r.t_end / s.duration_s, 0.0, 1.0));
  const double b = divergence_penalty_scale(s, o);
  double wsum = 0.0;
  for (const auto& t : o.terms) wsum += t.weight * metric_bound(s, t.channel, t.metric);
  for (std::size_t i = 0; i < v.size(); ++i)
    v[i] = share *
           (wsum > 0.0 ? o.terms[i].weight * metric_bound(s, o.terms[i].channel, o.terms[i].metric) * b / wsum
                       : b / static_cast<double>(v.size()));
  return v;
}

double flight_cost(const Scenario& s, const RunResult& r, const ObjectiveOptions& o) {
  const auto v = flight_terms(s, r, o);
  return std::accumulate(v.begin(), v.end(), 0.0);
}

double invalid_candidate_cost(const Scenario& s, const ObjectiveOptions& o) {
  return 2.0 * divergence_penalty_scale(s, o);
}

double aggregate(std::span<const double> costs, const ObjectiveOptions& o) {
  const double n = static_cast<double>(costs.size());
  if (costs.empty()) return std::numeric_limits<double>::quiet_NaN();
  const double mean = std::accumulate(costs.begin(), costs.end(), 0.0) / n;
  switch (o.aggregation) {
    case Aggregation::kMean: return mean;
    case Aggregation::kMeanStd: {
      double ss = 0.0;
      for (double c : costs) ss += (c - mean) * (c - mean);
      return mean + o.std_weight * (costs.size() > 1 ? std::sqrt(ss / (n - 1.0)) : 0.0);
    }
    case Aggregation::kCvar: {
      std::vector<double> v(costs.begin(), costs.end());
      std::sort(v.begin(), v.end(), std::greater<>());
      const auto k = std::max<std::size_t>(1, static_cast<std::size_t>(std::ceil((1.0 - o.cvar_level) * n)));
      return std::accumulate(v.begin(), v.begin() + static_cast<long>(k), 0.0) / static_cast<double>(k);
    }
    case Aggregation::kMax: return *std::max_element(costs.begin(), costs.end());
  }
  return mean;
}

std::vector<double> aggregate_terms(std::span<const double> costs, std::span<const double> terms,
                                    const ObjectiveOptions& o) {
  const std::size_t nt = o.terms.size(), S = costs.size();
  std::vector<double> out(nt, std::numeric_limits<double>::quiet_NaN());
  if (S == 0 || terms.size() != S * nt) return out;
  // The scenarios that decide the cost, costliest first (stable: the earlier of equal costs).
  std::vector<std::size_t> order(S);
  std::iota(order.begin(), order.end(), std::size_t{0});
  std::size_t k = S;
  if (o.aggregation == Aggregation::kCvar || o.aggregation == Aggregation::kMax) {
    std::stable_sort(order.begin(), order.end(),
                     [&](std::size_t a, std::size_t b) { return costs[a] > costs[b]; });
    k = o.aggregation == Aggregation::kMax
            ? 1
            : std::max<std::size_t>(
                  1, static_cast<std::size_t>(std::ceil((1.0 - o.cvar_level) * static_cast<double>(S))));
  }
  for (std::size_t j = 0; j < nt; ++j) {
    double sum = 0.0;
    for (std::size_t i = 0; i < k; ++i) sum += terms[order[i] * nt + j];
    out[j] = sum / static_cast<double>(k);
  }
  return out;
}

}  // namespace quadtune

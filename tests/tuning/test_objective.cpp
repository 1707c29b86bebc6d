// The tuning objective (tuning/objective.h) on hand-built flights: the divergence penalty B as the
// weighted sum of the metric bounds of the header, a diverged flight's terms as shares of
// B (2 - t_end / T), a completed flight's terms as weighted metrics, the aggregations on known
// costs, and the option checks' messages. No simulation: every expected value is computed by hand.
#include <cmath>
#include <limits>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "tuning/objective.h"

namespace quadtune {
namespace {

// T = 10 s, position error <= 10 m, tilt error <= 0.5 + 1.0 = 1.5 rad, thrust <= 20 N.
Scenario bounded() {
  Scenario s;
  s.duration_s = 10.0;
  s.divergence.max_position_error_m = 10.0;
  s.limits.tilt_max_rad = 0.5;
  s.divergence.max_tilt_rad = 1.0;
  s.limits.thrust_max_N = 20.0;
  return s;
}

// 2 RMSE(x) + 0.5 IAE(z) + 1 ISE(phi) + 1 IAC(z).
ObjectiveOptions four_terms() {
  ObjectiveOptions o;
  o.terms = {{kChX, 0, 2.0}, {kChZ, 2, 0.5}, {kChPhi, 3, 1.0}, {kChZ, 6, 1.0}};
  return o;
}

TEST(ObjectiveTerms, PenaltyScaleIsTheWeightedSumOfTheMetricBounds) {
  // bounds: RMSE(x) 10; IAE(z) 10 * 10 = 100; ISE(phi) 1.5^2 * 10 = 22.5; IAC(z) 20 * 10 = 200.
  // B = 2 * 10 + 0.5 * 100 + 22.5 + 200 = 292.5.
  EXPECT_DOUBLE_EQ(divergence_penalty_scale(bounded(), four_terms()), 292.5);
  EXPECT_DOUBLE_EQ(invalid_candidate_cost(bounded(), four_terms()), 585.0);
  // All weights zero: B is 1, so that survival still ranks.
  ObjectiveOptions zero = four_terms();
  for (auto& t : zero.terms) t.weight = 0.0;
  EXPECT_DOUBLE_EQ(divergence_penalty_scale(bounded(), zero), 1.0);
}

TEST(ObjectiveTerms, ADivergedFlightsTermsShareThePenaltyInProportionToTheirBounds) {
  RunResult r;
  r.status = RunStatus::kDiverged;
  r.t_end = 2.5;  // of 10 s: B (2 - 0.25) = 1.75 B
  r.metrics = Metrics::undefined(0);
  const std::vector<double> v = flight_terms(bounded(), r, four_terms());
  ASSERT_EQ(v.size(), 4u);
  EXPECT_DOUBLE_EQ(v[0], 1.75 * 20.0);
  EXPECT_DOUBLE_EQ(v[1], 1.75 * 50.0);
  EXPECT_DOUBLE_EQ(v[2], 1.75 * 22.5);
  EXPECT_DOUBLE_EQ(v[3], 1.75 * 200.0);
  EXPECT_DOUBLE_EQ(flight_cost(bounded(), r, four_terms()), 1.75 * 292.5);
  // t_end beyond the duration counts as the full flight: B, never less.
  r.t_end = 25.0;
  EXPECT_DOUBLE_EQ(flight_cost(bounded(), r, four_terms()), 292.5);
  // All weights zero: B = 1 split evenly over the four terms, times the share.
  ObjectiveOptions zero = four_terms();
  for (auto& t : zero.terms) t.weight = 0.0;
  r.t_end = 5.0;
  for (double x : flight_terms(bounded(), r, zero)) EXPECT_DOUBLE_EQ(x, 1.5 * 0.25);
}

TEST(ObjectiveTerms, ACompletedFlightsTermsAreTheWeightedMetrics) {
  RunResult r;
  r.status = RunStatus::kOk;
  r.metrics.channel[kChX].rmse = 0.25;
  r.metrics.channel[kChZ].iae = 3.0;
  r.metrics.channel[kChPhi].ise = 0.125;
  r.metrics.channel[kChZ].iac = 40.0;
  r.metrics.channel[kChY].rmse = 99.0;  // not a term: must not count
  const std::vector<double> v = flight_terms(bounded(), r, four_terms());
  ASSERT_EQ(v.size(), 4u);
  EXPECT_DOUBLE_EQ(v[0], 0.5);
  EXPECT_DOUBLE_EQ(v[1], 1.5);
  EXPECT_DOUBLE_EQ(v[2], 0.125);
  EXPECT_DOUBLE_EQ(v[3], 40.0);
  EXPECT_DOUBLE_EQ(flight_cost(bounded(), r, four_terms()), 42.125);
  EXPECT_LT(flight_cost(bounded(), r, four_terms()), divergence_penalty_scale(bounded(), four_terms()));
}

TEST(ObjectiveTerms, AggregationsOfKnownCosts) {
  const std::vector<double> c = {3.0, 1.0, 4.0, 1.0, 5.0};  // mean 2.8, sample variance 3.2
  ObjectiveOptions o;
  EXPECT_DOUBLE_EQ(aggregate(c, o), 2.8);
  o.aggregation = Aggregation::kMeanStd;
  o.std_weight = 0.5;
  EXPECT_DOUBLE_EQ(aggregate(c, o), 2.8 + 0.5 * std::sqrt(3.2));
  o.aggregation = Aggregation::kCvar;
  o.cvar_level = 0.6;  // ceil(0.4 * 5) = 2 worst: (5 + 4) / 2
  EXPECT_DOUBLE_EQ(aggregate(c, o), 4.5);
  o.cvar_level = 0.0;  // every scenario: the mean
  EXPECT_DOUBLE_EQ(aggregate(c, o), 2.8);
  o.aggregation = Aggregation::kMax;
  EXPECT_DOUBLE_EQ(aggregate(c, o), 5.0);
  // One scenario: its cost, std 0; none: NaN (no cost to report).
  o.aggregation = Aggregation::kMeanStd;
  EXPECT_DOUBLE_EQ(aggregate(std::vector<double>{7.0}, o), 7.0);
  EXPECT_TRUE(std::isnan(aggregate(std::vector<double>{}, o)));
}

// history.csv's term columns (aggregate_terms) on 4 scenarios x 2 terms with costs 3, 7, 1, 7:
// mean and mean+std average every scenario, cvar (level 0.5: the 2 costliest) the first 7 and
// the second, max the first 7 (ties: the earlier scenario); mean, cvar and max sum to the cost.
TEST(ObjectiveTerms, TermsAggregateOverTheScenariosThatDecideTheCost) {
  const std::vector<double> terms = {1, 2, 3, 4, 0.5, 0.5, 6, 1};  // scenario-major
  const std::vector<double> costs = {3, 7, 1, 7};
  ObjectiveOptions o;
  o.terms = {{kChX, 0, 1.0}, {kChZ, 0, 1.0}};
  auto sum = [](const std::vector<double>& v) { return v[0] + v[1]; };
  o.aggregation = Aggregation::kMean;
  EXPECT_EQ(aggregate_terms(costs, terms, o), (std::vector<double>{10.5 / 4, 7.5 / 4}));
  EXPECT_DOUBLE_EQ(sum(aggregate_terms(costs, terms, o)), aggregate(costs, o));
  o.aggregation = Aggregation::kCvar;
  o.cvar_level = 0.5;
  EXPECT_EQ(aggregate_terms(costs, terms, o), (std::vector<double>{4.5, 2.5}));
  EXPECT_DOUBLE_EQ(sum(aggregate_terms(costs, terms, o)), aggregate(costs, o));
  o.aggregation = Aggregation::kMax;
  EXPECT_EQ(aggregate_terms(costs, terms, o), (std::vector<double>{3, 4}));
  EXPECT_DOUBLE_EQ(sum(aggregate_terms(costs, terms, o)), aggregate(costs, o));
  o.aggregation = Aggregation::kMeanStd;  // the mean part only: the std is not split by term
  EXPECT_EQ(aggregate_terms(costs, terms, o), (std::vector<double>{10.5 / 4, 7.5 / 4}));
  EXPECT_GT(aggregate(costs, o), sum(aggregate_terms(costs, terms, o)) + 1.0);
  // A shape that does not fit: NaN, never a read past the end.
  EXPECT_TRUE(std::isnan(aggregate_terms(costs, std::vector<double>{1, 2}, o)[0]));
}

TEST(ObjectiveTerms, AggregationNamesRoundTripAndDescribeNamesEveryTerm) {
  for (Aggregation a : {Aggregation::kMean, Aggregation::kMeanStd, Aggregation::kCvar, Aggregation::kMax})
    EXPECT_EQ(aggregation_from_string(to_string(a)), a) << to_string(a);
  EXPECT_FALSE(aggregation_from_string("median").has_value());
  ObjectiveOptions o = four_terms();
  o.aggregation = Aggregation::kCvar;
  o.cvar_level = 0.75;
  EXPECT_EQ(o.describe(),
            "cvar (level 0.75) over scenarios of 2 RMSE(x) + 0.5 IAE(z) + 1 ISE(phi) + 1 IAC(z)");
  EXPECT_EQ(
      ObjectiveOptions{}.describe(),
      "mean over scenarios of 1 RMSE(x) + 1 RMSE(y) + 1 RMSE(z) + 1 RMSE(phi) + 1 RMSE(theta) + 1 RMSE(psi)");
}

TEST(ObjectiveTerms, InvalidOptionsAreRefusedNamingTheOption) {
  auto error_of = [](const ObjectiveOptions& o) {
    std::string e;
    EXPECT_FALSE(o.IsValid(&e));
    return e;
  };
  std::string e;
  EXPECT_TRUE(four_terms().IsValid(&e)) << e;
  ObjectiveOptions o;
  o.terms.clear();
  EXPECT_NE(error_of(o).find("objective terms: empty"), std::string::npos);
  o = four_terms();
  o.terms[1].weight = -1.0;
  EXPECT_NE(error_of(o).find("objective term weight: found -1"), std::string::npos) << error_of(o);
  o = four_terms();
  o.terms[0].weight = std::numeric_limits<double>::infinity();
  EXPECT_NE(error_of(o).find("weight"), std::string::npos);
  o = four_terms();
  o.terms.push_back({kChY, 6, 1.0});
  EXPECT_NE(error_of(o).find("IAC(y)"), std::string::npos) << error_of(o);
  o = four_terms();
  o.terms.push_back({kNumChannels, 0, 1.0});
  EXPECT_NE(error_of(o).find("unknown channel or metric"), std::string::npos);
  o = four_terms();
  o.cvar_level = 1.0;
  EXPECT_NE(error_of(o).find("cvar_level"), std::string::npos);
  o = four_terms();
  o.std_weight = std::numeric_limits<double>::quiet_NaN();
  EXPECT_NE(error_of(o).find("std_weight"), std::string::npos);
}

}  // namespace
}  // namespace quadtune

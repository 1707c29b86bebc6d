// Tests of tuning/search.h: every algorithm family finds a known minimum through run_search, the
// box mapping (linear and log), the hard budget, the observer, determinism, the stop flag, the
// time limit, errors, and option validation.
#include "tuning/search.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <limits>
#include <numbers>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

namespace quadtune {
namespace {

// ---- analytic objectives -------------------------------------------------------------------

// Rosenbrock in n dimensions as least squares: r = (10 (x_{i+1} - x_i^2), 1 - x_i), cost = sum r^2,
// minimum 0 at (1, ..., 1). In 4-D it also has a local minimum near (-0.78, 0.61, 0.38, 0.15).
Evaluation rosenbrock(std::span<const double> x) {
  Evaluation e;
  for (std::size_t i = 0; i + 1 < x.size(); ++i) {
    e.residuals.push_back(10.0 * (x[i + 1] - x[i] * x[i]));
    e.residuals.push_back(1.0 - x[i]);
  }
  for (double r : e.residuals) e.cost += r * r;
  return e;
}

// Shifted, scaled ellipsoid: r_i = 2^(i/2) (x_i - c_i), minimum 0 at c.
constexpr double kEllipsoidCenter[4] = {0.3, -0.7, 1.1, -1.4};
Evaluation ellipsoid(std::span<const double> x) {
  Evaluation e;
  for (std::size_t i = 0; i < x.size(); ++i) {
    const double r = std::sqrt(std::ldexp(1.0, static_cast<int>(i))) * (x[i] - kEllipsoidCenter[i]);
    e.residuals.push_back(r);
    e.cost += r * r;
  }
  return e;
}

// Shifted Rastrigin in 2-D: sum z^2 + 2 (1 - cos(2 pi z)), z = x - c. Local minima near every
// integer shift of c; the global one, 0, at c = (0.7, -1.3).
constexpr double kRastriginCenter[2] = {0.7, -1.3};
Evaluation rastrigin(std::span<const double> x) {
  Evaluation e;
  for (std::size_t i = 0; i < x.size(); ++i) {
    const double z = x[i] - kRastriginCenter[i];
    e.cost += z * z + 2.0 * (1.0 - std::cos(2.0 * std::numbers::pi * z));
  }
  return e;
}

// Quadratic in log10(x): minimum 0 at x_i = 1e-3; residuals r_i = log10(x_i) + 3.
Evaluation log_bowl(std::span<const double> x) {
  Evaluation e;
  for (double v : x) {
    const double r = std::log10(v) + 3.0;
    e.residuals.push_back(r);
    e.cost += r * r;
  }
  return e;
}

std::vector<SearchParameter> box(int n, double lo, double hi, double start) {
  std::vector<SearchParameter> p;
  for (int i = 0; i < n; ++i) p.push_back({"x" + std::to_string(i), lo, hi, start});
  return p;
}

// The 2-D Rastrigin box, started in the basin of the local minimum at c + (-2, +2).
std::vector<SearchParameter> rastrigin_box() { return {{"a", -3, 3, -1.3}, {"b", -3, 3, 0.7}}; }

double max_error(const std::vector<double>& x, std::span<const double> target) {
  double e = 0;
  for (std::size_t i = 0; i < x.size(); ++i) e = std::max(e, std::abs(x[i] - target[i]));
  return e;
}
double max_error(const std::vector<double>& x, double target) {
  double e = 0;
  for (double v : x) e = std::max(e, std::abs(v - target));
  return e;
}

void report(const char* what, double err, const SearchSummary& s) {
  std::printf("  %-28s |x - x*|_inf = %.2e  cost %.2e  %ld evaluations  %s\n", what, err, s.best_cost,
              s.evaluations, s.stop_reason.c_str());
}

// Every call, as the objective saw it.
struct Recorder {
  std::vector<std::vector<double>> x;
  std::vector<double> cost;
  Objective wrap(Objective f) {
    return [this, f](std::span<const double> v) {
      x.emplace_back(v.begin(), v.end());
      Evaluation e = f(v);
      cost.push_back(e.cost);
      return e;
    };
  }
};

bool bitwise_equal(const std::vector<std::vector<double>>& a, const std::vector<std::vector<double>>& b) {
  if (a.size() != b.size()) return false;
  for (std::size_t i = 0; i < a.size(); ++i)
    if (a[i].size() != b[i].size() ||
        std::memcmp(a[i].data(), b[i].data(), a[i].size() * sizeof(double)) != 0)
      return false;
  return true;
}

// ---- local algorithms ----------------------------------------------------------------------

struct LocalCase {
  const char* algorithm;
  double tolerance;  // on |x - x*|_inf; what the algorithm reached (see the printed line) with margin
};

TEST(SearchLocal, FindRosenbrockMinimumIn4D) {
  // Start at 0 in [-2, 2]^4 (the classic (-1.2, 1, ...) start leads to the 4-D local minimum).
  const LocalCase cases[] = {{"LN_BOBYQA", 1e-4},
                             {"LN_NELDERMEAD", 1e-5},
                             {"LN_PRAXIS", 1e-6},
                             {"LN_NEWUOA_BOUND", 1e-3},
                             {"ceres", 1e-7}};
  for (const LocalCase& c : cases) {
    SearchOptions o;
    o.algorithm = c.algorithm;
    o.budget = 2000;
    const SearchSummary s = run_search(box(4, -2, 2, 0.0), rosenbrock, o);
    const double err = max_error(s.best_x, 1.0);
    report(c.algorithm, err, s);
    EXPECT_LT(err, c.tolerance) << c.algorithm;
    EXPECT_LT(s.evaluations, o.budget) << c.algorithm << " should converge, not run out: " << s.BriefReport();
    ASSERT_EQ(s.stages.size(), 1u) << "a local algorithm runs alone";
  }
}

TEST(SearchLocal, SubplexFindsRosenbrockMinimumIn2D) {
  // SBPLX (and COBYLA) crawl along the 4-D valley: 10000 evaluations leave |x - 1| ~ 0.2.
  SearchOptions o;
  o.algorithm = "LN_SBPLX";
  o.budget = 2000;
  const SearchSummary s = run_search({{"a", -2, 2, -1.2}, {"b", -2, 2, 1.0}}, rosenbrock, o);
  const double err = max_error(s.best_x, 1.0);
  report("LN_SBPLX (2-D Rosenbrock)", err, s);
  EXPECT_LT(err, 1e-4);
  EXPECT_EQ(s.stop_reason, "XTOL_REACHED");
}

TEST(SearchLocal, CobylaFindsEllipsoidMinimumIn4D) {
  SearchOptions o;
  o.algorithm = "LN_COBYLA";
  o.budget = 2000;
  const SearchSummary s = run_search(box(4, -2, 2, 0.0), ellipsoid, o);
  const double err = max_error(s.best_x, kEllipsoidCenter);
  report("LN_COBYLA (4-D ellipsoid)", err, s);
  EXPECT_LT(err, 1e-5);
  EXPECT_LT(s.evaluations, o.budget);
}

// ---- global algorithms ---------------------------------------------------------------------

struct GlobalCase {
  const char* algorithm;
  long budget;
  double tolerance;
};

TEST(SearchGlobal, FindRastriginMinimumFromTheWrongBasin) {
  // Local minima are ~1 apart, so |x - x*| < 0.05 means the global basin was found.
  const GlobalCase cases[] = {{"GN_DIRECT_L", 300, 1e-4},
                              {"GN_CRS2_LM", 1000, 1e-4},
                              {"GN_ISRES", 3000, 0.05},
                              {"GN_ESCH", 3000, 0.05},
                              {"G_MLSL_LDS", 1000, 1e-6}};
  for (const GlobalCase& c : cases) {
    SearchOptions o;
    o.algorithm = c.algorithm;
    o.local_algorithm = "LN_BOBYQA";  // MLSL's local optimiser; also the polish
    o.global_fraction = 1.0;          // the polish gets only what the global stage leaves
    o.budget = c.budget;
    const SearchSummary s = run_search(rastrigin_box(), rastrigin, o);
    const double err = max_error(s.best_x, kRastriginCenter);
    report(c.algorithm, err, s);
    EXPECT_LT(err, c.tolerance) << c.algorithm << ": " << s.BriefReport();
    EXPECT_LE(s.evaluations, c.budget);
  }
}

TEST(SearchGlobal, LocalSearchAloneStaysInTheWrongBasin) {
  // The control for the test above: the problem is not solvable by a local method from the start.
  for (const char* a : {"LN_BOBYQA", "LN_NELDERMEAD", "ceres"}) {
    SearchOptions o;
    o.algorithm = a;
    o.budget = 1000;
    Objective f = [](std::span<const double> x) {  // z^2 + 2 (1 - cos 2 pi z) = z^2 + (2 sin pi z)^2
      Evaluation e = rastrigin(x);
      for (int i = 0; i < 2; ++i) {
        const double z = x[i] - kRastriginCenter[i];
        e.residuals.push_back(z);
        e.residuals.push_back(2.0 * std::sin(std::numbers::pi * z));
      }
      return e;
    };
    const SearchSummary s = run_search(rastrigin_box(), f, o);
    EXPECT_GT(max_error(s.best_x, kRastriginCenter), 0.5) << a;
  }
}

TEST(SearchGlobal, DirectThenPolishFindsRosenbrockMinimumIn4D) {
  for (const char* polish : {"LN_BOBYQA", "ceres"}) {
    SearchOptions o;  // GN_DIRECT_L, global_fraction 0.75
    o.local_algorithm = polish;
    o.budget = 1000;
    const SearchSummary s = run_search(box(4, -2, 2, 0.0), rosenbrock, o);
    const double err = max_error(s.best_x, 1.0);
    report((std::string("GN_DIRECT_L + ") + polish).c_str(), err, s);
    EXPECT_LT(err, 1e-5) << s.BriefReport();
    ASSERT_EQ(s.stages.size(), 2u);
    EXPECT_EQ(s.stages[0].algorithm, "GN_DIRECT_L");
    EXPECT_EQ(s.stages[0].evaluations, 750);
    EXPECT_EQ(s.stages[1].algorithm, polish);
    EXPECT_EQ(s.stages[0].evaluations + s.stages[1].evaluations, s.evaluations);
  }
}

TEST(SearchGlobal, PolishStartsFromTheGlobalBest) {
  std::vector<std::vector<double>> xs;
  std::vector<std::string> stage;
  SearchOptions o;
  o.local_algorithm = "LN_NELDERMEAD";  // its first call is at its start point
  o.budget = 120;
  const SearchSummary s = run_search(rastrigin_box(), rastrigin, o, [&](const EvaluationRecord& r) {
    xs.emplace_back(r.x.begin(), r.x.end());
    stage.emplace_back(r.stage);
  });
  const long first_polish = std::find(stage.begin(), stage.end(), "LN_NELDERMEAD") - stage.begin();
  ASSERT_EQ(first_polish, 90);
  long best_global = 0;
  std::vector<double> costs;
  for (long i = 0; i < first_polish; ++i) costs.push_back(rastrigin(xs[i]).cost);
  best_global = std::min_element(costs.begin(), costs.end()) - costs.begin();
  EXPECT_TRUE(bitwise_equal({xs[first_polish]}, {xs[best_global]}));
  EXPECT_LE(s.best_cost, costs[best_global]);
}

// ---- scaling ---------------------------------------------------------------------------------

TEST(SearchScaling, LogParametersAreSearchedInLogSpace) {
  // DIRECT's first call is the centre of the box, u = 0.5: the geometric mean sqrt(lo hi) = 1e-3
  // for a log parameter, the arithmetic mean for a linear one.
  std::vector<SearchParameter> p = {{"k_log", 1e-5, 1e-1, 1e-2, true}, {"k_lin", 1e-5, 1e-1, 1e-2, false}};
  std::vector<std::vector<double>> xs;
  SearchOptions o;
  o.budget = 1;
  o.local_algorithm = "none";
  run_search(p, log_bowl, o, [&](const EvaluationRecord& r) { xs.emplace_back(r.x.begin(), r.x.end()); });
  ASSERT_EQ(xs.size(), 1u);
  EXPECT_NEAR(xs[0][0], 1e-3, 1e-15);
  EXPECT_DOUBLE_EQ(xs[0][1], 0.5 * (1e-5 + 1e-1));

  // A local algorithm's first call is at the start point, mapped there and back.
  xs.clear();
  o.algorithm = "LN_NELDERMEAD";
  run_search(p, log_bowl, o, [&](const EvaluationRecord& r) { xs.emplace_back(r.x.begin(), r.x.end()); });
  EXPECT_NEAR(xs[0][0], 1e-2, 1e-15);
  EXPECT_NEAR(xs[0][1], 1e-2, 1e-15);
}

TEST(SearchScaling, FindsMinimumAt1e3InLogBox) {
  // log_bowl is a quadratic in u for log parameters, so the searches reach it to rounding.
  for (const char* a : {"LN_BOBYQA", "ceres", "GN_DIRECT_L"}) {
    SearchOptions o;
    o.algorithm = a;
    o.budget = 300;
    std::vector<SearchParameter> p = {{"k1", 1e-5, 1e-1, 2e-2, true}, {"k2", 1e-5, 1e-1, 3e-5, true}};
    bool inside = true;
    const SearchSummary s = run_search(p, log_bowl, o, [&](const EvaluationRecord& r) {
      for (double v : r.x) inside = inside && v >= 1e-5 && v <= 1e-1;
    });
    const double rel = std::max(std::abs(s.best_x[0] / 1e-3 - 1), std::abs(s.best_x[1] / 1e-3 - 1));
    std::printf("  %-28s |x / 1e-3 - 1|_inf = %.2e  %ld evaluations  %s\n", a, rel, s.evaluations,
                s.stop_reason.c_str());
    EXPECT_LT(rel, 1e-6) << a << ": " << s.BriefReport();
    EXPECT_TRUE(inside) << a;
  }
}

TEST(SearchScaling, CeresDifferencesStayInsideTheBox) {
  // Start on the lower bounds: the stencil is one-sided there, every call stays in [lo, hi].
  SearchOptions o;
  o.algorithm = "ceres";
  o.budget = 500;
  o.ceres_relative_step = 0.01;
  std::vector<SearchParameter> p = {{"a", 1.0, 3.0, 1.0}, {"b", 1.0, 3.0, 1.0}};
  bool inside = true;
  Objective f = [](std::span<const double> x) {  // minimum at (2, 2.5), inside
    Evaluation e;
    e.residuals = {x[0] - 2.0, 2.0 * (x[1] - 2.5)};
    e.cost = e.residuals[0] * e.residuals[0] + e.residuals[1] * e.residuals[1];
    return e;
  };
  const SearchSummary s = run_search(p, f, o, [&](const EvaluationRecord& r) {
    for (double v : r.x) inside = inside && v >= 1.0 && v <= 3.0;
  });
  EXPECT_TRUE(inside);
  EXPECT_NEAR(s.best_x[0], 2.0, 1e-8);
  EXPECT_NEAR(s.best_x[1], 2.5, 1e-8);
}

TEST(SearchScaling, CeresOneSidedDifferenceAtTheBoundIsExact) {
  // r = 2 (x - 2) from x = lo: the Jacobian (calls 1, 2 at u = 0 and u = h) is exact for a linear
  // residual, so the first Gauss-Newton candidate (call 3) lands on x = 2. A centred stencil
  // clipped by the box without adjusting the width would halve the slope and overshoot to 3.
  SearchOptions o;
  o.algorithm = "ceres";
  o.budget = 10;
  std::vector<double> xs;
  Objective f = [](std::span<const double> x) {
    Evaluation e;
    e.residuals = {2.0 * (x[0] - 2.0)};
    e.cost = e.residuals[0] * e.residuals[0];
    return e;
  };
  run_search({{"a", 1.0, 3.0, 1.0}}, f, o, [&](const EvaluationRecord& r) { xs.push_back(r.x[0]); });
  ASSERT_GE(xs.size(), 4u);
  EXPECT_EQ(xs[0], 1.0);
  EXPECT_EQ(xs[1], 1.0);
  EXPECT_NEAR(xs[2], 1.0 + 2.0 * o.ceres_relative_step, 1e-12);
  EXPECT_NEAR(xs[3], 2.0, 1e-3);
}

// ---- budget and observer -------------------------------------------------------------------

TEST(SearchBudget, NeverExceededAndObserverSeesEveryCallInOrder) {
  for (const std::string& a : known_algorithms()) {
    for (const char* polish : {"none", "LN_BOBYQA", "ceres"}) {
      SearchOptions o;
      o.algorithm = a;
      o.local_algorithm = polish;
      o.mlsl_local_algorithm = "LN_BOBYQA";
      o.budget = 37;
      o.xtol_rel = 0;  // no early convergence: only the budget stops
      o.ftol_rel = 0;
      Recorder rec;
      std::vector<std::vector<double>> seen;
      std::vector<long> index;
      std::vector<std::string> stages;
      Objective f = [](std::span<const double> x) {
        Evaluation e = rastrigin(x);
        e.residuals = {x[0] - kRastriginCenter[0], x[1] - kRastriginCenter[1]};
        return e;
      };
      const SearchSummary s = run_search(rastrigin_box(), rec.wrap(f), o, [&](const EvaluationRecord& r) {
        seen.emplace_back(r.x.begin(), r.x.end());
        index.push_back(r.index);
        stages.emplace_back(r.stage);
        EXPECT_EQ(r.eval.cost, rastrigin(r.x).cost);
      });
      const std::string what = a + " + " + polish;
      EXPECT_LE(static_cast<long>(rec.x.size()), o.budget) << what;
      EXPECT_EQ(static_cast<long>(rec.x.size()), s.evaluations) << what;
      EXPECT_TRUE(bitwise_equal(seen, rec.x)) << what;
      for (std::size_t i = 0; i < index.size(); ++i) EXPECT_EQ(index[i], static_cast<long>(i)) << what;
      long sum = 0;
      std::size_t k = 0;
      for (const StageSummary& st : s.stages) {
        for (long i = 0; i < st.evaluations; ++i, ++k) EXPECT_EQ(stages[k], st.algorithm) << what;
        sum += st.evaluations;
      }
      EXPECT_EQ(sum, s.evaluations) << what;
      EXPECT_EQ(s.stage_reports.size(), s.stages.size());
      // The best is the lowest cost of all calls, and its index points at it.
      ASSERT_GE(s.best_index, 0) << what;
      EXPECT_EQ(s.best_cost, *std::min_element(rec.cost.begin(), rec.cost.end())) << what;
      EXPECT_EQ(rec.cost[s.best_index], s.best_cost) << what;
      // Global NLopt stages without tolerances run to their exact share.
      if (a.rfind("G", 0) == 0) {
        EXPECT_EQ(s.stages[0].evaluations, std::string(polish) == "none" ? 37 : 27) << what;
      }
    }
  }
}

TEST(SearchBudget, CeresStopsWithinItsShare) {
  // A Ceres iteration costs at most 1 + 2n calls; it stops when the next might not fit.
  for (long budget : {9L, 10L, 50L, 123L}) {
    SearchOptions o;
    o.algorithm = "ceres";
    o.budget = budget;
    o.xtol_rel = o.ftol_rel = 0;
    long calls = 0;
    const SearchSummary s = run_search(
        box(4, -2, 2, 0.0),
        [&](std::span<const double> x) {
          ++calls;
          return rosenbrock(x);
        },
        o);
    EXPECT_EQ(calls, s.evaluations);
    EXPECT_LE(calls, budget);
    EXPECT_GT(calls, budget - 9);
    EXPECT_EQ(s.stop_reason, "MAXEVAL_REACHED") << s.BriefReport();
    EXPECT_NE(s.stage_reports[0].find("Ceres Solver Report"), std::string::npos) << s.stage_reports[0];
  }
  // Less than one Jacobian: only the start point is evaluated.
  SearchOptions o;
  o.algorithm = "ceres";
  o.budget = 5;
  const SearchSummary s = run_search(box(4, -2, 2, 0.0), rosenbrock, o);
  EXPECT_EQ(s.evaluations, 1);
  EXPECT_EQ(s.stop_reason, "MAXEVAL_REACHED");
}

// ---- determinism ---------------------------------------------------------------------------

TEST(SearchDeterminism, RepeatedRunsGiveBitIdenticalSequences) {
  struct Case {
    const char* algorithm;
    const char* polish;
  };
  const Case cases[] = {{"GN_CRS2_LM", "LN_BOBYQA"},       {"GN_ISRES", "ceres"},
                        {"GN_ESCH", "LN_SBPLX"},           {"G_MLSL", "LN_NELDERMEAD"},
                        {"GN_DIRECT_L_RAND", "LN_COBYLA"}, {"LN_PRAXIS", "none"}};
  for (const Case& c : cases) {
    auto run = [&](std::uint64_t seed) {
      SearchOptions o;
      o.algorithm = c.algorithm;
      o.local_algorithm = c.polish;
      o.budget = 400;
      o.seed = seed;
      Recorder rec;
      run_search(box(4, -2, 2, 0.0), rec.wrap(rosenbrock), o);
      return rec.x;
    };
    const auto a = run(1);
    const auto other = run(2);  // in between: NLopt's generator must be reseeded
    const auto b = run(1);
    EXPECT_TRUE(bitwise_equal(a, b)) << c.algorithm;
    EXPECT_EQ(a.size(), b.size());
    // Each of these draws from NLopt's generator (PRAXIS for its random directions).
    EXPECT_FALSE(bitwise_equal(a, other)) << c.algorithm << " ignores the seed";
  }
}

// ---- stop flag, time limit, failures --------------------------------------------------------

TEST(SearchStop, FlagSetAfterKEvaluationsStopsAtK) {
  struct Case {
    const char* algorithm;
    const char* polish;
    long k;
  };
  // k = 30 falls in the global stage (share 150), k = 170 in the polish, and ceres alone.
  const Case cases[] = {{"GN_DIRECT_L", "LN_BOBYQA", 30},
                        {"GN_DIRECT_L", "LN_BOBYQA", 170},
                        {"GN_CRS2_LM", "ceres", 170},
                        {"ceres", "none", 20}};
  for (const Case& c : cases) {
    std::atomic<bool> stop{false};
    SearchOptions o;
    o.algorithm = c.algorithm;
    o.local_algorithm = c.polish;
    o.stop = &stop;
    Recorder rec;
    const SearchSummary s =
        run_search(box(4, -2, 2, 0.0), rec.wrap(rosenbrock), o, [&](const EvaluationRecord& r) {
          if (r.index + 1 == c.k) stop = true;
        });
    EXPECT_EQ(s.evaluations, c.k) << c.algorithm << " " << c.k;
    EXPECT_EQ(static_cast<long>(rec.x.size()), c.k);
    EXPECT_TRUE(s.interrupted);
    EXPECT_EQ(s.stop_reason, "interrupted") << s.BriefReport();
    EXPECT_EQ(s.best_cost, *std::min_element(rec.cost.begin(), rec.cost.end()));
    EXPECT_TRUE(bitwise_equal({s.best_x}, {rec.x[s.best_index]}));
    if (std::string(c.polish) != "none" && c.k < 150) {
      ASSERT_EQ(s.stages.size(), 2u);
      EXPECT_EQ(s.stages[1].stop_reason, "skipped");
    }
  }
}

TEST(SearchStop, FlagSetBeforeTheStartEvaluatesNothing) {
  std::atomic<bool> stop{true};
  SearchOptions o;
  o.stop = &stop;
  const std::vector<SearchParameter> p = box(2, -2, 2, 0.5);
  const SearchSummary s = run_search(p, rosenbrock, o);
  EXPECT_EQ(s.evaluations, 0);
  EXPECT_TRUE(s.interrupted);
  EXPECT_EQ(s.best_index, -1);
  EXPECT_TRUE(std::isinf(s.best_cost));
  EXPECT_NEAR(s.best_x[0], 0.5, 1e-15);
}

TEST(SearchStop, TimeLimitStopsAndIsReported) {
  for (const char* a : {"GN_DIRECT_L", "LN_BOBYQA", "ceres"}) {
    SearchOptions o;
    o.algorithm = a;
    o.budget = 100000;
    o.xtol_rel = o.ftol_rel = 0;
    o.max_time_s = 0.05;
    long calls = 0;
    const SearchSummary s = run_search(
        box(2, -2, 2, 0.0),
        [&](std::span<const double> x) {
          ++calls;
          std::this_thread::sleep_for(std::chrono::milliseconds(1));
          return rosenbrock(x);
        },
        o);
    EXPECT_TRUE(s.time_limit_reached) << a << ": " << s.BriefReport();
    EXPECT_EQ(s.stop_reason, "MAXTIME_REACHED") << a;
    EXPECT_GT(calls, 0) << a;
    EXPECT_LT(calls, 1000) << a;
    EXPECT_EQ(calls, s.evaluations) << a;
    EXPECT_NE(s.BriefReport().find("not reproducible"), std::string::npos) << a;
  }
}

TEST(SearchStop, DivergedBestIsReported) {
  SearchOptions o;
  o.budget = 50;
  const SearchSummary s = run_search(
      box(2, -2, 2, 0.0),
      [](std::span<const double> x) {
        Evaluation e = rosenbrock(x);
        e.n_diverged = x[0] > 0 ? 3 : 0;  // the good half diverges: the best does too
        return e;
      },
      o);
  EXPECT_GT(s.best_x[0], 0);
  EXPECT_EQ(s.best_n_diverged, 3);
  EXPECT_NE(s.BriefReport().find("3 diverged"), std::string::npos);
}

TEST(SearchStop, NanCostNeverBecomesTheBest) {
  SearchOptions o;
  o.budget = 60;
  const SearchSummary s = run_search(
      box(2, -2, 2, 0.0),
      [](std::span<const double> x) {
        Evaluation e = rosenbrock(x);
        if (x[0] < 0) e.cost = std::numeric_limits<double>::quiet_NaN();
        return e;
      },
      o);
  EXPECT_FALSE(std::isnan(s.best_cost));
  EXPECT_GE(s.best_x[0], 0);
}

TEST(SearchStop, ObjectiveAndObserverExceptionsPropagate) {
  for (const char* a : {"GN_DIRECT_L", "G_MLSL_LDS", "LN_BOBYQA", "ceres"}) {
    SearchOptions o;
    o.algorithm = a;
    long calls = 0;
    Objective f = [&](std::span<const double> x) {
      if (++calls == 12) throw std::runtime_error("simulator exploded");
      return rosenbrock(x);
    };
    try {
      run_search(box(2, -2, 2, 0.0), f, o);
      ADD_FAILURE() << a << ": no exception";
    } catch (const std::runtime_error& e) {
      EXPECT_STREQ(e.what(), "simulator exploded") << a;
    }
    EXPECT_EQ(calls, 12) << a << ": no call after the throw";
    EXPECT_THROW(run_search(box(2, -2, 2, 0.0), rosenbrock, o,
                            [](const EvaluationRecord& r) {
                              if (r.index == 5) throw std::runtime_error("disk full");
                            }),
                 std::runtime_error)
        << a;
  }
}

TEST(SearchStop, CeresRejectsAChangingResidualCount) {
  SearchOptions o;
  o.algorithm = "ceres";
  long calls = 0;
  Objective f = [&](std::span<const double> x) {
    Evaluation e = rosenbrock(x);
    if (++calls == 4) e.residuals.pop_back();
    return e;
  };
  try {
    run_search(box(2, -2, 2, 0.0), f, o);
    ADD_FAILURE() << "no exception";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("residuals"), std::string::npos) << e.what();
  }
}

TEST(SearchStop, CeresWithoutResidualsFailsTheStageOnly) {
  SearchOptions o;
  o.local_algorithm = "ceres";
  o.budget = 100;
  const SearchSummary s = run_search(rastrigin_box(), rastrigin, o);  // no residuals
  ASSERT_EQ(s.stages.size(), 2u);
  EXPECT_EQ(s.stages[1].stop_reason, "FAILURE");
  EXPECT_NE(s.stages[1].message.find("residuals"), std::string::npos);
  EXPECT_EQ(s.evaluations, 76);                            // 75 DIRECT + the one call that found no residuals
  EXPECT_LT(max_error(s.best_x, kRastriginCenter), 0.05);  // the global stage's best is kept
}

// ---- validation ----------------------------------------------------------------------------

TEST(SearchOptionsValidation, DefaultsAreValid) {
  std::string error;
  EXPECT_TRUE(SearchOptions{}.IsValid(box(3, -1, 1, 0), &error)) << error;
  EXPECT_TRUE(SearchOptions{}.IsValid({{"k", 1e-3, 10, 1, true}}, nullptr));
}

TEST(SearchOptionsValidation, MessagesNameTheProblem) {
  struct Case {
    const char* what;
    std::function<void(SearchOptions&, std::vector<SearchParameter>&)> edit;
    std::vector<std::string> expected;  // substrings of the message
  };
  const double inf = std::numeric_limits<double>::infinity();
  const Case cases[] = {
      {"unknown algorithm",
       [](auto& o, auto&) { o.algorithm = "GN_FOO"; },
       {"algorithm = 'GN_FOO'", "GN_DIRECT_L"}},
      {"gradient-based", [](auto& o, auto&) { o.algorithm = "LD_MMA"; }, {"LD_MMA", "gradient"}},
      {"gradient-based global", [](auto& o, auto&) { o.algorithm = "GD_STOGO"; }, {"GD_STOGO", "gradient"}},
      {"gradient-based local",
       [](auto& o, auto&) { o.local_algorithm = "LD_LBFGS"; },
       {"local_algorithm = 'LD_LBFGS'", "gradient"}},
      {"prefix", [](auto& o, auto&) { o.algorithm = "NLOPT_GN_DIRECT_L"; }, {"NLOPT_", "'GN_DIRECT_L'"}},
      {"global as local",
       [](auto& o, auto&) { o.local_algorithm = "GN_CRS2_LM"; },
       {"local_algorithm = 'GN_CRS2_LM'", "global"}},
      {"MLSL without local",
       [](auto& o, auto&) {
         o.algorithm = "G_MLSL_LDS";
         o.local_algorithm = "none";
       },
       {"local_algorithm = 'none'", "G_MLSL_LDS", "mlsl_local_algorithm"}},
      {"MLSL with ceres",
       [](auto& o, auto&) {
         o.algorithm = "G_MLSL";
         o.mlsl_local_algorithm = "ceres";
       },
       {"mlsl_local_algorithm = 'ceres'"}},
      {"budget", [](auto& o, auto&) { o.budget = 0; }, {"budget = 0", ">= 1"}},
      {"global_fraction", [](auto& o, auto&) { o.global_fraction = 0; }, {"global_fraction = 0", "(0, 1]"}},
      {"max_time_s", [](auto& o, auto&) { o.max_time_s = -1; }, {"max_time_s = -1"}},
      {"xtol_rel", [](auto& o, auto&) { o.xtol_rel = -1e-3; }, {"xtol_rel = -0.001"}},
      {"ftol_rel", [](auto& o, auto&) { o.ftol_rel = std::nan(""); }, {"ftol_rel = nan"}},
      {"ceres step", [](auto& o, auto&) { o.ceres_relative_step = 0; }, {"ceres_relative_step = 0"}},
      {"polish step", [](auto& o, auto&) { o.polish_initial_step = 0.7; }, {"polish_initial_step = 0.7"}},
      {"mlsl cap", [](auto& o, auto&) { o.mlsl_local_maxeval = -2; }, {"mlsl_local_maxeval = -2"}},
      {"lo >= hi",
       [](auto&, auto& p) {
         p[1].lo = 2;
         p[1].hi = 2;
       },
       {"parameter 'x1'", "lo < hi", "lo = 2"}},
      {"lo > hi", [](auto&, auto& p) { p[0].lo = 3; }, {"parameter 'x0'", "lo < hi", "lo = 3", "hi = 2"}},
      {"log lo <= 0",
       [](auto&, auto& p) {
         p[2].log = true;
         p[2].lo = 0;
       },
       {"parameter 'x2'", "log", "lo > 0", "lo = 0"}},
      {"start outside",
       [](auto&, auto& p) { p[0].start = 2.5; },
       {"parameter 'x0'", "start = 2.5", "[-2, 2]"}},
      {"start nan", [](auto&, auto& p) { p[0].start = std::nan(""); }, {"parameter 'x0'", "start = nan"}},
      {"infinite bound", [=](auto&, auto& p) { p[1].hi = inf; }, {"parameter 'x1'", "finite", "hi = inf"}},
      {"nan bound", [](auto&, auto& p) { p[1].lo = std::nan(""); }, {"parameter 'x1'", "finite", "lo = nan"}},
      {"empty name", [](auto&, auto& p) { p[1].name = ""; }, {"parameter 1", "name"}},
      {"duplicate name", [](auto&, auto& p) { p[2].name = "x0"; }, {"parameter 'x0'", "twice"}},
      {"no parameters", [](auto&, auto& p) { p.clear(); }, {"parameters"}},
  };
  for (const Case& c : cases) {
    SearchOptions o;
    std::vector<SearchParameter> p = box(3, -2, 2, 0.0);
    c.edit(o, p);
    std::string error;
    EXPECT_FALSE(o.IsValid(p, &error)) << c.what;
    for (const std::string& s : c.expected)
      EXPECT_NE(error.find(s), std::string::npos) << c.what << ": '" << s << "' not in: " << error;
    EXPECT_THROW(run_search(p, rosenbrock, o), std::invalid_argument) << c.what;
  }
}

TEST(SearchOptionsValidation, KnownAlgorithms) {
  const std::vector<std::string> k = known_algorithms();
  for (const char* a : {"GN_DIRECT_L", "GN_CRS2_LM", "GN_ISRES", "GN_ESCH", "G_MLSL_LDS", "LN_BOBYQA",
                        "LN_SBPLX", "LN_NELDERMEAD", "LN_COBYLA", "ceres"})
    EXPECT_NE(std::find(k.begin(), k.end(), a), k.end()) << a;
  for (const std::string& a : k) {
    EXPECT_NE(a.substr(0, 3), "LD_");
    EXPECT_NE(a.substr(0, 3), "GD_");
    SearchOptions o;
    o.algorithm = a;
    EXPECT_TRUE(o.IsValid(box(2, 0, 1, 0.5), nullptr)) << a;
  }
  EXPECT_EQ(k.back(), "ceres");
}

TEST(SearchReport, BriefReportNamesStagesAndCounts) {
  SearchOptions o;
  o.budget = 40;
  const SearchSummary s = run_search(box(2, -2, 2, 0.0), rosenbrock, o);
  const std::string r = s.BriefReport();
  EXPECT_NE(r.find("40 evaluations"), std::string::npos) << r;
  EXPECT_NE(r.find("GN_DIRECT_L 30 MAXEVAL_REACHED"), std::string::npos) << r;
  EXPECT_NE(r.find("LN_BOBYQA 10"), std::string::npos) << r;
  ASSERT_EQ(s.stage_reports.size(), 2u);
  EXPECT_EQ(s.stage_reports[0].rfind("GN_DIRECT_L: 30 evaluations, MAXEVAL_REACHED", 0), 0u)
      << s.stage_reports[0];
}

}  // namespace
}  // namespace quadtune

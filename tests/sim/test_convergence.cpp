// Integration error of the shipped conical experiment (experiments/conical.toml exactly as it is,
// with its noise, disturbances, weight change and seed): the default integration_substeps must be
// within 1e-6 m in position of a run with 16x the substeps, and RK4's order must show (halving
// the step divides the error by about 16).
#include <algorithm>
#include <cstdio>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "experiments/io/config.h"
#include "experiments/workflows/settings.h"
#include "sim/simulator.h"
#include "tests/support.h"

namespace quadtune {
namespace {

using test_support::kConical;

class PositionSink final : public StepSink {
 public:
  void record(const StepRecord& row, std::span<const double>) override { pos.push_back(row.state.head<3>()); }
  std::vector<Eigen::Vector3d> pos;
};

std::vector<Eigen::Vector3d> fly(const Scenario& base, int substeps) {
  Scenario s = base;
  s.integration_substeps = substeps;
  PositionSink sink;
  const RunResult r = simulate(s, &sink);
  EXPECT_EQ(r.status, RunStatus::kOk) << "substeps " << substeps << ": " << r.reason;
  EXPECT_EQ(static_cast<long>(sink.pos.size()), s.steps());
  return sink.pos;
}

std::string sci(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.3e", v);
  return buf;
}

// max over all rows of |p - p_fine| (m)
double max_error(const std::vector<Eigen::Vector3d>& a, const std::vector<Eigen::Vector3d>& fine) {
  EXPECT_EQ(a.size(), fine.size());
  double m = 0.0;
  for (std::size_t k = 0; k < std::min(a.size(), fine.size()); ++k) m = std::max(m, (a[k] - fine[k]).norm());
  return m;
}

TEST(Convergence, ShippedSubstepsAreWithin1e6MetresOf16xFiner) {
  const Scenario s = load_checked_experiment(kConical).scenario;
  ASSERT_EQ(s.duration_s, 60.0);
  ASSERT_TRUE(s.noise.enabled);
  ASSERT_TRUE(s.disturbances_enabled);
  const int n = s.integration_substeps;
  const double err = max_error(fly(s, n), fly(s, 16 * n));
  RecordProperty("max_position_error_m", sci(err));
  EXPECT_LT(err, 1e-6) << "integration_substeps = " << n << " vs " << 16 * n;
  EXPECT_GT(err, 0.0);  // a different step must change something: the comparison is not vacuous
}

TEST(Convergence, Rk4OrderShowsBetweenOneAndTwoSubsteps) {
  const Scenario s = load_checked_experiment(kConical).scenario;
  const auto fine = fly(s, 64);
  const double e1 = max_error(fly(s, 1), fine), e2 = max_error(fly(s, 2), fine);
  RecordProperty("error_substeps_1", sci(e1));
  RecordProperty("error_substeps_2", sci(e2));
  EXPECT_GT(e1 / e2, 8.0) << "errors " << e1 << " (1 substep) and " << e2 << " (2 substeps)";
}

}  // namespace
}  // namespace quadtune

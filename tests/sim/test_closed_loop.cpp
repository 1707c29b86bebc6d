// The shipped controllers in the paper's closed loop: experiments/conical.toml exactly as shipped
// (measurement noise, disturbances eq. 43-47, weight change) for the test seeds 1..20, which are
// disjoint from the tuning seeds 101-106 the defaults were chosen on.
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "experiments/io/config.h"
#include "experiments/workflows/settings.h"
#include "sim/simulator.h"

namespace quadtune {
namespace {

std::vector<Scenario> seeds_1_to_20(const std::string& controller) {
  std::vector<Scenario> v;
  for (int seed = 1; seed <= 20; ++seed)
    v.push_back(load_checked_experiment(QUADTUNE_SOURCE_DIR "/experiments/conical.toml",
                                        {"experiment.controller=\"" + controller + "\"",
                                         "experiment.seed=" + std::to_string(seed)})
                    .scenario);
  return v;
}

void expect_no_divergence(const std::string& controller) {
  const auto scenarios = seeds_1_to_20(controller);
  const auto results = simulate_batch(scenarios, 2);
  for (std::size_t i = 0; i < results.size(); ++i) {
    EXPECT_EQ(results[i].status, RunStatus::kOk)
        << controller << " seed " << i + 1 << ": " << results[i].reason;
    EXPECT_EQ(results[i].rows, scenarios[i].steps()) << controller << " seed " << i + 1;
  }
}

TEST(ClosedLoop, PidFliesSeeds1To20WithoutDivergence) { expect_no_divergence("pid"); }
TEST(ClosedLoop, FuzzyPidFliesSeeds1To20WithoutDivergence) { expect_no_divergence("fuzzy_pid"); }
TEST(ClosedLoop, FelFliesSeeds1To20WithoutDivergence) { expect_no_divergence("fel"); }

TEST(ClosedLoop, BatchIsIdenticalForOneAndTwoThreads) {
  const auto scenarios = seeds_1_to_20("fel");
  const auto one = simulate_batch(std::span(scenarios).first(6), 1);
  const auto two = simulate_batch(std::span(scenarios).first(6), 2);
  for (std::size_t i = 0; i < one.size(); ++i) {
    for (int c = 0; c < kNumChannels; ++c)
      for (int m = 0; m < 7; ++m) {
        const double a = one[i].metrics.channel[c][m], b = two[i].metrics.channel[c][m];
        if (std::isnan(a))
          EXPECT_TRUE(std::isnan(b));
        else
          EXPECT_EQ(a, b) << "run " << i << " channel " << c << " metric "
                          << m;  // bitwise, not approximately
      }
    ASSERT_TRUE(one[i].fel_final_weights && two[i].fel_final_weights);
    EXPECT_EQ((*one[i].fel_final_weights)[0].w1, (*two[i].fel_final_weights)[0].w1);
  }
}

TEST(ClosedLoop, FelNetworkActuallyActsInTheLoop) {
  // The network's command is not identically zero and its weights move: FEL is not a PID in disguise.
  const Scenario sc = seeds_1_to_20("fel")[0];
  struct Sink : StepSink {
    double max_abs_unn = 0.0;
    void record(const StepRecord& r, std::span<const double>) override {
      for (double u : r.attitude.u_nn) max_abs_unn = std::max(max_abs_unn, std::abs(u));
    }
  } sink;
  const RunResult r = simulate(sc, &sink);
  ASSERT_EQ(r.status, RunStatus::kOk);
  EXPECT_GT(sink.max_abs_unn, 0.0);
  Rng init = Rng::for_stream(sc.seed, "fel_init");
  const FelAttitude fresh(sc.controller.fel, sc.controller.pid, sc.control_period_s, init);
  EXPECT_NE(fresh.weights()[0].w2, (*r.fel_final_weights)[0].w2);
}

}  // namespace
}  // namespace quadtune

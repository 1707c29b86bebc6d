// Resampling onto the control period (sim/log_resample.h) against hand-computed values: linear
// interpolation of states, the hold of inputs at t_k + h/2 under jitter, gaps cut into pieces.
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>

#include <gtest/gtest.h>

#include "sim/log_resample.h"

namespace quadtune {
namespace {

ResampleOptions grid(double h, double max_gap) {
  ResampleOptions o;
  o.control_period_s = h;
  o.max_gap_s = max_gap;
  return o;
}

TEST(LogResample, InterpolatesStatesLinearlyAndTakesExactSamplesAsTheyAre) {
  // Samples at 0, 0.025, 0.04, 0.1 s; grid h = 0.02 from 0 to 0.1.
  const LogChannel x{"x", {0.0, 0.025, 0.04, 0.1}, {1.0, 2.0, 5.0, 11.0}, ResampleRule::kInterpolate};
  const ResampledLog r = resample_log({x}, grid(0.02, 0.1));
  ASSERT_EQ(r.t.size(), 6u);
  // 0.02: 1 + (2 - 1) 0.02/0.025 = 1.8 (0.005 s from a sample); 0.04: the sample 5; 0.06 and
  // 0.08 lie 0.02 s from the nearest sample, more than h/2: unobserved; 0.1: the sample 11.
  const double expected[6] = {1.0, 1.8, 5.0, NAN, NAN, 11.0};
  for (int k = 0; k < 6; ++k) {
    EXPECT_NEAR(r.t[k], 0.02 * k, 1e-15) << k;
    if (std::isnan(expected[k]))
      EXPECT_TRUE(std::isnan(r.values[0][k])) << k;
    else
      EXPECT_NEAR(r.values[0][k], expected[k], 1e-12) << k;
  }
  EXPECT_TRUE(r.piece_starts.empty());
  // On a grid of h = 0.05 every row is within h/2 of a sample: 0.05 = 5 + 6 (0.01/0.06) = 6.
  const ResampledLog coarse = resample_log({x}, grid(0.05, 0.1));
  ASSERT_EQ(coarse.t.size(), 3u);
  EXPECT_NEAR(coarse.values[0][1], 6.0, 1e-12);
}

TEST(LogResample, HoldsTheInputLoggedUpToHalfAPeriodLateAndStartsWhereEveryChannelHasStarted) {
  // Inputs at 100 Hz stamped with jitter (+0.3, -0.2, +0.4, -0.1, +0.2 ms); states from 0.01 s.
  const LogChannel u{"u", {0.0003, 0.0098, 0.0204, 0.0299, 0.0402}, {10, 11, 12, 13, 14}, ResampleRule::kHold};
  const LogChannel x{"x", {0.01, 0.02, 0.03, 0.04}, {0, 1, 2, 3}, ResampleRule::kInterpolate};
  const ResampledLog r = resample_log({u, x}, grid(0.01, 0.05));
  // Grid from the latest first sample (0.01) to the earliest last one (0.04).
  ASSERT_EQ(r.t.size(), 4u);
  EXPECT_DOUBLE_EQ(r.t.front(), 0.01);
  // The latest input at or before t_k + 5 ms: 0.0098 -> 11 at 0.01, 0.0204 -> 12 at 0.02 (a hold
  // at t_k itself would still give 11 there: one period late), 13, 14.
  const double held[4] = {11, 12, 13, 14};
  for (int k = 0; k < 4; ++k) {
    EXPECT_EQ(r.values[0][k], held[k]) << k;
    EXPECT_NEAR(r.values[1][k], k, 1e-12) << k;
  }
}

TEST(LogResample, AGapLongerThanMaxGapCutsTheGridIntoPieces) {
  // h = 0.125 s (binary-exact times). Position samples every 0.125 s from 0 to 2 s except
  // (0.5, 1.25): a step of 0.75 s > max_gap 0.5 s. Grid times 0.625 .. 1.125 (five) fall in it.
  LogChannel x{"x", {}, {}, ResampleRule::kInterpolate};
  for (int i = 0; i <= 16; ++i) {
    const double t = 0.125 * i;
    if (t > 0.5 && t < 1.25) continue;
    x.t.push_back(t);
    x.v.push_back(2.0 * t);
  }
  LogChannel u{"u", {}, {}, ResampleRule::kHold};
  for (int i = 0; i <= 16; ++i) u.t.push_back(0.125 * i), u.v.push_back(i);
  const ResampledLog r = resample_log({x, u}, grid(0.125, 0.5));
  EXPECT_EQ(r.grid_points_dropped, 5u);
  ASSERT_EQ(r.t.size(), 12u);
  ASSERT_EQ(r.piece_starts.size(), 1u);
  EXPECT_EQ(r.piece_starts[0], 5u);  // rows 0..4 are 0 .. 0.5 s; row 5 is 1.25 s
  EXPECT_DOUBLE_EQ(r.t[4], 0.5);
  EXPECT_DOUBLE_EQ(r.t[5], 1.25);
  for (std::size_t k = 0; k < r.t.size(); ++k) {
    EXPECT_DOUBLE_EQ(r.values[0][k], 2.0 * r.t[k]) << k;
    EXPECT_DOUBLE_EQ(r.values[1][k], r.t[k] / 0.125) << k;
  }
  // With max_gap 0.75 s the same samples are one piece; inside the pause the rows are farther than
  // h/2 from any sample: x unobserved there, u held.
  const ResampledLog whole = resample_log({x, u}, grid(0.125, 0.75));
  EXPECT_EQ(whole.t.size(), 17u);
  EXPECT_TRUE(whole.piece_starts.empty());
  EXPECT_TRUE(std::isnan(whole.values[0][7]));
  EXPECT_DOUBLE_EQ(whole.values[1][7], 7.0);
}

TEST(LogResample, RefusesUnorderedTimesNoOverlapAndATooSmallGapTolerance) {
  auto message = [](const std::vector<LogChannel>& ch, const ResampleOptions& o) {
    try {
      resample_log(ch, o);
    } catch (const std::invalid_argument& e) {
      return std::string(e.what());
    }
    return std::string("nothing thrown");
  };
  const LogChannel a{"pos.csv: x", {0.0, 0.02, 0.02}, {0, 1, 2}, ResampleRule::kInterpolate};
  EXPECT_NE(message({a}, grid(0.01, 0.05)).find("pos.csv: x: sample 2"), std::string::npos);
  const LogChannel b{"b", {0.0, 0.1}, {0, 1}, ResampleRule::kInterpolate};
  const LogChannel c{"c", {0.5, 0.6}, {0, 1}, ResampleRule::kHold};
  EXPECT_NE(message({b, c}, grid(0.01, 0.05)).find("less than one control period"), std::string::npos);
  EXPECT_NE(message({b}, grid(0.01, 0.005)).find("max_gap"), std::string::npos);
  const LogChannel nan{"n", {0.0, 0.1}, {0, std::numeric_limits<double>::quiet_NaN()}, ResampleRule::kHold};
  EXPECT_NE(message({nan}, grid(0.01, 0.5)).find("n: sample 1 is not finite"), std::string::npos);
}

}  // namespace
}  // namespace quadtune

// Tracking metrics of docs/outputs.md against a hand-computed 4-row series.
#include <cmath>

#include <gtest/gtest.h>

#include "sim/metrics.h"

namespace quadtune {
namespace {

// 4 rows, h = 0.5 s, t_k = 0, 0.5, 1.0, 1.5. Errors e per channel and commands u:
//   x:     e = 1, -2, 3, -1                       (u ignored)
//   y:     e = 2, -4, 6, -2   (2x the x errors)   (u ignored)
//   z:     e = 0.5, 0.5, -1, 2    u = T = 4, 5, -6, 3
//   phi:   e = 0.1, 0, -0.1, 0.2  u = 0.01, -0.02, 0.03, -0.04
//   theta: e = 0, 0, 0, 0         u = 1, 1, 1, 1
//   psi:   e = -3, 0, 0, 0        u = 0, 0, 0, 0
Metrics hand_series() {
  const double t[4] = {0.0, 0.5, 1.0, 1.5};
  const double e[4][6] = {
      {1, 2, 0.5, 0.1, 0, -3}, {-2, -4, 0.5, 0, 0, 0}, {3, 6, -1, -0.1, 0, 0}, {-1, -2, 2, 0.2, 0, 0}};
  const double u[4][6] = {
      {99, 99, 4, 0.01, 1, 0}, {99, 99, 5, -0.02, 1, 0}, {99, 99, -6, 0.03, 1, 0}, {99, 99, 3, -0.04, 1, 0}};
  MetricsAccumulator acc;
  for (int k = 0; k < 4; ++k) {
    std::array<double, kNumChannels> ek, uk;
    for (int c = 0; c < 6; ++c) {
      ek[c] = e[k][c];
      uk[c] = u[k][c];
    }
    acc.add(t[k], ek, uk);
  }
  EXPECT_EQ(acc.rows(), 4);
  return acc.finish(0.5);
}

TEST(Metrics, XChannelByHand) {
  const ChannelMetrics m = hand_series().channel[kChX];
  // sum|e| = 7, sum e^2 = 15, sum t|e| = 0 + 1 + 3 + 1.5 = 5.5, sum t e^2 = 0 + 2 + 9 + 1.5 = 12.5
  EXPECT_NEAR(m.rmse, std::sqrt(15.0 / 4.0), 1e-15);  // 1.9364916731037085
  EXPECT_NEAR(m.rmse, 1.9364916731037085, 1e-15);
  EXPECT_NEAR(m.mae, 1.75, 1e-15);
  EXPECT_NEAR(m.iae, 3.5, 1e-15);
  EXPECT_NEAR(m.ise, 7.5, 1e-15);
  EXPECT_NEAR(m.itae, 2.75, 1e-15);
  EXPECT_NEAR(m.itse, 6.25, 1e-15);
  EXPECT_TRUE(std::isnan(m.iac));
}

TEST(Metrics, YChannelScalesWithTheErrors) {
  const ChannelMetrics m = hand_series().channel[kChY];
  // Errors doubled: RMSE, MAE, IAE, ITAE double; ISE, ITSE quadruple.
  EXPECT_NEAR(m.rmse, 2.0 * 1.9364916731037085, 1e-14);
  EXPECT_NEAR(m.mae, 3.5, 1e-15);
  EXPECT_NEAR(m.iae, 7.0, 1e-15);
  EXPECT_NEAR(m.ise, 30.0, 1e-14);
  EXPECT_NEAR(m.itae, 5.5, 1e-15);
  EXPECT_NEAR(m.itse, 25.0, 1e-14);
  EXPECT_TRUE(std::isnan(m.iac));
}

TEST(Metrics, ZChannelByHand) {
  const ChannelMetrics m = hand_series().channel[kChZ];
  // sum|e| = 4, sum e^2 = 5.5, sum t|e| = 0 + 0.25 + 1 + 3 = 4.25, sum t e^2 = 0 + 0.125 + 1 + 6 = 7.125,
  // sum|u| = 4 + 5 + 6 + 3 = 18
  EXPECT_NEAR(m.rmse, std::sqrt(5.5 / 4.0), 1e-15);
  EXPECT_NEAR(m.mae, 1.0, 1e-15);
  EXPECT_NEAR(m.iae, 2.0, 1e-15);
  EXPECT_NEAR(m.ise, 2.75, 1e-15);
  EXPECT_NEAR(m.itae, 2.125, 1e-15);
  EXPECT_NEAR(m.itse, 3.5625, 1e-15);
  EXPECT_NEAR(m.iac, 9.0, 1e-15);
}

TEST(Metrics, AngleChannelsByHand) {
  const Metrics all = hand_series();
  const ChannelMetrics phi = all.channel[kChPhi];
  // sum|e| = 0.4, sum e^2 = 0.06, sum t|e| = 0.1 + 0.3 = 0.4, sum t e^2 = 0.01 + 0.06 = 0.07, sum|u| = 0.1
  EXPECT_NEAR(phi.rmse, std::sqrt(0.015), 1e-15);
  EXPECT_NEAR(phi.mae, 0.1, 1e-15);
  EXPECT_NEAR(phi.iae, 0.2, 1e-15);
  EXPECT_NEAR(phi.ise, 0.03, 1e-15);
  EXPECT_NEAR(phi.itae, 0.2, 1e-15);
  EXPECT_NEAR(phi.itse, 0.035, 1e-15);
  EXPECT_NEAR(phi.iac, 0.05, 1e-15);
  const ChannelMetrics th = all.channel[kChTheta];
  for (int i = 0; i < 6; ++i) EXPECT_EQ(th[i], 0.0) << kMetricNames[i];
  EXPECT_NEAR(th.iac, 2.0, 1e-15);  // 0.5 * 4
  const ChannelMetrics psi = all.channel[kChPsi];
  // A single error of -3 at t = 0: time-weighted metrics are 0.
  EXPECT_NEAR(psi.rmse, 1.5, 1e-15);  // sqrt(9 / 4)
  EXPECT_NEAR(psi.mae, 0.75, 1e-15);
  EXPECT_NEAR(psi.iae, 1.5, 1e-15);
  EXPECT_NEAR(psi.ise, 4.5, 1e-15);
  EXPECT_EQ(psi.itae, 0.0);
  EXPECT_EQ(psi.itse, 0.0);
  EXPECT_EQ(psi.iac, 0.0);
  EXPECT_EQ(all.rows, 4);
}

TEST(Metrics, IndexFollowsMetricNames) {
  const ChannelMetrics m = hand_series().channel[kChZ];
  ASSERT_EQ(kMetricNames.size(), 7u);
  EXPECT_EQ(kMetricNames[0], "RMSE");
  EXPECT_EQ(kMetricNames[6], "IAC");
  const double expected[7] = {std::sqrt(5.5 / 4.0), 1.0, 2.0, 2.75, 2.125, 3.5625, 9.0};
  for (int i = 0; i < 7; ++i) EXPECT_NEAR(m[i], expected[i], 1e-15) << kMetricNames[i];
  EXPECT_TRUE(std::isnan(m[7]));
  EXPECT_TRUE(std::isnan(m[-1]));
  EXPECT_EQ(kChannelNames[kChX], "x");
  EXPECT_EQ(kChannelNames[kChPsi], "psi");
}

TEST(Metrics, ZeroRowsGiveNan) {
  const MetricsAccumulator acc;
  const Metrics m = acc.finish(0.01);
  EXPECT_EQ(m.rows, 0);
  for (int c = 0; c < kNumChannels; ++c)
    for (int i = 0; i < 7; ++i)
      EXPECT_TRUE(std::isnan(m.channel[c][i])) << kChannelNames[c] << " " << kMetricNames[i];
}

}  // namespace
}  // namespace quadtune

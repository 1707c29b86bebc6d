// Discrete PID, paper eq. (38), against a hand-computed error sequence, and the PID attitude
// controller's error convention e = ref - meas per axis.
#include <cmath>
#include <limits>
#include <numbers>
#include <string>

#include <gtest/gtest.h>

#include "sim/pid.h"

namespace quadtune {
namespace {

TEST(Pid, MatchesEq38OnAHandComputedSequence) {
  // h = 0.1 s, kp = 2, ki = 0.5, kd = 0.3;  u_k = kp e_k + ki h sum_{j<=k} e_j + kd (e_k - e_{k-1}) / h
  //  k  e_k    sum    de      u_k
  //  0  1.0    1.0    0 (k=0) 2*1    + 0.05*1.0  + 0            =  2.05
  //  1  0.5    1.5   -0.5     2*0.5  + 0.05*1.5  + 3*(-0.5)     = -0.425
  //  2 -0.25   1.25  -0.75    2*-.25 + 0.05*1.25 + 3*(-0.75)    = -2.6875
  //  3  0.0    1.25   0.25    0      + 0.05*1.25 + 3*0.25       =  0.8125
  //  4  2.0    3.25   2.0     4      + 0.05*3.25 + 3*2          = 10.1625
  Pid pid(0.1);
  const PidGains g{2.0, 0.5, 0.3};
  const double e[5] = {1.0, 0.5, -0.25, 0.0, 2.0};
  const double u[5] = {2.05, -0.425, -2.6875, 0.8125, 10.1625};
  EXPECT_EQ(pid.difference(1.0), 0.0);  // before the first step
  for (int k = 0; k < 5; ++k) EXPECT_NEAR(pid.update(e[k], g), u[k], 1e-12) << "k = " << k;
  EXPECT_NEAR(pid.difference(1.5), -0.5, 1e-15);  // e - e_4
  EXPECT_EQ(pid.h(), 0.1);
}

TEST(Pid, DerivativeIsZeroAtTheFirstStepWhateverTheError) {
  Pid pid(0.01);
  const PidGains d_only{0.0, 0.0, 1.0};
  EXPECT_EQ(pid.update(5.0, d_only), 0.0);            // k = 0: no derivative kick
  EXPECT_NEAR(pid.update(5.5, d_only), 50.0, 1e-10);  // (5.5 - 5) / 0.01
}

TEST(Pid, GainsArePerCallAndTheStateIsShared) {
  // The same integrator and difference serve gain-scheduled controllers: changing the gains
  // between calls scales today's terms, not the accumulated sum.
  Pid pid(0.5);
  EXPECT_NEAR(pid.update(1.0, {1.0, 1.0, 0.0}), 1.0 + 0.5 * 1.0, 1e-15);
  EXPECT_NEAR(pid.update(1.0, {0.0, 4.0, 0.0}), 4.0 * 0.5 * 2.0, 1e-15);
}

TEST(Pid, FilteredDerivativeIsTheFirstOrderLowPassOfTheDifferenceQuotient) {
  // h = 0.1 s, f_c = ln 2 / (2 pi h) so that b = 1 - exp(-2 pi f_c h) = 0.5.
  // e = 1, 0.5, -0.25, 0, 2 -> q = (e_k - e_{k-1}) / h = 0, -5, -7.5, 2.5, 20
  // D_k = D_{k-1} + 0.5 (q_k - D_{k-1}), D_{-1} = 0 -> 0, -2.5, -5, -1.25, 9.375
  // u_k = 2 e_k + 0.05 sum_k + 0.3 D_k -> 2.05, 0.325, -1.9375, -0.3125, 6.975
  Pid pid(0.1, {DerivativeSource::kFiltered, std::log(2.0) / (2.0 * std::numbers::pi * 0.1)});
  const PidGains g{2.0, 0.5, 0.3};
  const double e[5] = {1.0, 0.5, -0.25, 0.0, 2.0};
  const double D[5] = {0.0, -2.5, -5.0, -1.25, 9.375};
  const double u[5] = {2.05, 0.325, -1.9375, -0.3125, 6.975};
  for (int k = 0; k < 5; ++k) {
    EXPECT_NEAR(pid.rate(e[k]), D[k], 1e-12) << "k = " << k;
    EXPECT_NEAR(pid.difference(e[k]), 0.1 * D[k], 1e-13) << "k = " << k;  // the fuzzy PID's de(k)
    EXPECT_NEAR(pid.update(e[k], g), u[k], 1e-12) << "k = " << k;
  }
}

TEST(Pid, GyroDerivativeIsReferenceRateMinusMeasuredEulerRate) {
  // h = 0.1 s; reference r = 0.2, 0.3, 0.1, 0.1, 0.5; measured Euler rate w = 0.5, -1, 2, 0, 1
  // D_k = (r_k - r_{k-1}) / h - w_k, the reference term 0 at k = 0 -> -0.5, 2, -4, 0, 3
  // e as above: u_k = 2 e_k + 0.05 sum_k + 0.3 D_k -> 1.9, 1.675, -1.6375, 0.0625, 5.0625
  Pid pid(0.1, {DerivativeSource::kGyro, 5.0});
  const PidGains g{2.0, 0.5, 0.3};
  const double e[5] = {1.0, 0.5, -0.25, 0.0, 2.0};
  const double r[5] = {0.2, 0.3, 0.1, 0.1, 0.5};
  const double w[5] = {0.5, -1.0, 2.0, 0.0, 1.0};
  const double D[5] = {-0.5, 2.0, -4.0, 0.0, 3.0};
  const double u[5] = {1.9, 1.675, -1.6375, 0.0625, 5.0625};
  for (int k = 0; k < 5; ++k) {
    EXPECT_NEAR(pid.rate(e[k], r[k], w[k]), D[k], 1e-12) << "k = " << k;
    EXPECT_NEAR(pid.update(e[k], g, r[k], w[k]), u[k], 1e-12) << "k = " << k;
  }
}

TEST(PidAttitude, DerivativeSourceReachesEveryAxis) {
  AttitudePidGains g;
  for (auto& a : g) a = {0.0, 0.0, 1.0};  // D only
  PidAttitude c(g, 0.1, {DerivativeSource::kGyro, 5.0});
  AttitudeInput in;
  in.ref = {0.1, 0.2, 0.3};
  in.euler_rate_meas = {1.0, -2.0, 0.5};
  const AttitudeOutput out = c.update(in);
  for (int a = 0; a < 3; ++a) EXPECT_EQ(out.u_fb[a], -in.euler_rate_meas[a]);
}

TEST(PidAttitude, UsesRefMinusMeasPerAxisWithItsOwnGains) {
  AttitudePidGains g;
  g[0] = {1.0, 0.0, 0.0};
  g[1] = {10.0, 0.0, 0.1};
  g[2] = {100.0, 2.0, 0.0};
  PidAttitude c(g, 0.1);
  AttitudeInput in;
  in.ref = {0.3, -0.2, 0.1};
  in.meas = {0.1, 0.1, 0.4};  // e = (0.2, -0.3, -0.3)
  AttitudeOutput out = c.update(in);
  EXPECT_NEAR(out.u_fb[0], 0.2, 1e-14);
  EXPECT_NEAR(out.u_fb[1], -3.0, 1e-14);
  EXPECT_NEAR(out.u_fb[2], -30.0 + 2.0 * 0.1 * -0.3, 1e-12);
  for (double v : out.u_nn) EXPECT_EQ(v, 0.0);
  // Step 2: e = (0.0, -0.1, 0.2).
  in.ref = {0.1, 0.0, 0.2};
  in.meas = {0.1, 0.1, 0.0};
  out = c.update(in);
  EXPECT_NEAR(out.u_fb[0], 0.0, 1e-14);
  EXPECT_NEAR(out.u_fb[1], 10.0 * -0.1 + 0.1 * (-0.1 - -0.3) / 0.1, 1e-12);  // -1 + 0.2 = -0.8
  EXPECT_NEAR(out.u_fb[1], -0.8, 1e-12);
  EXPECT_NEAR(out.u_fb[2], 100.0 * 0.2 + 2.0 * 0.1 * (-0.3 + 0.2), 1e-12);  // 20 - 0.02 = 19.98
  EXPECT_NEAR(out.u_fb[2], 19.98, 1e-12);
  EXPECT_TRUE(c.extra_column_names().empty());
}

TEST(PidGainsValidation, RejectsNegativeAndNonFiniteNamingTheAxisAndGain) {
  AttitudePidGains ok{};
  std::string err;
  EXPECT_TRUE(validate(ok, &err));  // zeros are allowed (a P or PD controller)
  const char* axes[3] = {"phi", "theta", "psi"};
  const char* names[3] = {"kp", "ki", "kd"};
  for (int a = 0; a < 3; ++a)
    for (int i = 0; i < 3; ++i)
      for (double bad :
           {-0.1, std::numeric_limits<double>::quiet_NaN(), std::numeric_limits<double>::infinity()}) {
        AttitudePidGains g{};
        double* f[3] = {&g[a].kp, &g[a].ki, &g[a].kd};
        *f[i] = bad;
        err.clear();
        EXPECT_FALSE(validate(g, &err));
        EXPECT_NE(err.find(std::string(axes[a]) + "." + names[i]), std::string::npos) << err;
      }
}

}  // namespace
}  // namespace quadtune

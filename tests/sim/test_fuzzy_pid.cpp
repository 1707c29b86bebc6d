// Tests of the fuzzy gain-scheduled PID (Zhao, Tomizuka, Isaka 1993; paper ref. [5]) against the
// rule tables of that paper (Kd' from its Fig. 5, as sim/fuzzy_pid.h cites) and hand-computed values.
#include "sim/fuzzy_pid.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

namespace quadtune {
namespace {

// The published tables, transcribed literally from domain-notes.md (rows e = NB..PB, columns
// de = NB..PB; the notes give one row for NB/PB, NM/PM, NS/PS each, written out twice here).
constexpr const char* kExpectedKpPrime[7] = {
    "BBBBBBB",  // NB
    "SBBBBBS",  // NM
    "SSBBBSS",  // NS
    "SSSBSSS",  // ZO
    "SSBBBSS",  // PS
    "SBBBBBS",  // PM
    "BBBBBBB",  // PB
};
// Kd': Zhao, Tomizuka & Isaka 1993, Fig. 5 (not the complement of Kp': 9 cells differ).
constexpr const char* kExpectedKdPrime[7] = {
    "SSSSSSS",  // NB
    "BBSSSBB",  // NM
    "BBBSBBB",  // NS
    "BBBBBBB",  // ZO
    "BBBSBBB",  // PS
    "BBSSSBB",  // PM
    "SSSSSSS",  // PB
};
constexpr int kExpectedAlpha[7][7] = {
    {2, 2, 2, 2, 2, 2, 2},  // NB
    {3, 3, 2, 2, 2, 3, 3},  // NM
    {4, 3, 3, 2, 3, 3, 4},  // NS
    {5, 4, 3, 3, 3, 4, 5},  // ZO
    {4, 3, 3, 2, 3, 3, 4},  // PS
    {3, 3, 2, 2, 2, 3, 3},  // PM
    {2, 2, 2, 2, 2, 2, 2},  // PB
};

char letter(FuzzyOut o) { return o == FuzzyOut::S ? 'S' : 'B'; }

// Universes whose thirds are exact binary fractions, so set centres are hit exactly.
FuzzyAxisOptions TestAxis() {
  FuzzyAxisOptions o;
  o.kp_min = 0.15;
  o.kp_max = 0.30;
  o.kd_min = 0.02;
  o.kd_max = 0.04;
  o.e_max = 0.75;    // centres at 0, +-0.25, +-0.5, +-0.75
  o.de_max = 0.375;  // centres at 0, +-0.125, +-0.25, +-0.375
  return o;
}

double centre(int set, double x_max) { return (set - 3) * x_max / 3.0; }

// Relative comparison for positive quantities.
void ExpectRel(double actual, double expected, double rel, const std::string& what) {
  EXPECT_LE(std::abs(actual - expected), rel * std::abs(expected))
      << what << ": actual " << actual << ", expected " << expected;
}

TEST(FuzzyPidRules, KpPrimeTableMatchesPublished) {
  for (int i = 0; i < 7; ++i)
    for (int j = 0; j < 7; ++j)
      EXPECT_EQ(letter(kp_prime_rule(i, j)), kExpectedKpPrime[i][j])
          << "Kp' cell e=" << kFuzzySetNames[i] << " de=" << kFuzzySetNames[j];
}

TEST(FuzzyPidRules, KdPrimeTableMatchesZhaoFig5) {
  for (int i = 0; i < 7; ++i)
    for (int j = 0; j < 7; ++j)
      EXPECT_EQ(letter(kd_prime_rule(i, j)), kExpectedKdPrime[i][j])
          << "Kd' cell e=" << kFuzzySetNames[i] << " de=" << kFuzzySetNames[j];
  // Kd' equals Kp' in exactly the 9 cells where the earlier table (the complement of Kp') was wrong.
  int same_as_kp = 0;
  for (int i = 0; i < 7; ++i)
    for (int j = 0; j < 7; ++j) same_as_kp += kd_prime_rule(i, j) == kp_prime_rule(i, j);
  EXPECT_EQ(same_as_kp, 9);
  for (auto [i, j] : {std::pair{1, 1}, {1, 5}, {5, 1}, {5, 5}, {2, 2}, {2, 4}, {4, 2}, {4, 4}, {3, 3}})
    EXPECT_EQ(kd_prime_rule(i, j), FuzzyOut::B) << kFuzzySetNames[i] << "/" << kFuzzySetNames[j];
}

TEST(FuzzyPidRules, AlphaTableMatchesPublished) {
  for (int i = 0; i < 7; ++i)
    for (int j = 0; j < 7; ++j)
      EXPECT_EQ(alpha_rule(i, j), kExpectedAlpha[i][j])
          << "alpha cell e=" << kFuzzySetNames[i] << " de=" << kFuzzySetNames[j];
}

TEST(FuzzyPidRules, BadIndicesThrow) {
  EXPECT_THROW(kp_prime_rule(-1, 0), std::out_of_range);
  EXPECT_THROW(kd_prime_rule(0, 7), std::out_of_range);
  EXPECT_THROW(alpha_rule(7, 3), std::out_of_range);
  EXPECT_THROW(membership(7, 0.0, 1.0), std::out_of_range);
  EXPECT_THROW(membership(3, 0.0, 0.0), std::invalid_argument);
}

TEST(FuzzyPidMembership, TrianglesPeakAtCentresAndReachZeroAtNeighbours) {
  const double x_max = 0.75, w = 0.25;
  for (int s = 0; s < 7; ++s) {
    const double c = centre(s, x_max);
    EXPECT_DOUBLE_EQ(membership(s, c, x_max), 1.0) << kFuzzySetNames[s];
    for (int t = 0; t < 7; ++t)
      if (t != s) {
        EXPECT_EQ(membership(t, c, x_max), 0.0) << kFuzzySetNames[t] << " at centre of " << kFuzzySetNames[s];
      }
    if (s > 0) {
      EXPECT_DOUBLE_EQ(membership(s, c - 0.5 * w, x_max), 0.5) << kFuzzySetNames[s];
    }
    if (s < 6) {
      EXPECT_DOUBLE_EQ(membership(s, c + 0.25 * w, x_max), 0.75) << kFuzzySetNames[s];
    }
  }
  // Zero beyond the neighbours' centres.
  EXPECT_EQ(membership(3, 0.3, x_max), 0.0);
  EXPECT_EQ(membership(3, -0.3, x_max), 0.0);
  EXPECT_EQ(membership(0, -0.45, x_max), 0.0);
}

TEST(FuzzyPidMembership, SumToOneInsideAndSaturateOutside) {
  for (double x_max : {0.3, 0.05, 0.75, 1.0}) {
    for (int k = -3000; k <= 3000; ++k) {
      const double x = k * (3.0 * x_max) / 1000.0;  // 3 universes wide
      double sum = 0.0;
      for (int s = 0; s < 7; ++s) {
        const double m = membership(s, x, x_max);
        EXPECT_GE(m, 0.0);
        EXPECT_LE(m, 1.0);
        sum += m;
      }
      EXPECT_NEAR(sum, 1.0, 1e-14) << "x=" << x << " x_max=" << x_max;
      if (x <= -x_max) {
        EXPECT_EQ(membership(0, x, x_max), 1.0) << "NB saturates at x=" << x;
      }
      if (x >= x_max) {
        EXPECT_EQ(membership(6, x, x_max), 1.0) << "PB saturates at x=" << x;
      }
    }
    const double inf = std::numeric_limits<double>::infinity();
    EXPECT_EQ(membership(0, -inf, x_max), 1.0);
    EXPECT_EQ(membership(6, inf, x_max), 1.0);
    EXPECT_EQ(membership(3, inf, x_max), 0.0);
    EXPECT_TRUE(std::isnan(membership(3, std::nan(""), x_max)));
  }
}

TEST(FuzzyPidOutputSets, ValueInvertsMembership) {
  // Hand values: exp(-4 * 0.5) = exp(-2).
  EXPECT_DOUBLE_EQ(output_value(FuzzyOut::S, 0.5), 0.1353352832366127);
  EXPECT_DOUBLE_EQ(output_value(FuzzyOut::B, 0.5), 1.0 - 0.1353352832366127);
  // Zhao's scheme at the ends: strength 0 gives S -> 1, B -> 0.
  EXPECT_EQ(output_value(FuzzyOut::S, 0.0), 1.0);
  EXPECT_EQ(output_value(FuzzyOut::B, 0.0), 0.0);
  for (double mu = 0.01; mu <= 1.0; mu += 0.01) {
    EXPECT_NEAR(output_membership(FuzzyOut::S, output_value(FuzzyOut::S, mu)), mu, 1e-13);
    EXPECT_NEAR(output_membership(FuzzyOut::B, output_value(FuzzyOut::B, mu)), mu, 1e-13);
  }
  EXPECT_DOUBLE_EQ(output_membership(FuzzyOut::S, std::exp(-1.0)), 0.25);
  EXPECT_DOUBLE_EQ(output_membership(FuzzyOut::B, 1.0 - std::exp(-1.0)), 0.25);
}

TEST(FuzzyPidSchedule, ZoZoHandComputed) {
  // e = 0, de = 0: only rule ZO/ZO fires, strength 1. Kp' = B: 1 - exp(-4); Kd' = B: 1 - exp(-4); alpha 3.
  const ScheduledGains g = schedule_gains(TestAxis(), 0.0, 0.0);
  EXPECT_NEAR(g.kp_prime, 0.98168436111126578, 1e-15);
  EXPECT_NEAR(g.kd_prime, 0.98168436111126578, 1e-15);
  EXPECT_DOUBLE_EQ(g.alpha, 3.0);
  EXPECT_NEAR(g.kp, 0.29725265416668989, 1e-15);   // 0.15 + 0.15 Kp'
  EXPECT_NEAR(g.kd, 0.039633687222225315, 1e-15);  // 0.02 + 0.02 Kd'
  EXPECT_NEAR(g.ki, 0.7431316354167248, 1e-13);    // Kp^2 / (3 Kd)
}

TEST(FuzzyPidSchedule, EveryCentrePairFiresOnlyItsRule) {
  const FuzzyAxisOptions o = TestAxis();
  for (int i = 0; i < 7; ++i) {
    for (int j = 0; j < 7; ++j) {
      const ScheduledGains g = schedule_gains(o, centre(i, o.e_max), centre(j, o.de_max));
      const double kpp = kExpectedKpPrime[i][j] == 'B' ? 1.0 - std::exp(-4.0) : std::exp(-4.0);
      const double kdp = kExpectedKdPrime[i][j] == 'B' ? 1.0 - std::exp(-4.0) : std::exp(-4.0);
      const std::string cell = std::string(kFuzzySetNames[i]) + "/" + kFuzzySetNames[j];
      EXPECT_NEAR(g.kp_prime, kpp, 1e-15) << cell;
      EXPECT_NEAR(g.kd_prime, kdp, 1e-15) << cell;
      EXPECT_DOUBLE_EQ(g.alpha, kExpectedAlpha[i][j]) << cell;
      EXPECT_NEAR(g.kp, 0.15 + 0.15 * kpp, 1e-15) << cell;
      EXPECT_NEAR(g.kd, 0.02 + 0.02 * kdp, 1e-15) << cell;
    }
  }
}

TEST(FuzzyPidSchedule, TwoRuleCaseHandComputed) {
  // e = -11/12 e_max: mu_NB = 0.75, mu_NM = 0.25; de = -de_max (and far below): only NB.
  // NB/NB: strength 0.75, Kp' B -> 1 - exp(-3), Kd' S -> exp(-3), alpha 2.
  // NM/NB: strength 0.25, Kp' S -> exp(-1),     Kd' B -> 1 - exp(-1), alpha 3.
  // Kp' = 0.75 (1 - e^-3) + 0.25 e^-1, Kd' = 0.75 e^-3 + 0.25 (1 - e^-1), alpha = 2.25.
  const FuzzyAxisOptions o = TestAxis();
  for (double de : {-0.375, -10.0}) {
    const ScheduledGains g = schedule_gains(o, -0.6875, de);
    EXPECT_NEAR(g.kp_prime, 0.80462955901696265, 1e-15) << "de=" << de;
    EXPECT_NEAR(g.kd_prime, 0.19537044098303738, 1e-15) << "de=" << de;
    EXPECT_NEAR(g.alpha, 2.25, 1e-15) << "de=" << de;
    EXPECT_NEAR(g.kp, 0.27069443385254438, 1e-15) << "de=" << de;
    EXPECT_NEAR(g.kd, 0.023907408819660747, 1e-15) << "de=" << de;
    EXPECT_NEAR(g.ki, 1.3622086232112083, 1e-13) << "de=" << de;
  }
}

TEST(FuzzyPidSchedule, FourRuleCaseHandComputed) {
  // e = 0.0625: mu_ZO = 0.75, mu_PS = 0.25; de = -0.09375: mu_NS = 0.75, mu_ZO = 0.25. Product strengths:
  // ZO/NS 0.5625 (Kp' S, Kd' B, alpha 3), ZO/ZO 0.1875 (B, B, 3), PS/NS 0.1875 (B, B, 3),
  // PS/ZO 0.0625 (B, S, 2).
  // Kp' = 0.5625 e^-2.25 + 2 * 0.1875 (1 - e^-0.75) + 0.0625 (1 - e^-0.25),
  // Kd' = 0.5625 (1 - e^-2.25) + 2 * 0.1875 (1 - e^-0.75) + 0.0625 e^-0.25,
  // alpha = 0.9375 * 3 + 0.0625 * 2 = 2.9375.
  const ScheduledGains g = schedule_gains(TestAxis(), 0.0625, -0.09375);
  EXPECT_NEAR(g.kp_prime, 0.27097455759620542, 1e-15);
  EXPECT_NEAR(g.kd_prime, 0.7497505278480338, 1e-15);
  EXPECT_NEAR(g.alpha, 2.9375, 1e-15);
  EXPECT_NEAR(g.kp, 0.19064618363943081, 1e-15);
  EXPECT_NEAR(g.kd, 0.03499501055696068, 1e-15);
  EXPECT_NEAR(g.ki, 0.35356741051056073, 1e-13);
}

// The scheme written out directly from the notes over all 49 rules, with the literal tables and
// membership from its definition: checks the implementation's shortcuts on arbitrary inputs.
ScheduledGains Reference(const FuzzyAxisOptions& o, double e, double de) {
  const auto mu_set = [](int s, double x, double x_max) {
    const double c = (s - 3) * x_max / 3.0, w = x_max / 3.0;
    if (s == 0 && x <= c) return 1.0;
    if (s == 6 && x >= c) return 1.0;
    return std::max(0.0, 1.0 - std::abs(x - c) / w);
  };
  double num_kp = 0, num_kd = 0, num_alpha = 0, den = 0;
  for (int i = 0; i < 7; ++i) {
    for (int j = 0; j < 7; ++j) {
      const double mu = mu_set(i, e, o.e_max) * mu_set(j, de, o.de_max);
      const double big = 1.0 - std::exp(-4.0 * mu), small = std::exp(-4.0 * mu);
      num_kp += mu * (kExpectedKpPrime[i][j] == 'B' ? big : small);
      num_kd += mu * (kExpectedKdPrime[i][j] == 'B' ? big : small);
      num_alpha += mu * kExpectedAlpha[i][j];
      den += mu;
    }
  }
  ScheduledGains g;
  g.kp_prime = num_kp / den;
  g.kd_prime = num_kd / den;
  g.alpha = num_alpha / den;
  g.kp = (o.kp_max - o.kp_min) * g.kp_prime + o.kp_min;
  g.kd = (o.kd_max - o.kd_min) * g.kd_prime + o.kd_min;
  g.ki = g.kp * g.kp / (g.alpha * g.kd);
  return g;
}

TEST(FuzzyPidSchedule, MatchesDirectFormulaOnGrid) {
  FuzzyAxisOptions o;  // defaults: thirds not exact, centres hit only to rounding
  for (int a = -40; a <= 40; ++a) {
    for (int b = -40; b <= 40; ++b) {
      const double e = a * 0.0371, de = b * 0.00293;  // beyond both universes
      const ScheduledGains g = schedule_gains(o, e, de), r = Reference(o, e, de);
      EXPECT_NEAR(g.kp_prime, r.kp_prime, 1e-12) << e << "," << de;
      EXPECT_NEAR(g.kd_prime, r.kd_prime, 1e-12) << e << "," << de;
      EXPECT_NEAR(g.alpha, r.alpha, 1e-12) << e << "," << de;
      ExpectRel(g.ki, r.ki, 1e-12, "ki");
    }
  }
}

TEST(FuzzyPidSchedule, GainsStayInRangesAndKiFormulaHolds) {
  FuzzyAxisOptions o;
  o.kp_min = 0.12;
  o.kp_max = 0.41;
  o.kd_min = 0.017;
  o.kd_max = 0.052;
  o.e_max = 0.3;
  o.de_max = 0.05;
  const double inf = std::numeric_limits<double>::infinity();
  std::vector<double> es, des;
  for (int k = -500; k <= 500; ++k) es.push_back(k * (5.0 * o.e_max) / 500.0);  // to 5x the universe
  for (int k = -500; k <= 500; ++k) des.push_back(k * (5.0 * o.de_max) / 500.0);
  for (double x : {-inf, inf, -1e6, 1e6}) {
    es.push_back(x);
    des.push_back(x);
  }
  for (double e : es) {
    for (double de : des) {
      const ScheduledGains g = schedule_gains(o, e, de);
      ASSERT_GE(g.kp, o.kp_min) << e << "," << de;
      ASSERT_LE(g.kp, o.kp_max) << e << "," << de;
      ASSERT_GE(g.kd, o.kd_min) << e << "," << de;
      ASSERT_LE(g.kd, o.kd_max) << e << "," << de;
      ASSERT_GE(g.alpha, 2.0) << e << "," << de;
      ASSERT_LE(g.alpha, 5.0) << e << "," << de;
      ASSERT_LE(std::abs(g.ki - g.kp * g.kp / (g.alpha * g.kd)), 1e-12 * g.ki) << e << "," << de;
      ASSERT_GE(g.kp_prime, 0.0) << e << "," << de;
      ASSERT_LE(g.kp_prime, 1.0) << e << "," << de;
      ASSERT_GE(g.kd_prime, 0.0) << e << "," << de;
      ASSERT_LE(g.kd_prime, 1.0) << e << "," << de;
    }
  }
}

TEST(FuzzyPidSchedule, SymmetricInErrorSign) {
  // Rows for N and P sets of the same size are equal, so the gains are even in e.
  const FuzzyAxisOptions o = TestAxis();
  for (double e : {0.01, 0.1, 0.33, 0.61, 0.9})
    for (double de : {-0.5, -0.2, -0.03, 0.0, 0.07, 0.3}) {
      const ScheduledGains p = schedule_gains(o, e, de), n = schedule_gains(o, -e, de);
      EXPECT_NEAR(p.kp, n.kp, 1e-15);
      EXPECT_NEAR(p.kd, n.kd, 1e-15);
      EXPECT_NEAR(p.alpha, n.alpha, 1e-14);
    }
}

TEST(FuzzyPidSchedule, NanInputGivesNanGains) {
  const ScheduledGains g = schedule_gains(TestAxis(), std::nan(""), 0.0);
  EXPECT_TRUE(std::isnan(g.kp) && std::isnan(g.ki) && std::isnan(g.kd) && std::isnan(g.alpha));
  EXPECT_TRUE(std::isnan(schedule_gains(TestAxis(), 0.0, std::nan("")).kd));
}

FuzzyPidOptions ThreeAxes() {
  FuzzyPidOptions opt;
  opt.axes[0] = FuzzyAxisOptions{};  // defaults
  opt.axes[1] = TestAxis();
  opt.axes[2] = TestAxis();
  opt.axes[2].kp_min = 0.5;
  opt.axes[2].kp_max = 0.9;
  opt.axes[2].kd_min = 0.1;
  opt.axes[2].kd_max = 0.3;
  opt.axes[2].e_max = 1.0;
  opt.axes[2].de_max = 0.02;
  return opt;
}

TEST(FuzzyPidAttitude, MatchesEq38WithScheduledGains) {
  const double h = 0.01;
  const FuzzyPidOptions opt = ThreeAxes();
  FuzzyPidAttitude ctrl(opt, h);
  // ref/meas per step; theta's first two steps sit on set centres (hand values below).
  const double ref[4][3] = {{0.1, 0.75, -0.2}, {0.05, 0.6, 0.3}, {-0.02, 0.3, 0.31}, {0.4, -0.1, 0.0}};
  const double meas[4][3] = {{0.0, 0.0, 0.1}, {0.07, 0.1, -0.4}, {0.01, 0.05, 0.3}, {-0.3, 0.2, 0.02}};
  double sum[3] = {0, 0, 0}, prev[3] = {0, 0, 0};
  std::vector<double> extra(9);
  for (int k = 0; k < 4; ++k) {
    AttitudeInput in;
    in.t = k * h;
    for (int a = 0; a < 3; ++a) {
      in.ref[a] = ref[k][a];
      in.meas[a] = meas[k][a];
    }
    const AttitudeOutput out = ctrl.update(in);
    ctrl.extra_values(extra);
    for (int a = 0; a < 3; ++a) {
      const double e = ref[k][a] - meas[k][a];
      const double de = k == 0 ? 0.0 : e - prev[a];
      const ScheduledGains g = schedule_gains(opt.axes[a], e, de);
      sum[a] += e;
      const double u = g.kp * e + g.ki * h * sum[a] + g.kd * de / h;  // eq. (38)
      EXPECT_NEAR(out.u_fb[a], u, 1e-12 * (1.0 + std::abs(u))) << "k=" << k << " axis=" << a;
      EXPECT_EQ(out.u_nn[a], 0.0);
      EXPECT_EQ(extra[3 * a + 0], g.kp);
      EXPECT_EQ(extra[3 * a + 1], g.ki);
      EXPECT_EQ(extra[3 * a + 2], g.kd);
      prev[a] = e;
    }
    if (k == 0) {
      // theta: e = 0.75 (PB), de = 0 (ZO): rule PB/ZO, Kp' = 1 - e^-4, Kd' = e^-4, alpha = 2.
      const double kp = 0.29725265416668989, ki = 2.1692473589418246;
      EXPECT_NEAR(out.u_fb[1], kp * 0.75 + ki * h * 0.75, 1e-13);
    }
    if (k == 1) {
      // theta: e = 0.5 (PM), de = -0.25 (NM): rule PM/NM, Kp' = B, Kd' = B (Zhao Fig. 5), alpha = 3.
      const double kp = 0.29725265416668989, kd = 0.039633687222225315, ki = 0.7431316354167248;
      EXPECT_NEAR(out.u_fb[1], kp * 0.5 + ki * h * 1.25 + kd * (-0.25) / h, 1e-12);
    }
  }
}

TEST(FuzzyPidAttitude, ExtraColumns) {
  FuzzyPidAttitude ctrl(FuzzyPidOptions{}, 0.01);
  const std::vector<std::string> expected = {"kp_phi",   "ki_phi", "kd_phi", "kp_theta", "ki_theta",
                                             "kd_theta", "kp_psi", "ki_psi", "kd_psi"};
  EXPECT_EQ(ctrl.extra_column_names(), expected);
  std::vector<double> v(9);
  ctrl.extra_values(v);
  for (double x : v) EXPECT_TRUE(std::isnan(x)) << "nothing scheduled before the first update";
  std::vector<double> wrong(8);
  EXPECT_THROW(ctrl.extra_values(wrong), std::invalid_argument);
}

TEST(FuzzyPidAttitude, EachInstanceHasItsOwnState) {
  const FuzzyPidOptions opt = ThreeAxes();
  AttitudeInput in;
  in.ref = {0.2, -0.1, 0.3};
  FuzzyPidAttitude a(opt, 0.01), b(opt, 0.01);
  const AttitudeOutput first = a.update(in);
  a.update(in);
  a.update(in);
  const AttitudeOutput fresh = b.update(in);
  for (int i = 0; i < 3; ++i) EXPECT_EQ(fresh.u_fb[i], first.u_fb[i]);
}

TEST(FuzzyPidOptions, DefaultsAreValid) {
  std::string error;
  EXPECT_TRUE(FuzzyPidOptions{}.IsValid(&error)) << error;
  EXPECT_TRUE(ThreeAxes().IsValid(nullptr));
}

TEST(FuzzyPidOptions, RejectsBadFieldsByName) {
  struct Case {
    int axis;
    double FuzzyAxisOptions::*field;
    double value;
    std::string expected;  // substring of the message
  };
  const double nan = std::nan(""), inf = std::numeric_limits<double>::infinity();
  const std::vector<Case> cases = {
      {1, &FuzzyAxisOptions::kp_max, 0.1, "fuzzy_pid.theta.kp_max must be > kp_min (0.15), got 0.1"},
      {0, &FuzzyAxisOptions::kp_min, 0.0, "fuzzy_pid.phi.kp_min must be > 0"},
      {2, &FuzzyAxisOptions::kp_min, -0.1, "fuzzy_pid.psi.kp_min must be > 0"},
      {0, &FuzzyAxisOptions::kd_min, 0.0, "fuzzy_pid.phi.kd_min must be > 0"},
      {2, &FuzzyAxisOptions::kd_max, 0.02, "fuzzy_pid.psi.kd_max must be > kd_min (0.02), got 0.02"},
      {1, &FuzzyAxisOptions::e_max, 0.0, "fuzzy_pid.theta.e_max must be > 0"},
      {2, &FuzzyAxisOptions::de_max, -1.0, "fuzzy_pid.psi.de_max must be > 0"},
      {0, &FuzzyAxisOptions::kp_max, nan, "fuzzy_pid.phi.kp_max must be finite, got nan"},
      {1, &FuzzyAxisOptions::kd_max, inf, "fuzzy_pid.theta.kd_max must be finite, got inf"},
      {2, &FuzzyAxisOptions::e_max, inf, "fuzzy_pid.psi.e_max must be finite"},
      {0, &FuzzyAxisOptions::de_max, nan, "fuzzy_pid.phi.de_max must be finite"},
  };
  for (const Case& c : cases) {
    FuzzyPidOptions opt;
    for (auto& ax : opt.axes) ax = TestAxis();
    opt.axes[c.axis].*c.field = c.value;
    std::string error;
    EXPECT_FALSE(opt.IsValid(&error)) << c.expected;
    EXPECT_NE(error.find(c.expected), std::string::npos) << "got: " << error;
    EXPECT_FALSE(opt.IsValid(nullptr));
    EXPECT_THROW(FuzzyPidAttitude(opt, 0.01), std::invalid_argument) << c.expected;
  }
}

TEST(FuzzyPidOptions, ConstructorRejectsBadPeriod) {
  EXPECT_THROW(FuzzyPidAttitude(FuzzyPidOptions{}, 0.0), std::invalid_argument);
  EXPECT_THROW(FuzzyPidAttitude(FuzzyPidOptions{}, -0.01), std::invalid_argument);
  EXPECT_THROW(FuzzyPidAttitude(FuzzyPidOptions{}, std::nan("")), std::invalid_argument);
  EXPECT_NO_THROW(FuzzyPidAttitude(FuzzyPidOptions{}, 0.01));
}

}  // namespace
}  // namespace quadtune

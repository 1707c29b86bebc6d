// Statistics of verification/statistics.h against hand-computed values, published tables and
// coverage simulations. The source of every expected number is stated next to it.
#include "verification/statistics.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <functional>
#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

#include <gtest/gtest.h>

#include "sim/rng.h"

#include "tests/support.h"

namespace quadtune::stats {
namespace {

// Calls f, expects std::invalid_argument whose message contains every one of `parts`.
void expect_invalid(const std::function<void()>& f, std::initializer_list<std::string> parts) {
  try {
    f();
    ADD_FAILURE() << "no exception thrown";
  } catch (const std::invalid_argument& e) {
    const std::string what = e.what();
    for (const auto& p : parts)
      EXPECT_NE(what.find(p), std::string::npos) << "message \"" << what << "\" lacks \"" << p << "\"";
  }
}

using test_support::same_bits;

std::vector<double> lognormal_sample(Rng& g, int n, double sigma) {
  std::vector<double> x(n);
  for (auto& v : x) v = std::exp(sigma * g.normal());
  return x;
}

// ---------------------------------------------------------------------------------------------
// mean, sample_std, quantile_sorted

TEST(Statistics, MeanAndStdByHand) {
  const std::vector<double> x = {1, 2, 3, 4, 5};
  EXPECT_EQ(mean(x), 3.0);
  // sum (x - 3)^2 = 10, s^2 = 10 / 4 = 2.5
  EXPECT_NEAR(sample_std(x), std::sqrt(2.5), 1e-15);
  EXPECT_NEAR(sample_std(x), 1.5811388300841898, 1e-15);
  EXPECT_TRUE(std::isnan(mean(std::vector<double>{})));
  EXPECT_TRUE(std::isnan(sample_std(std::vector<double>{7.0})));
  EXPECT_EQ(sample_std(std::vector<double>{2.5, 2.5, 2.5}), 0.0);
}

TEST(Statistics, QuantileSortedType7ByHand) {
  const std::vector<double> s = {1, 2, 4, 8};
  // h = 3 p: p = 0.25 -> h = 0.75: 1 + 0.75 (2 - 1); p = 0.5 -> h = 1.5: 2 + 0.5 (4 - 2);
  // p = 0.9 -> h = 2.7: 4 + 0.7 (8 - 4). R: quantile(c(1,2,4,8), c(.25,.5,.9)) = 1.75 3.00 6.80.
  EXPECT_DOUBLE_EQ(quantile_sorted(s, 0.25), 1.75);
  EXPECT_DOUBLE_EQ(quantile_sorted(s, 0.5), 3.0);
  EXPECT_DOUBLE_EQ(quantile_sorted(s, 0.9), 6.8);
  EXPECT_EQ(quantile_sorted(s, 0.0), 1.0);
  EXPECT_EQ(quantile_sorted(s, 1.0), 8.0);
  EXPECT_EQ(quantile_sorted(std::vector<double>{5.0}, 0.3), 5.0);
  EXPECT_TRUE(std::isnan(quantile_sorted(std::vector<double>{}, 0.3)));
  expect_invalid([&] { quantile_sorted(s, 1.5); }, {"p", "1.5"});
  expect_invalid([&] { quantile_sorted(s, std::nan("")); }, {"p", "nan"});
  expect_invalid([] { quantile_sorted(std::vector<double>{2, 1}, 0.5); }, {"sorted", "ascending"});
}

// ---------------------------------------------------------------------------------------------
// t interval

TEST(Statistics, TIntervalByHand) {
  // {1..5}: mean 3, s = 1.5811388, t_{0.975, 4} = 2.776445 (any t table, e.g. NIST/SEMATECH
  // e-Handbook 1.3.6.7.2): half-width 2.776445 * 1.5811388 / sqrt(5) = 1.9632431.
  const std::vector<double> x = {1, 2, 3, 4, 5};
  const Interval r = t_interval(x, 0.95);
  EXPECT_NEAR(r.low, 3.0 - 2.776445 * std::sqrt(2.5) / std::sqrt(5.0), 1e-6);
  EXPECT_NEAR(r.high, 3.0 + 2.776445 * std::sqrt(2.5) / std::sqrt(5.0), 1e-6);
  EXPECT_NEAR(r.low, 1.0367568, 1e-6);
  EXPECT_NEAR(r.high, 4.9632432, 1e-6);
  // 99 %: t_{0.995, 4} = 4.604095 (same table).
  const Interval r99 = t_interval(x, 0.99);
  EXPECT_NEAR(r99.high - 3.0, 4.604095 * std::sqrt(0.5), 1e-6);
}

TEST(Statistics, TIntervalSmallAndDegenerateSamples) {
  const Interval one = t_interval(std::vector<double>{4.0}, 0.95);
  EXPECT_TRUE(std::isnan(one.low) && std::isnan(one.high));
  const Interval none = t_interval(std::vector<double>{}, 0.95);
  EXPECT_TRUE(std::isnan(none.low) && std::isnan(none.high));
  const Interval flat = t_interval(std::vector<double>{2.5, 2.5, 2.5, 2.5}, 0.95);
  EXPECT_EQ(flat.low, 2.5);
  EXPECT_EQ(flat.high, 2.5);
}

TEST(Statistics, TIntervalRejectsInvalidInput) {
  const std::vector<double> x = {1, 2, 3};
  expect_invalid([&] { t_interval(x, 0.0); }, {"t_interval", "confidence", "0"});
  expect_invalid([&] { t_interval(x, 1.0); }, {"confidence", "1"});
  expect_invalid([&] { t_interval(x, 1.5); }, {"confidence", "1.5"});
  expect_invalid([&] { t_interval(x, std::nan("")); }, {"confidence", "nan"});
  expect_invalid([] { t_interval(std::vector<double>{1, std::nan(""), 3}, 0.95); }, {"x[1]", "finite"});
  expect_invalid([] { t_interval(std::vector<double>{1, 2, INFINITY}, 0.95); }, {"x[2]", "inf"});
}

// ---------------------------------------------------------------------------------------------
// BCa bootstrap

TEST(Statistics, BootstrapOptionsValidation) {
  std::string error;
  EXPECT_TRUE(BootstrapOptions{}.IsValid(&error)) << error;
  BootstrapOptions o;
  o.resamples = 99;
  EXPECT_FALSE(o.IsValid(&error));
  EXPECT_NE(error.find("resamples"), std::string::npos);
  EXPECT_NE(error.find("99"), std::string::npos);
  EXPECT_FALSE(o.IsValid(nullptr));
}

TEST(Statistics, BcaDegenerateAndSmallSamples) {
  const BootstrapOptions opt;
  const Interval flat = bca_interval(std::vector<double>{1.25, 1.25, 1.25}, 0.95, opt);
  EXPECT_EQ(flat.low, 1.25);
  EXPECT_EQ(flat.high, 1.25);
  const Interval one = bca_interval(std::vector<double>{1.0}, 0.95, opt);
  EXPECT_TRUE(std::isnan(one.low) && std::isnan(one.high));
  const Interval none = bca_interval(std::vector<double>{}, 0.95, opt);
  EXPECT_TRUE(std::isnan(none.low) && std::isnan(none.high));
}

TEST(Statistics, BcaTwoPointSampleByHand) {
  // n = 2, x = {1, 3}: a resample mean is 1, 2 or 3 with probabilities 1/4, 1/2, 1/4, and a = 0
  // (symmetric deviations). Counting ties with theta_hat = 2 as half gives a proportion ~ 1/2,
  // z0 ~ 0, alpha ~ (0.025, 0.975), so the interval is [1, 3] for any seed. (Counting only
  // theta* < theta_hat would give z0 = Phi^-1(1/4) = -0.67 and the upper end alpha_2 =
  // Phi(-1.35 + 1.96) = 0.73, i.e. the mean 2: that convention would fail here.)
  for (std::uint64_t seed = 1; seed <= 5; ++seed) {
    BootstrapOptions opt;
    opt.seed = seed;
    const Interval r = bca_interval(std::vector<double>{1.0, 3.0}, 0.95, opt);
    EXPECT_EQ(r.low, 1.0) << "seed " << seed;
    EXPECT_EQ(r.high, 3.0) << "seed " << seed;
  }
}

TEST(Statistics, BcaAgreesWithTOnALargeNormalSample) {
  // n = 1000 normal: BCa -> the normal-theory interval; z0, a = O(n^-1/2) and the Monte Carlo
  // error of the 2.5 % quantile of B = 2000 replicates is ~3 % of the half-width.
  Rng g(2024);
  std::vector<double> x(1000);
  for (auto& v : x) v = 10.0 + 2.0 * g.normal();
  const Interval t = t_interval(x, 0.95);
  const Interval b = bca_interval(x, 0.95, BootstrapOptions{});
  const double half = 0.5 * (t.high - t.low);
  EXPECT_NEAR(b.low, t.low, 0.1 * half);
  EXPECT_NEAR(b.high, t.high, 0.1 * half);
}

TEST(Statistics, BcaIsSkewedLikeTheData) {
  // Lognormal sigma = 1 (skewness 6.2), n = 50: the mean's sampling distribution is right-skewed,
  // so BCa (through a > 0 and z0) reaches further above the mean than below (ratio ~1.7 for these
  // data; the t interval is symmetric by construction).
  Rng g(5);
  const std::vector<double> x = lognormal_sample(g, 50, 1.0);
  const double m = mean(x);
  for (std::uint64_t seed = 1; seed <= 3; ++seed) {
    BootstrapOptions opt;
    opt.seed = seed;
    const Interval r = bca_interval(x, 0.95, opt);
    EXPECT_GT((r.high - m) / (m - r.low), 1.3) << "seed " << seed;
  }
}

TEST(Statistics, BcaIsDeterministic) {
  Rng g(9);
  const std::vector<double> x = lognormal_sample(g, 300, 0.5);
  BootstrapOptions opt;
  opt.seed = 42;
  const Interval a = bca_interval(x, 0.95, opt), b = bca_interval(x, 0.95, opt);
  EXPECT_TRUE(same_bits(a.low, b.low) && same_bits(a.high, b.high));
  opt.seed = 43;
  const Interval c = bca_interval(x, 0.95, opt);
  EXPECT_FALSE(same_bits(a.low, c.low));
  EXPECT_FALSE(same_bits(a.high, c.high));
}

TEST(Statistics, BcaGoldenValue) {
  // Pins the resampling stream (Rng::for_stream(1, "bootstrap"), Lemire's index method, draw-order
  // sums): any change to them moves these endpoints by ~1e-2. Exact dyadic data, so the sums are
  // exact; the tolerance only admits ulp-level differences of Boost's normal quantile and CDF.
  // Values recorded from this implementation (x86-64, GCC 12, Boost 1.74).
  std::vector<double> y(10);
  for (int i = 0; i < 10; ++i) y[i] = 1.0 + 0.25 * i * i;  // 1, 1.25, 2, ..., 21.25; mean 8.125
  const Interval r = bca_interval(y, 0.95, BootstrapOptions{});
  EXPECT_NEAR(r.low, 4.4930622955598896, 1e-12);
  EXPECT_NEAR(r.high, 12.930026142500504, 1e-12);
}

TEST(Statistics, BcaRejectsInvalidInput) {
  const std::vector<double> x = {1, 2, 3};
  BootstrapOptions bad;
  bad.resamples = 10;
  expect_invalid([&] { bca_interval(x, 0.95, bad); }, {"bca_interval", "resamples", "10"});
  expect_invalid([&] { bca_interval(x, 1.0, BootstrapOptions{}); }, {"confidence", "1"});
  expect_invalid([&] { bca_interval(x, -0.5, BootstrapOptions{}); }, {"confidence", "-0.5"});
  expect_invalid(
      [] {
        bca_interval(std::vector<double>{1, 2, -INFINITY}, 0.95, BootstrapOptions{});
      },
      {"x[2]"});
}

// ---------------------------------------------------------------------------------------------
// Coverage: 2000 trials; t and BCa 95 % intervals must cover the true mean in 95 +- 2 % of them
// (the binomial standard error of a 95 % rate over 2000 trials is 0.49 %). BCa uses B = 999
// resamples here (instead of 2000) to keep the test fast; (B + 1) * 0.025 is then an integer.

struct Coverage {
  double t_pct = 0, bca_pct = 0;
};

Coverage coverage(int trials, int n, double truth, const std::function<double(Rng&)>& draw,
                  std::string_view stream) {
  Rng g = Rng::for_stream(2718, stream);
  std::vector<double> x(n);
  BootstrapOptions opt;
  opt.resamples = 999;
  long t_in = 0, b_in = 0;
  for (int k = 0; k < trials; ++k) {
    for (auto& v : x) v = draw(g);
    const Interval t = t_interval(x, 0.95);
    opt.seed = static_cast<std::uint64_t>(k);
    const Interval b = bca_interval(x, 0.95, opt);
    t_in += t.low <= truth && truth <= t.high;
    b_in += b.low <= truth && truth <= b.high;
  }
  return {100.0 * t_in / trials, 100.0 * b_in / trials};
}

TEST(Statistics, CoverageOnNormalSamples) {
  // N(5, 2^2). t is exact for normal data at any n; shown at n = 10 and n = 200. BCa, like every
  // bootstrap interval, is too narrow at small n (plug-in variance, normal quantiles): at n = 100
  // it covers ~94.3 % (10,000 trials, other seeds), at n = 200 ~94.8 %, so n = 200 here.
  const auto draw = [](Rng& g) { return 5.0 + 2.0 * g.normal(); };
  const Coverage small = coverage(2000, 10, 5.0, draw, "coverage-normal-10");
  EXPECT_NEAR(small.t_pct, 95.0, 2.0);
  const Coverage c = coverage(2000, 200, 5.0, draw, "coverage-normal-200");
  RecordProperty("t_pct_n10", std::to_string(small.t_pct));
  RecordProperty("t_pct_n200", std::to_string(c.t_pct));
  RecordProperty("bca_pct_n200", std::to_string(c.bca_pct));
  EXPECT_NEAR(c.t_pct, 95.0, 2.0);
  EXPECT_NEAR(c.bca_pct, 95.0, 2.0);
}

TEST(Statistics, CoverageOnLognormalSamples) {
  // exp(sigma Z), sigma = 0.5 (skewness 1.75), true mean exp(sigma^2 / 2) = 1.1331. Every method
  // undercovers a skewed mean at small n. Measured (other seeds) for BCa / t: n = 100 93.5 / 93.9 %
  // (2000 trials); n = 150 94.0 / 94.3 %, n = 200 94.2 / 94.6 %, n = 300 94.6 / 94.9 % (10,000
  // trials each). n = 300 is the size at which "95 +- 2 %" holds with a margin of > 3 standard
  // errors of a 2000-trial rate; at n = 100-200 it would hold only by luck of the seed.
  const double sigma = 0.5;
  const auto draw = [sigma](Rng& g) { return std::exp(sigma * g.normal()); };
  const Coverage c = coverage(2000, 300, std::exp(0.5 * sigma * sigma), draw, "coverage-lognormal-300");
  RecordProperty("t_pct", std::to_string(c.t_pct));
  RecordProperty("bca_pct", std::to_string(c.bca_pct));
  EXPECT_NEAR(c.t_pct, 95.0, 2.0);
  EXPECT_NEAR(c.bca_pct, 95.0, 2.0);
}

// ---------------------------------------------------------------------------------------------
// Clopper-Pearson

TEST(Statistics, ClopperPearsonPublishedValues) {
  // 0 of 10 at 95 %: [0, 1 - 0.025^(1/10)] = [0, 0.3085] (closed form; e.g. Clopper & Pearson
  // tables, or R binom.test(0, 10)$conf.int = 0.0000000 0.3084971).
  const Interval z = clopper_pearson(0, 10, 0.95);
  EXPECT_EQ(z.low, 0.0);
  EXPECT_NEAR(z.high, 0.3085, 1e-4);
  EXPECT_NEAR(z.high, 1.0 - std::pow(0.025, 0.1), 1e-12);
  // 3 of 20 at 95 %: [0.0321, 0.3789] (R binom.test(3, 20)$conf.int = 0.03207094 0.37892683;
  // rechecked by bisection on exact binomial tail sums: 0.032070937, 0.378926827).
  const Interval t = clopper_pearson(3, 20, 0.95);
  EXPECT_NEAR(t.low, 0.0321, 1e-4);
  EXPECT_NEAR(t.high, 0.3789, 1e-4);
  EXPECT_NEAR(t.low, 0.032070937185, 1e-9);
  EXPECT_NEAR(t.high, 0.378926826545, 1e-9);
  // k = n: [0.025^(1/n), 1].
  const Interval all = clopper_pearson(10, 10, 0.95);
  EXPECT_NEAR(all.low, std::pow(0.025, 0.1), 1e-12);
  EXPECT_EQ(all.high, 1.0);
  // Campaign-sized cases (bisection on the binomial tails as above).
  const Interval a = clopper_pearson(1, 120, 0.95);
  EXPECT_NEAR(a.low, 0.000210959478, 1e-11);
  EXPECT_NEAR(a.high, 0.045555513234, 1e-9);
  const Interval b = clopper_pearson(5, 1000, 0.95);
  EXPECT_NEAR(b.low, 0.001625419518, 1e-10);
  EXPECT_NEAR(b.high, 0.011629470560, 1e-10);
  // No trials: every rate is consistent.
  const Interval none = clopper_pearson(0, 0, 0.95);
  EXPECT_EQ(none.low, 0.0);
  EXPECT_EQ(none.high, 1.0);
}

TEST(Statistics, ClopperPearsonRejectsInvalidInput) {
  expect_invalid([] { clopper_pearson(-1, 10, 0.95); }, {"clopper_pearson", "k", "-1"});
  expect_invalid([] { clopper_pearson(11, 10, 0.95); }, {"k", "11", "10"});
  expect_invalid([] { clopper_pearson(0, -3, 0.95); }, {"n", "-3"});
  expect_invalid([] { clopper_pearson(1, 10, 1.0); }, {"confidence", "1"});
}

// ---------------------------------------------------------------------------------------------
// Wilcoxon signed-rank

TEST(Statistics, WilcoxonExactPublishedExample) {
  // R's ?wilcox.test example (Hollander & Wolfe 1973, p. 29, depression scale before/after):
  // wilcox.test(x, y, paired = TRUE, alternative = "greater") gives V = 40, p = 0.01953.
  // By hand: d = x - y has negative d at ranks 2 and 3 of 9, so V = 45 - 5 = 40;
  // P(V >= 40) = P(V <= 5) = #{subsets of 1..9 with sum <= 5} / 2^9 = (1+1+1+2+2+3) / 512 = 10/512.
  // Two-sided: 20/512 = 0.0390625.
  const std::vector<double> x = {1.83, 0.50, 1.62, 2.48, 1.68, 1.88, 1.55, 3.06, 1.30};
  const std::vector<double> y = {0.878, 0.647, 0.598, 2.05, 1.06, 1.29, 1.06, 3.14, 1.29};
  std::vector<double> d(x.size());
  for (std::size_t i = 0; i < x.size(); ++i) d[i] = x[i] - y[i];
  const WilcoxonResult w = wilcoxon_signed_rank(d);
  EXPECT_EQ(w.n_nonzero, 9);
  EXPECT_EQ(w.v, 40.0);
  EXPECT_TRUE(w.exact);
  EXPECT_FALSE(w.ties);
  EXPECT_NEAR(w.p_value, 20.0 / 512.0, 1e-15);
  EXPECT_NEAR(w.p_value / 2.0, 0.01953, 1e-5);  // R's one-sided value
  // The same data by the normal approximation (R: wilcox.test(x, y, paired = TRUE, exact = FALSE)):
  // z = (40 - 22.5 - 0.5) / sqrt(9*10*19/24) = 2.0139862, p = 2 (1 - Phi(z)) = 0.0440110
  // (Phi from Python's math.erfc).
  const WilcoxonResult wn = wilcoxon_signed_rank(d, WilcoxonMethod::kNormal);
  EXPECT_FALSE(wn.exact);
  EXPECT_NEAR(wn.p_value, 0.04401098401295, 1e-12);
}

TEST(Statistics, WilcoxonExactTenByHand) {
  // d = -1, -2, -3, 4, ..., 10: V = 55 - 6 = 49. P(V <= 6) for n = 10: subsets of 1..10 with
  // sum 0..6 number 1+1+1+2+2+3+4 = 14 (sum 6: {6}, {1,5}, {2,4}, {1,2,3}); p = 2 * 14 / 1024
  // = 0.02734375 (R: wilcox.test(c(-1,-2,-3,4:10)) gives V = 49, p-value = 0.02734).
  std::vector<double> d = {-1, -2, -3, 4, 5, 6, 7, 8, 9, 10};
  WilcoxonResult w = wilcoxon_signed_rank(d);
  EXPECT_EQ(w.v, 49.0);
  EXPECT_TRUE(w.exact);
  EXPECT_EQ(w.p_value, 28.0 / 1024.0);
  // Ranks only: rescaling, reordering and mirroring (V -> 55 - V) keep p.
  std::vector<double> d2 = {0.1, -0.003, 0.9, 0.05, -0.002, 0.07, 0.6, -0.001, 0.8, 0.04};
  EXPECT_EQ(wilcoxon_signed_rank(d2).p_value, 28.0 / 1024.0);
  for (auto& v : d) v = -v;
  w = wilcoxon_signed_rank(d);
  EXPECT_EQ(w.v, 6.0);
  EXPECT_EQ(w.p_value, 28.0 / 1024.0);
  // All positive: p = 2 / 2^10.
  EXPECT_EQ(wilcoxon_signed_rank(std::vector<double>{1, 2, 3, 4, 5, 6, 7, 8, 9, 10}).p_value, 2.0 / 1024.0);
}

TEST(Statistics, WilcoxonTiesAndZerosByHand) {
  // d = 0, 0, 1, -1, 2, 2, 2, -3, 4, 5, 5, 6. Zeros dropped: n = 10. |d| ranks with averages:
  // 1,1 -> 1.5; 2,2,2 -> 4; 3 -> 6; 4 -> 7; 5,5 -> 8.5; 6 -> 10.
  // V = 1.5 + 3*4 + 7 + 2*8.5 + 10 = 47.5. Ties (t^3 - t): 6 + 24 + 6 = 36.
  // sigma^2 = 10*11*21/24 - 36/48 = 95.5; z = (47.5 - 27.5 - 0.5) / sqrt(95.5) = 1.9954136;
  // p = 2 (1 - Phi(z)) = 0.0459978 (Phi from Python's math.erfc). R gives the same with
  // wilcox.test(d, exact = FALSE) (it falls back to it anyway, with ties and zeros).
  const std::vector<double> d = {0, 0, 1, -1, 2, 2, 2, -3, 4, 5, 5, 6};
  const WilcoxonResult w = wilcoxon_signed_rank(d);
  EXPECT_EQ(w.n_nonzero, 10);
  EXPECT_EQ(w.v, 47.5);
  EXPECT_TRUE(w.ties);
  EXPECT_FALSE(w.exact);
  EXPECT_NEAR(w.p_value, 0.04599779001138635, 1e-12);
  expect_invalid([&] { wilcoxon_signed_rank(d, WilcoxonMethod::kExact); }, {"exact", "tied"});
}

TEST(Statistics, WilcoxonDegenerateAndInvalid) {
  const WilcoxonResult z = wilcoxon_signed_rank(std::vector<double>{0, 0, 0});
  EXPECT_EQ(z.n_nonzero, 0);
  EXPECT_EQ(z.p_value, 1.0);
  EXPECT_EQ(wilcoxon_signed_rank(std::vector<double>{-2.0}).p_value, 1.0);  // 2 min(1/2, 1/2)
  expect_invalid([] { wilcoxon_signed_rank(std::vector<double>{1, std::nan("")}); }, {"d[1]"});
  std::vector<double> big(61);
  for (int i = 0; i < 61; ++i) big[i] = i + 1;
  expect_invalid([&] { wilcoxon_signed_rank(big, WilcoxonMethod::kExact); }, {"60", "61"});
  big.pop_back();
  EXPECT_NEAR(wilcoxon_signed_rank(big, WilcoxonMethod::kExact).p_value, std::ldexp(2.0, -60), 1e-30);
}

TEST(Statistics, WilcoxonNormalApproximationMatchesExactNearN25) {
  // n = 25 without ties, every V = 0..325 (ranks in the subset get +, the others -): the
  // continuity-corrected normal approximation differs from the exact law by at most 0.0066 (at
  // V = 134, exact 0.45785 vs 0.45121; computed from the exact law in Python), and by < 20 %
  // relative where the exact p is in [0.01, 0.1] (17.4 % at worst).
  const int n = 25;
  double worst = 0.0, worst_rel = 0.0;
  for (int v = 0; v <= n * (n + 1) / 2; ++v) {
    std::vector<double> d(n);
    int left = v;
    for (int r = n; r >= 1; --r) {
      const bool plus = r <= left;
      if (plus) left -= r;
      d[r - 1] = plus ? r : -r;
    }
    ASSERT_EQ(left, 0);
    const WilcoxonResult e = wilcoxon_signed_rank(d);
    ASSERT_TRUE(e.exact);  // kAuto: n <= 25 without ties
    ASSERT_EQ(e.v, v);
    const WilcoxonResult a = wilcoxon_signed_rank(d, WilcoxonMethod::kNormal);
    worst = std::max(worst, std::abs(e.p_value - a.p_value));
    if (e.p_value >= 0.01 && e.p_value <= 0.1)
      worst_rel = std::max(worst_rel, std::abs(a.p_value / e.p_value - 1.0));
  }
  EXPECT_LT(worst, 0.007);
  EXPECT_GT(worst, 0.005);  // the approximation is not the exact law in disguise
  EXPECT_LT(worst_rel, 0.2);
  // n = 26 switches kAuto to the normal approximation.
  std::vector<double> d26(26);
  for (int i = 0; i < 26; ++i) d26[i] = i + 1;
  EXPECT_FALSE(wilcoxon_signed_rank(d26).exact);
}

// ---------------------------------------------------------------------------------------------
// compare_paired

TEST(Statistics, ComparePairedConstantRatio) {
  // candidate = 0.8 baseline: 20 % better in every pair, so in every resample.
  Rng g(11);
  const std::vector<double> b = lognormal_sample(g, 50, 0.5);
  std::vector<double> c(b.size());
  for (std::size_t i = 0; i < b.size(); ++i) c[i] = 0.8 * b[i];
  const PairedComparison r = compare_paired(b, c, 0.95, BootstrapOptions{});
  EXPECT_EQ(r.n_pairs, 50);
  EXPECT_NEAR(r.improvement_pct, 20.0, 1e-12);
  EXPECT_EQ(r.ci_low, r.improvement_pct);
  EXPECT_EQ(r.ci_high, r.improvement_pct);
  // All 50 d > 0, normal approximation: z = (1275 - 637.5 - 0.5) / sqrt(50*51*101/24) = 6.1828.
  EXPECT_FALSE(r.p_exact);
  EXPECT_LT(r.p_value, 1e-8);
  // n = 20 (exact): p = 2 / 2^20.
  const std::vector<double> b20(b.begin(), b.begin() + 20), c20(c.begin(), c.begin() + 20);
  const PairedComparison r20 = compare_paired(b20, c20, 0.95, BootstrapOptions{});
  EXPECT_TRUE(r20.p_exact);
  EXPECT_EQ(r20.p_value, std::ldexp(2.0, -20));
  // Identical controllers: 0 %, [0, 0], no non-zero difference -> p = 1.
  const PairedComparison same = compare_paired(b, b, 0.95, BootstrapOptions{});
  EXPECT_EQ(same.improvement_pct, 0.0);
  EXPECT_EQ(same.ci_low, 0.0);
  EXPECT_EQ(same.ci_high, 0.0);
  EXPECT_EQ(same.p_value, 1.0);
}

TEST(Statistics, ComparePairedByHand) {
  // sum b = 20, sum c = 12: 100 (1 - 12/20) = 40 %. d = 1, 0, 3, 4: zero dropped, ranks 1, 2, 3
  // all positive: V = 6, exact p = 2 / 2^3 = 0.25.
  const std::vector<double> b = {4, 2, 6, 8}, c = {3, 2, 3, 4};
  const PairedComparison r = compare_paired(b, c, 0.95, BootstrapOptions{});
  EXPECT_EQ(r.n_pairs, 4);
  EXPECT_DOUBLE_EQ(r.improvement_pct, 40.0);
  EXPECT_TRUE(r.p_exact);
  EXPECT_EQ(r.p_value, 0.25);
  EXPECT_LE(r.ci_low, r.improvement_pct);
  EXPECT_GE(r.ci_high, r.improvement_pct);
}

TEST(Statistics, ComparePairedMatchesBcaWhenBaselineIsOne) {
  // baseline = 1 in every pair: the resampled ratio is the resampled mean of the candidate, the
  // jackknife R_(i) = (C - c_i) / (n - 1) is the leave-one-out mean, and the pair indices are the
  // same draws, so the paired interval is bca_interval(candidate) mapped through 100 (1 - R).
  Rng g(3);
  const std::vector<double> c = lognormal_sample(g, 40, 0.5);
  const std::vector<double> b(c.size(), 1.0);
  BootstrapOptions opt;
  opt.seed = 11;
  const Interval m = bca_interval(c, 0.95, opt);
  const PairedComparison p = compare_paired(b, c, 0.95, opt);
  EXPECT_NEAR(p.ci_low, 100.0 * (1.0 - m.high), 1e-10);
  EXPECT_NEAR(p.ci_high, 100.0 * (1.0 - m.low), 1e-10);
  EXPECT_NEAR(p.improvement_pct, 100.0 * (1.0 - mean(c)), 1e-12);
}

TEST(Statistics, ComparePairedDetectsAWorseCandidate) {
  // candidate = 1.2 baseline exp(0.1 Z): about -20 %, the whole interval below 0, p tiny.
  Rng g(17);
  const std::vector<double> b = lognormal_sample(g, 100, 0.3);
  std::vector<double> c(b.size());
  for (std::size_t i = 0; i < b.size(); ++i) c[i] = 1.2 * b[i] * std::exp(0.1 * g.normal());
  const PairedComparison r = compare_paired(b, c, 0.95, BootstrapOptions{});
  EXPECT_NEAR(r.improvement_pct, -20.0, 3.0);
  EXPECT_LT(r.ci_high, 0.0);
  EXPECT_LT(r.ci_low, r.improvement_pct);
  EXPECT_GT(r.ci_high, r.improvement_pct);
  EXPECT_LT(r.p_value, 1e-10);
}

TEST(Statistics, ComparePairedCoverage) {
  // baseline exp(0.25 Z1), candidate 0.9 baseline exp(0.1 Z2): true ratio of means
  // 0.9 exp(0.005), improvement 100 (1 - 0.9 exp(0.005)) = 9.549 %. n = 200, 2000 trials, B = 999.
  // Measured (other seeds): 94.4 % at n = 200 (10,000 trials), 93.95 % at n = 100 (4000 trials).
  const int n = 200, trials = 2000;
  const double truth = 100.0 * (1.0 - 0.9 * std::exp(0.005));
  Rng g = Rng::for_stream(2718, "coverage-paired-200");
  std::vector<double> b(n), c(n);
  BootstrapOptions opt;
  opt.resamples = 999;
  long in = 0;
  for (int k = 0; k < trials; ++k) {
    for (int i = 0; i < n; ++i) {
      b[i] = std::exp(0.25 * g.normal());
      c[i] = 0.9 * b[i] * std::exp(0.1 * g.normal());
    }
    opt.seed = static_cast<std::uint64_t>(k);
    const PairedComparison r = compare_paired(b, c, 0.95, opt);
    in += r.ci_low <= truth && truth <= r.ci_high;
  }
  RecordProperty("coverage_pct", std::to_string(100.0 * in / trials));
  EXPECT_NEAR(100.0 * in / trials, 95.0, 2.0);
}

TEST(Statistics, ComparePairedIsDeterministic) {
  Rng g(23);
  const std::vector<double> b = lognormal_sample(g, 120, 0.4);
  std::vector<double> c(b.size());
  for (std::size_t i = 0; i < b.size(); ++i) c[i] = 0.9 * b[i] * std::exp(0.1 * g.normal());
  BootstrapOptions opt;
  opt.seed = 7;
  const PairedComparison x = compare_paired(b, c, 0.95, opt), y = compare_paired(b, c, 0.95, opt);
  EXPECT_TRUE(same_bits(x.improvement_pct, y.improvement_pct));
  EXPECT_TRUE(same_bits(x.ci_low, y.ci_low));
  EXPECT_TRUE(same_bits(x.ci_high, y.ci_high));
  EXPECT_TRUE(same_bits(x.p_value, y.p_value));
  opt.seed = 8;
  const PairedComparison z = compare_paired(b, c, 0.95, opt);
  EXPECT_TRUE(same_bits(x.improvement_pct, z.improvement_pct));  // no randomness in the estimate
  EXPECT_TRUE(same_bits(x.p_value, z.p_value));                  // nor in the test
  EXPECT_FALSE(same_bits(x.ci_low, z.ci_low));
  EXPECT_FALSE(same_bits(x.ci_high, z.ci_high));
}

TEST(Statistics, ComparePairedSmallAndUndefined) {
  const BootstrapOptions opt;
  const PairedComparison none = compare_paired(std::vector<double>{}, std::vector<double>{}, 0.95, opt);
  EXPECT_EQ(none.n_pairs, 0);
  EXPECT_TRUE(std::isnan(none.improvement_pct) && std::isnan(none.ci_low) && std::isnan(none.p_value));
  const PairedComparison one = compare_paired(std::vector<double>{2.0}, std::vector<double>{1.0}, 0.95, opt);
  EXPECT_EQ(one.improvement_pct, 50.0);
  EXPECT_TRUE(std::isnan(one.ci_low) && std::isnan(one.ci_high));
  EXPECT_EQ(one.p_value, 1.0);
  // Zero baseline sum: the ratio is undefined.
  const PairedComparison zero =
      compare_paired(std::vector<double>{0, 0, 0}, std::vector<double>{1, 2, 3}, 0.95, opt);
  EXPECT_TRUE(std::isnan(zero.improvement_pct) && std::isnan(zero.ci_low) && std::isnan(zero.ci_high));
  EXPECT_EQ(zero.p_value, 0.25);  // d = -1, -2, -3: V = 0, exact 2 / 2^3
}

TEST(Statistics, ComparePairedRejectsInvalidInput) {
  const std::vector<double> b = {1, 2, 3}, c = {1, 2};
  expect_invalid([&] { compare_paired(b, c, 0.95, BootstrapOptions{}); },
                 {"compare_paired", "size", "3", "2"});
  expect_invalid([&] { compare_paired(b, b, 0.0, BootstrapOptions{}); }, {"confidence", "0"});
  expect_invalid([&] { compare_paired(b, b, 2.0, BootstrapOptions{}); }, {"confidence", "2"});
  BootstrapOptions bad;
  bad.resamples = 0;
  expect_invalid([&] { compare_paired(b, b, 0.95, bad); }, {"resamples", "0"});
  expect_invalid(
      [&] {
        compare_paired(b, std::vector<double>{1, std::nan(""), 3}, 0.95, BootstrapOptions{});
      },
      {"candidate[1]", "nan"});
  expect_invalid(
      [&] {
        compare_paired(std::vector<double>{INFINITY, 1, 2}, b, 0.95, BootstrapOptions{});
      },
      {"baseline[0]", "inf"});
}

}  // namespace
}  // namespace quadtune::stats

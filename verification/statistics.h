// Statistics of the Monte Carlo verification layer (docs/outputs.md: summary.csv,
// comparison.csv): confidence intervals on a mean, a binomial interval on a failure rate, and the
// paired comparison of two controllers over runs that share seed and mass factor.
//
// Quantiles and CDFs come from Boost.Math (students_t, beta, normal); randomness only from
// quadtune::Rng. Every function is deterministic and single-threaded: the same inputs and seed
// give the same bits (callers parallelise over cells and reduce in a fixed order).
//
// Errors: an invalid argument (confidence outside (0, 1), unequal sizes, a non-finite sample
// value, invalid BootstrapOptions, k outside [0, n]) throws std::invalid_argument with a message
// naming the argument and its value. A sample too small for the statistic is not an error: the
// result is NaN (documented per function).
#pragma once

#include <cstdint>
#include <limits>
#include <span>
#include <string>

namespace quadtune::stats {

inline constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

struct Interval {
  double low = kNaN, high = kNaN;
};

// x_bar = (1/n) sum_i x_i, summed in index order. NaN for n = 0; NaN values propagate.
double mean(std::span<const double> x);

// s = sqrt(sum_i (x_i - x_bar)^2 / (n - 1)) (two-pass). NaN for n < 2; NaN values propagate.
double sample_std(std::span<const double> x);

// Hyndman & Fan (1996) type 7 quantile (R's default, numpy's "linear") of an ascending sample:
//   h = (n - 1) p,  Q(p) = x_(floor h) + (h - floor h) (x_(floor h + 1) - x_(floor h))  (0-based).
// NaN for n = 0. Throws if p is not in [0, 1] or `sorted` is not ascending.
double quantile_sorted(std::span<const double> sorted, double p);

// Student t interval on the mean: x_bar -+ t_{(1+c)/2, n-1} s / sqrt(n). NaN interval for n < 2.
// Throws if confidence is not in (0, 1) or a value is not finite.
Interval t_interval(std::span<const double> x, double confidence);

struct BootstrapOptions {
  // B, the number of bootstrap resamples. >= 100: the BCa endpoints at 2.5 % / 97.5 % are then
  // interpolated between at least two replicates on each side.
  int resamples = 2000;
  // The resamples are drawn from Rng::for_stream(seed, "bootstrap"), so a caller may pass its
  // campaign seed without correlating the bootstrap with its simulation streams.
  std::uint64_t seed = 1;
  // resamples >= 100; the message names the option and its value.
  bool IsValid(std::string* error) const;
};

// Bias-corrected and accelerated bootstrap interval (Efron 1987; Efron & Tibshirani 1993, ch. 14,
// eq. 14.9-14.15) on the mean:
//   theta*_b  = mean of the b-th resample (n indices drawn uniformly with replacement), b = 1..B
//   z0        = Phi^-1( (#{theta*_b < theta_hat} + #{theta*_b = theta_hat} / 2) / B ),
//               the proportion clamped to [1/(2B), 1 - 1/(2B)] so that z0 stays finite
//   a         = sum_i (theta_(.) - theta_(i))^3 / (6 [sum_i (theta_(.) - theta_(i))^2]^(3/2)),
//               jackknife, theta_(i) = (S - x_i) / (n - 1) from the sum S; for the mean
//               theta_(.) - theta_(i) = (x_i - x_bar) / (n - 1), so a is computed in O(n) as
//               sum (x_i - x_bar)^3 / (6 [sum (x_i - x_bar)^2]^(3/2)) (the factors cancel)
//   alpha_1,2 = Phi( z0 + (z0 + z_q) / (1 - a (z0 + z_q)) ),  q = (1 -+ c)/2,  z_q = Phi^-1(q);
//               where 1 - a (z0 + z_q) <= 0 (extreme skewness) alpha takes its limit, 0 or 1
//   interval  = [Q(alpha_1), Q(alpha_2)] of the B replicates (quantile_sorted, type 7).
// A resample index is Lemire's (2019) multiply-shift with rejection on Rng::next_u64(): exactly
// uniform on {0..n-1}, integer-only, so bit-reproducible on every platform.
// Degenerate samples (all values equal) give [x_bar, x_bar]. NaN interval for n < 2.
// Throws if confidence is not in (0, 1), a value is not finite or !opt.IsValid().
Interval bca_interval(std::span<const double> x, double confidence, const BootstrapOptions& opt);

// Exact binomial (Clopper & Pearson 1934) interval for k failures of n trials:
//   low  = Beta^-1(alpha/2; k, n - k + 1)      (0 at k = 0)
//   high = Beta^-1(1 - alpha/2; k + 1, n - k)  (1 at k = n),  alpha = 1 - c.
// n = 0 gives [0, 1]. Throws if n < 0, k is outside [0, n] or confidence is not in (0, 1).
Interval clopper_pearson(long k, long n, double confidence);

// Two-sided Wilcoxon signed-rank test of d (H0: the d_i are symmetric about 0), as R's
// wilcox.test(d, correct = TRUE):
//   - zeros are dropped (Wilcoxon 1945), n = number of non-zero d_i;
//   - |d_i| ranked 1..n, tied |d_i| share their average rank; V = sum of ranks of d_i > 0;
//   - exact: P from the null distribution of V (all 2^n sign patterns, by recursion over the
//     ranks), p = min(1, 2 min(P(V <= v), P(V >= v))); only without ties;
//   - normal: z = (v - n(n+1)/4 - sign(v - n(n+1)/4) / 2) / sigma (continuity correction),
//     sigma^2 = n(n+1)(2n+1)/24 - sum_ties (t^3 - t)/48 (tie correction), p = 2 min(Phi(z), 1 - Phi(z)).
// kAuto takes the exact distribution for n <= 25 without ties (R: n < 50, and never with zeros;
// here zeros are dropped first and the exact law is that of the reduced sample), else normal.
// n = 0 (no non-zero difference) gives V = 0, p = 1: the null law is the point 0, met exactly.
enum class WilcoxonMethod { kAuto, kExact, kNormal };
inline constexpr long kWilcoxonAutoExactMaxN = 25;
inline constexpr long kWilcoxonExactMaxN = 60;  // counts of the exact law fit in 64 bits

struct WilcoxonResult {
  long n_nonzero = 0;  // n after dropping zeros
  double v = kNaN;     // V, sum of the ranks of the positive d_i
  double p_value = kNaN;
  bool exact = false;  // p from the exact null distribution (else the normal approximation)
  bool ties = false;   // some non-zero |d_i| are equal
};

// Throws if a d_i is not finite, or kExact is asked for with ties or n > kWilcoxonExactMaxN.
WilcoxonResult wilcoxon_signed_rank(std::span<const double> d, WilcoxonMethod method = WilcoxonMethod::kAuto);

struct PairedComparison {
  long n_pairs = 0;
  // 100 (1 - mean(candidate) / mean(baseline)), positive = candidate better (smaller metric).
  double improvement_pct = kNaN;
  double ci_low = kNaN, ci_high = kNaN;  // on improvement_pct
  double p_value = kNaN;                 // two-sided Wilcoxon signed-rank on baseline - candidate
  bool p_exact = false;                  // p from the exact null distribution
};

// Paired comparison over pairs (baseline[i], candidate[i]) (same seed and mass factor):
//   improvement_pct = 100 (1 - R),  R = sum candidate / sum baseline (= ratio of the means).
//   Interval: BCa as in bca_interval on R, resampling pair indices (the same generator, stream
//     and index method), jackknife R_(i) = (C - c_i) / (B - b_i) from the sums B, C in O(n); the
//     endpoints map to improvement through 100 (1 - R) (BCa is transformation-respecting):
//     [100 (1 - R_high), 100 (1 - R_low)].
//     If every pair has the same ratio c_i / b_i (to within 8 ulp), every resample has it too
//     and the interval is [improvement_pct, improvement_pct].
//     NaN interval for n < 2, and where R is undefined: sum baseline = 0 (then improvement_pct is
//     NaN too), or a leave-one-out or resampled baseline sum is 0.
//   p_value, p_exact: wilcoxon_signed_rank(baseline - candidate, kAuto).
// n_pairs = 0 gives all NaN. Throws if the sizes differ, a value is not finite, confidence is not
// in (0, 1) or !opt.IsValid().
PairedComparison compare_paired(std::span<const double> baseline, std::span<const double> candidate,
                                double confidence, const BootstrapOptions& opt);

}  // namespace quadtune::stats

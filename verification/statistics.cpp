#include "verification/statistics.h"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <optional>
#include <stdexcept>
#include <string_view>
#include <utility>
#include <vector>

#include <boost/math/distributions/beta.hpp>

#include <boost/math/distributions/normal.hpp>
#include <boost/math/distributions/students_t.hpp>
#include "sim/keys.h"

#include "sim/rng.h"

namespace quadtune::stats {

namespace {

// Shortest round-trip text of a value, for messages.
std::string str(double v) { return number_text(v); }

[[noreturn]] void fail(std::string_view fn, const std::string& what) {
  throw std::invalid_argument(std::string(fn) + ": " + what);
}

void check_confidence(std::string_view fn, double confidence) {
  if (!(confidence > 0.0 && confidence < 1.0))
    fail(fn, "confidence must be in (0, 1), got " + str(confidence));
}

void check_finite(std::string_view fn, std::string_view name, std::span<const double> x) {
  for (std::size_t i = 0; i < x.size(); ++i) {
    if (!std::isfinite(x[i]))
      fail(fn, std::string(name) + "[" + std::to_string(i) + "] must be finite, got " + str(x[i]));
  }
}

void check_options(std::string_view fn, const BootstrapOptions& opt) {
  std::string error;
  if (!opt.IsValid(&error)) fail(fn, error);
}

const boost::math::normal_distribution<double> kStdNormal(0.0, 1.0);

double phi(double z) { return boost::math::cdf(kStdNormal, z); }
double phi_upper(double z) { return boost::math::cdf(boost::math::complement(kStdNormal, z)); }
double phi_inv(double p) { return boost::math::quantile(kStdNormal, p); }

// High and low 64 bits of a * b.
#if defined(__SIZEOF_INT128__)
__extension__ typedef unsigned __int128 u128;
inline std::uint64_t mul_hi_lo(std::uint64_t a, std::uint64_t b, std::uint64_t& lo) {
  const u128 m = static_cast<u128>(a) * b;
  lo = static_cast<std::uint64_t>(m);
  return static_cast<std::uint64_t>(m >> 64);
}
#else
inline std::uint64_t mul_hi_lo(std::uint64_t a, std::uint64_t b, std::uint64_t& lo) {
  const std::uint64_t a0 = a & 0xFFFFFFFFu, a1 = a >> 32, b0 = b & 0xFFFFFFFFu, b1 = b >> 32;
  const std::uint64_t p00 = a0 * b0, p01 = a0 * b1, p10 = a1 * b0, p11 = a1 * b1;
  const std::uint64_t mid = (p00 >> 32) + (p01 & 0xFFFFFFFFu) + (p10 & 0xFFFFFFFFu);
  lo = (mid << 32) | (p00 & 0xFFFFFFFFu);
  return p11 + (p01 >> 32) + (p10 >> 32) + (mid >> 32);
}
#endif

// Uniform index in {0, ..., n-1}, n >= 1: Lemire (2019), "Fast random integer generation in an
// interval", ACM TOMACS 29(1), algorithm 5. floor(u n / 2^64) with u rejected in the
// 2^64 mod n values that would make some indices more likely. Exact integer arithmetic: the same
// bits everywhere. The rejection branch is taken with probability < n / 2^64.
inline std::uint64_t uniform_index(Rng& rng, std::uint64_t n) {
  std::uint64_t lo;
  std::uint64_t hi = mul_hi_lo(rng.next_u64(), n, lo);
  if (lo < n) {
    const std::uint64_t threshold = (0 - n) % n;  // 2^64 mod n
    while (lo < threshold) hi = mul_hi_lo(rng.next_u64(), n, lo);
  }
  return hi;
}

Rng bootstrap_rng(const BootstrapOptions& opt) { return Rng::for_stream(opt.seed, "bootstrap"); }

// Type 7 quantile of an ascending, non-empty sample (unchecked).
double quantile7(std::span<const double> s, double p) {
  const double h = static_cast<double>(s.size() - 1) * p;
  const double fl = std::floor(h);
  const std::size_t i = static_cast<std::size_t>(fl);
  if (i + 1 >= s.size()) return s.back();
  return s[i] + (h - fl) * (s[i + 1] - s[i]);
}

// Jackknife acceleration a = sum u^3 / (6 (sum u^2)^(3/2)), u_i = theta_(.) - theta_(i) (any
// common positive factor cancels); 0 where all u_i vanish.
double acceleration(double sum_u2, double sum_u3) {
  if (!(sum_u2 > 0.0)) return 0.0;
  return sum_u3 / (6.0 * sum_u2 * std::sqrt(sum_u2));
}

// BCa level alpha = Phi(z0 + (z0 + z_q) / (1 - a (z0 + z_q))), Efron & Tibshirani eq. 14.10. Where
// the denominator is <= 0 the level is the limit it tends to as the denominator falls to 0.
double bca_level(double z0, double a, double zq) {
  const double w = z0 + zq;
  const double den = 1.0 - a * w;
  if (!(den > 0.0)) return w > 0.0 ? 1.0 : 0.0;
  return phi(z0 + w / den);
}

// The BCa interval from B replicates (sorted here), the estimate and the acceleration.
Interval bca_from_replicates(std::vector<double>& reps, double theta_hat, double a, double confidence) {
  const double B = static_cast<double>(reps.size());
  long below = 0, equal = 0;
  for (const double r : reps) {
    below += r < theta_hat;
    equal += r == theta_hat;
  }
  double prop = (static_cast<double>(below) + 0.5 * static_cast<double>(equal)) / B;
  prop = std::clamp(prop, 0.5 / B, 1.0 - 0.5 / B);
  const double z0 = phi_inv(prop);
  const double alpha = 1.0 - confidence;
  const double a1 = bca_level(z0, a, phi_inv(0.5 * alpha));
  const double a2 = bca_level(z0, a, phi_inv(1.0 - 0.5 * alpha));
  std::sort(reps.begin(), reps.end());
  return {quantile7(reps, a1), quantile7(reps, a2)};
}

}  // namespace

bool BootstrapOptions::IsValid(std::string* error) const {
  if (resamples < 100) {
    if (error) *error = "resamples must be >= 100, got " + std::to_string(resamples);
    return false;
  }
  return true;
}

double mean(std::span<const double> x) {
  if (x.empty()) return kNaN;
  double s = 0.0;
  for (const double v : x) s += v;
  return s / static_cast<double>(x.size());
}

double sample_std(std::span<const double> x) {
  if (x.size() < 2) return kNaN;
  const double m = mean(x);
  double ss = 0.0;
  for (const double v : x) ss += (v - m) * (v - m);
  return std::sqrt(ss / static_cast<double>(x.size() - 1));
}

double quantile_sorted(std::span<const double> sorted, double p) {
  if (!(p >= 0.0 && p <= 1.0)) fail("quantile_sorted", "p must be in [0, 1], got " + str(p));
  if (!std::is_sorted(sorted.begin(), sorted.end()))
    fail("quantile_sorted", "sorted must be in ascending order");
  if (sorted.empty()) return kNaN;
  return quantile7(sorted, p);
}

Interval t_interval(std::span<const double> x, double confidence) {
  check_confidence("t_interval", confidence);
  check_finite("t_interval", "x", x);
  if (x.size() < 2) return {};
  const double n = static_cast<double>(x.size());
  const double m = mean(x), s = sample_std(x);
  const boost::math::students_t_distribution<double> t(n - 1.0);
  const double half = boost::math::quantile(t, 0.5 * (1.0 + confidence)) * s / std::sqrt(n);
  return {m - half, m + half};
}

Interval bca_interval(std::span<const double> x, double confidence, const BootstrapOptions& opt) {
  check_confidence("bca_interval", confidence);
  check_options("bca_interval", opt);
  check_finite("bca_interval", "x", x);
  const std::size_t n = x.size();
  if (n < 2) return {};
  const double m = mean(x);
  const auto [lo, hi] = std::minmax_element(x.begin(), x.end());
  if (*lo == *hi) return {m, m};

  // Replicates as sums of deviations from the mean: theta*_b - x_bar = (sum_j c_{i_j}) / n with
  // c_i = x_i - x_bar, so the comparison with theta_hat in z0 is a sign test free of the rounding
  // of x_bar.
  std::vector<double> c(n);
  double s2 = 0.0, s3 = 0.0;
  for (std::size_t i = 0; i < n; ++i) {
    c[i] = x[i] - m;
    s2 += c[i] * c[i];
    s3 += c[i] * c[i] * c[i];
  }
  const double a = acceleration(s2, s3);

  std::vector<double> reps(static_cast<std::size_t>(opt.resamples));
  Rng rng = bootstrap_rng(opt);
  const double* cp = c.data();
  const std::uint64_t n64 = n;
  // No allocation per resample: one index per draw, summed in draw order. The loop runs at the
  // speed of the generator (about 1 ns per xoshiro256++ draw).
  for (double& r : reps) {
    double sum = 0.0;
    for (std::size_t j = 0; j < n; ++j) sum += cp[uniform_index(rng, n64)];
    r = sum;
  }
  const Interval d = bca_from_replicates(reps, 0.0, a, confidence);
  const double nd = static_cast<double>(n);
  return {m + d.low / nd, m + d.high / nd};
}

Interval clopper_pearson(long k, long n, double confidence) {
  check_confidence("clopper_pearson", confidence);
  if (n < 0) fail("clopper_pearson", "n must be >= 0, got " + std::to_string(n));
  if (k < 0 || k > n)
    fail("clopper_pearson", "k must be in [0, n = " + std::to_string(n) + "], got " + std::to_string(k));
  const double alpha = 1.0 - confidence;
  const double kd = static_cast<double>(k), nd = static_cast<double>(n);
  Interval r{0.0, 1.0};
  if (k > 0)
    r.low = boost::math::quantile(boost::math::beta_distribution<double>(kd, nd - kd + 1.0), 0.5 * alpha);
  if (k < n)
    r.high =
        boost::math::quantile(boost::math::beta_distribution<double>(kd + 1.0, nd - kd), 1.0 - 0.5 * alpha);
  return r;
}

WilcoxonResult wilcoxon_signed_rank(std::span<const double> d, WilcoxonMethod method) {
  check_finite("wilcoxon_signed_rank", "d", d);
  // (|d_i|, d_i > 0) for the non-zero d_i, ascending in |d_i|.
  std::vector<std::pair<double, bool>> a;
  a.reserve(d.size());
  for (const double v : d) {
    if (v != 0.0) a.emplace_back(std::abs(v), v > 0.0);
  }
  std::sort(a.begin(), a.end(), [](const auto& l, const auto& r) { return l.first < r.first; });

  WilcoxonResult res;
  const long n = static_cast<long>(a.size());
  res.n_nonzero = n;
  // V with average ranks over each group [i, j) of equal |d|; sum (t^3 - t) over the groups.
  double v = 0.0, tie_term = 0.0;
  for (std::size_t i = 0; i < a.size();) {
    std::size_t j = i + 1;
    while (j < a.size() && a[j].first == a[i].first) ++j;
    const double rank = 0.5 * static_cast<double>(i + 1 + j);  // mean of ranks i+1 .. j
    long pos = 0;
    for (std::size_t k = i; k < j; ++k) pos += a[k].second;
    v += rank * static_cast<double>(pos);
    const double t = static_cast<double>(j - i);
    tie_term += t * t * t - t;
    i = j;
  }
  res.v = v;
  res.ties = tie_term > 0.0;
  if (n == 0) {
    res.p_value = 1.0;
    res.exact = true;
    return res;
  }

  bool exact = false;
  switch (method) {
    case WilcoxonMethod::kAuto: exact = !res.ties && n <= kWilcoxonAutoExactMaxN; break;
    case WilcoxonMethod::kExact:
      if (res.ties) fail("wilcoxon_signed_rank", "the exact method needs d without tied |d_i|");
      if (n > kWilcoxonExactMaxN)
        fail("wilcoxon_signed_rank", "the exact method needs at most " + std::to_string(kWilcoxonExactMaxN) +
                                         " non-zero d_i, got " + std::to_string(n));
      exact = true;
      break;
    case WilcoxonMethod::kNormal: exact = false; break;
  }
  res.exact = exact;

  const double nd = static_cast<double>(n);
  if (exact) {
    // counts[s] = number of subsets of the ranks {1..n} with sum s (sign patterns with V = s).
    const long max_sum = n * (n + 1) / 2;
    std::vector<std::uint64_t> counts(static_cast<std::size_t>(max_sum + 1), 0);
    counts[0] = 1;
    for (long r = 1; r <= n; ++r) {
      for (long s = r * (r + 1) / 2; s >= r; --s) counts[s] += counts[s - r];
    }
    const long vi = static_cast<long>(v);  // integer without ties
    std::uint64_t le = 0, ge = 0;
    for (long s = 0; s <= max_sum; ++s) {
      if (s <= vi) le += counts[s];
      if (s >= vi) ge += counts[s];
    }
    const double p = 2.0 * std::ldexp(static_cast<double>(std::min(le, ge)), -static_cast<int>(n));
    res.p_value = std::min(1.0, p);
  } else {
    const double centre = nd * (nd + 1.0) / 4.0;
    const double sigma = std::sqrt(nd * (nd + 1.0) * (2.0 * nd + 1.0) / 24.0 - tie_term / 48.0);
    const double diff = v - centre;
    const double correction = diff > 0.0 ? 0.5 : (diff < 0.0 ? -0.5 : 0.0);
    const double z = (diff - correction) / sigma;
    res.p_value = std::min(1.0, 2.0 * std::min(phi(z), phi_upper(z)));
  }
  return res;
}

namespace {

// Same ratio in every pair (to 8 ulp): every resample has it.
bool constant_ratio(std::span<const double> baseline, std::span<const double> candidate) {
  const std::size_t n = baseline.size();
  bool constant_ratio = true;
  double rmin = 0.0, rmax = 0.0;
  for (std::size_t i = 0; i < n; ++i) {
    if (baseline[i] == 0.0) {
      constant_ratio = false;
      break;
    }
    const double r = candidate[i] / baseline[i];
    rmin = i == 0 ? r : std::min(rmin, r);
    rmax = i == 0 ? r : std::max(rmax, r);
  }
  return constant_ratio && rmax - rmin <= 8.0 * std::numeric_limits<double>::epsilon() *
                                              std::max(std::abs(rmin), std::abs(rmax));
}

// BCa's acceleration from the jackknife R_(i) = (C - c_i) / (B - b_i); nullopt when a
// leave-one-out baseline sum is zero.
std::optional<double> jackknife_acceleration(std::span<const double> baseline,
                                             std::span<const double> candidate, double sb, double sc) {
  const std::size_t n = baseline.size();
  std::vector<double> jack(n);
  double jmean = 0.0;
  for (std::size_t i = 0; i < n; ++i) {
    const double den = sb - baseline[i];
    if (den == 0.0) return std::nullopt;
    jack[i] = (sc - candidate[i]) / den;
    jmean += jack[i];
  }
  jmean /= static_cast<double>(n);
  double s2 = 0.0, s3 = 0.0;
  for (const double j : jack) {
    const double u = jmean - j;
    s2 += u * u;
    s3 += u * u * u;
  }
  return acceleration(s2, s3);
}

// The bootstrap replicates of the ratio of sums, pairs resampled; false when one has a zero
// baseline sum.
bool ratio_replicates(std::span<const double> baseline, std::span<const double> candidate,
                      const BootstrapOptions& opt, std::vector<double>& reps) {
  const std::size_t n = baseline.size();
  // Pairs interleaved so that one index reads one cache line.
  std::vector<double> pairs(2 * n);
  for (std::size_t i = 0; i < n; ++i) {
    pairs[2 * i] = baseline[i];
    pairs[2 * i + 1] = candidate[i];
  }
  reps.assign(static_cast<std::size_t>(opt.resamples), 0.0);
  Rng rng = bootstrap_rng(opt);
  const double* pp = pairs.data();
  const std::uint64_t n64 = n;
  bool undefined = false;
  for (double& r : reps) {
    double b = 0.0, c = 0.0;
    for (std::size_t j = 0; j < n; ++j) {
      const std::uint64_t k = 2 * uniform_index(rng, n64);
      b += pp[k];
      c += pp[k + 1];
    }
    undefined |= b == 0.0;
    r = c / b;
  }
  return !undefined;
}

}  // namespace

PairedComparison compare_paired(std::span<const double> baseline, std::span<const double> candidate,
                                double confidence, const BootstrapOptions& opt) {
  constexpr std::string_view kFn = "compare_paired";
  if (baseline.size() != candidate.size())
    fail(kFn, "baseline and candidate must have the same size, got " + std::to_string(baseline.size()) +
                  " and " + std::to_string(candidate.size()));
  check_confidence(kFn, confidence);
  check_options(kFn, opt);
  check_finite(kFn, "baseline", baseline);
  check_finite(kFn, "candidate", candidate);

  PairedComparison out;
  const std::size_t n = baseline.size();
  out.n_pairs = static_cast<long>(n);
  if (n == 0) return out;

  std::vector<double> diff(n);
  for (std::size_t i = 0; i < n; ++i) diff[i] = baseline[i] - candidate[i];
  const WilcoxonResult w = wilcoxon_signed_rank(diff, WilcoxonMethod::kAuto);
  out.p_value = w.p_value;
  out.p_exact = w.exact;

  double sb = 0.0, sc = 0.0;
  for (std::size_t i = 0; i < n; ++i) {
    sb += baseline[i];
    sc += candidate[i];
  }
  if (sb == 0.0) return out;
  const double ratio = sc / sb;
  out.improvement_pct = 100.0 * (1.0 - ratio);
  if (n < 2) return out;
  if (constant_ratio(baseline, candidate)) {
    out.ci_low = out.ci_high = out.improvement_pct;
    return out;
  }
  const std::optional<double> a = jackknife_acceleration(baseline, candidate, sb, sc);
  if (!a) return out;
  std::vector<double> reps;
  if (!ratio_replicates(baseline, candidate, opt, reps)) return out;
  const Interval ri = bca_from_replicates(reps, ratio, *a, confidence);
  out.ci_low = 100.0 * (1.0 - ri.high);
  out.ci_high = 100.0 * (1.0 - ri.low);
  return out;
}

}  // namespace quadtune::stats

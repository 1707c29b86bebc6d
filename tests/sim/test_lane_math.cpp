// The project's elementary functions (sim/lane_math.h) against libm: within an ulp or two where
// they run, libm itself where they give up, and the kernels themselves within pi/4. Their lanes'
// bits against the double path: tests/sim/test_plant_lanes.cpp.
#include <cmath>
#include <limits>
#include <random>
#include <vector>

#include <gtest/gtest.h>

#include "sim/lane_math.h"
#include "tests/support.h"

namespace quadtune {
namespace {

using test_support::same_bits;

// |a - b| in units of the last place of b (b finite and nonzero, or both zero).
double ulps(double a, double b) {
  if (a == b) return 0.0;
  const double u = std::nextafter(std::fabs(b), std::numeric_limits<double>::infinity()) - std::fabs(b);
  return std::fabs(a - b) / u;
}

constexpr double kNan = std::numeric_limits<double>::quiet_NaN();
constexpr double kInf = std::numeric_limits<double>::infinity();

TEST(LaneMath, SinCosWithinTwoUlpOfLibmOverTheReduction) {
  std::mt19937_64 gen(7);
  std::uniform_real_distribution<double> wide(-1e5, 1e5), angle(-7.0, 7.0);
  double worst_s = 0.0, worst_c = 0.0;
  for (int i = 0; i < 400000; ++i) {
    const double x = i % 4 == 0 ? wide(gen) : angle(gen);
    double s, c;
    lane_sincos(x, s, c);
    // Near a zero of sin or cos the absolute error is the measure: in ulps of 2^-10.
    const double es = std::fabs(std::sin(x)) > 0x1p-10 ? ulps(s, std::sin(x)) : ulps(0x1p-10 + (s - std::sin(x)), 0x1p-10);
    const double ec = std::fabs(std::cos(x)) > 0x1p-10 ? ulps(c, std::cos(x)) : ulps(0x1p-10 + (c - std::cos(x)), 0x1p-10);
    worst_s = std::max(worst_s, es);
    worst_c = std::max(worst_c, ec);
  }
  EXPECT_LE(worst_s, 2.0);
  EXPECT_LE(worst_c, 2.0);
  // The quadrants, at their middles and the multiples of pi/2 themselves.
  for (int n = -12; n <= 12; ++n) {
    for (const double off : {0.0, 0.3, -0.3, 0.78}) {
      const double x = n * M_PI_2 + off;
      double s, c;
      lane_sincos(x, s, c);
      EXPECT_NEAR(s, std::sin(x), 3e-16 * std::max(1.0, std::fabs(x))) << x;
      EXPECT_NEAR(c, std::cos(x), 3e-16 * std::max(1.0, std::fabs(x))) << x;
    }
  }
}

TEST(LaneMath, SinCosWithinPiOverFourAreTheKernels) {
  for (double x = -kSinCosKernelBound; x <= kSinCosKernelBound; x += 1e-3) {
    double s, c, ks, kc;
    lane_sincos(x, s, c);
    fdlibm_sincos_kernel(x, ks, kc);
    EXPECT_TRUE(same_bits(s, ks) && same_bits(c, kc)) << x;
  }
  double s, c;
  lane_sincos(-0.0, s, c);  // the kernel's x + x^3 P: +0 (libm keeps -0; no flight sees the sign)
  EXPECT_EQ(s, 0.0);
  EXPECT_EQ(c, 1.0);
}

TEST(LaneMath, SinCosBeyondTheReductionAreLibm) {
  for (const double x : {1.0000001e5, -3e7, 1e300, kInf, -kInf, kNan}) {
    double s, c;
    lane_sincos(x, s, c);
    EXPECT_TRUE(same_bits(s, std::sin(x)) && same_bits(c, std::cos(x))) << x;
  }
  double s2, c2;
  lane_sincos(2.0, s2, c2);
  EXPECT_TRUE(same_bits(lane_cos(2.0), c2));
}

TEST(LaneMath, AsinWithinOneUlpOfLibmOnEveryBranch) {
  std::mt19937_64 gen(11);
  std::uniform_real_distribution<double> unit(-1.0, 1.0);
  std::vector<double> xs = {0.0, -0.0, 1.0, -1.0, 0.5, -0.5, 0.975, -0.975, std::nextafter(0.5, 0.0),
                            std::nextafter(0.975, 0.0), 1e-300, -1e-20, 0.9999999999};
  for (int i = 0; i < 400000; ++i) xs.push_back(unit(gen));
  for (int i = 0; i < 20000; ++i) xs.push_back(std::ldexp(unit(gen), -(i % 60)));
  double worst = 0.0;
  for (const double x : xs) {
    const double a = lane_asin(x);
    worst = std::max(worst, ulps(a, std::asin(x)));
    if (x == 0.0) {
      EXPECT_TRUE(same_bits(a, x));
    }
  }
  EXPECT_LE(worst, 1.0);
  EXPECT_TRUE(std::isnan(lane_asin(kNan)));
  EXPECT_TRUE(std::isnan(lane_asin(1.0000001)));
  EXPECT_TRUE(std::isnan(lane_asin(-2.0)));
}

TEST(LaneMath, LogWithinOneUlpOfLibmAndLibmOutsideTheNormals) {
  std::mt19937_64 gen(13);
  std::uniform_real_distribution<double> unit(0.0, 1.0), expo(-1020.0, 1020.0);
  std::vector<double> xs = {1.0, 2.0, 0.5, M_SQRT2, M_SQRT1_2, std::nextafter(1.0, 0.0), std::nextafter(1.0, 2.0),
                            0x1p-1022, std::numeric_limits<double>::max(), 1.0 + 0x1p-30, 1.0 - 0x1p-30};
  for (int i = 0; i < 300000; ++i) xs.push_back(unit(gen) + 0x1p-60);  // the polar method's s in (0, 1)
  for (int i = 0; i < 100000; ++i) xs.push_back(std::exp2(expo(gen)));
  for (int i = 0; i < 50000; ++i) xs.push_back(1.0 + (unit(gen) - 0.5) * 1e-6);
  double worst = 0.0;
  for (const double x : xs) worst = std::max(worst, ulps(lane_log(x), std::log(x)));
  EXPECT_LE(worst, 1.0);
  EXPECT_TRUE(same_bits(lane_log(1.0), 0.0));
  for (const double x : {0.0, -0.0, -1.0, 1e-310, kInf, -kInf, kNan}) {
    const double y = lane_log(x), ref = std::log(x);
    EXPECT_TRUE(same_bits(y, ref) || (std::isnan(y) && std::isnan(ref))) << x;
  }
}

}  // namespace
}  // namespace quadtune

// Tests for sim/fel.h: feedback-error learning, paper eq. (29)-(39).
#include "sim/fel.h"

#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <limits>
#include <numbers>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

#include "sim/simulator.h"

namespace quadtune {
namespace {

using X = std::array<double, 3>;

// ---------------------------------------------------------------------------------------------
// A literal, unoptimised implementation of eq. (30), (33), (35), (37) used as the reference for
// FelNetwork::step: array-of-structs storage, std::tanh, sequential sums, and a full second
// forward pass after the update.
struct NaiveNet {
  int h = 0;
  double s = 1.0;
  std::vector<X> w1;
  std::vector<double> b1, w2;
  double b2 = 0.0;

  explicit NaiveNet(const FelWeights& w, double scale)
      : h(w.hidden), s(scale), w1(w.hidden), b1(w.b1), w2(w.w2), b2(w.b2) {
    for (int i = 0; i < h; ++i) w1[i] = {w.w1[3 * i], w.w1[3 * i + 1], w.w1[3 * i + 2]};
  }
  double output(const X& x) const {
    double net2 = b2;
    for (int i = 0; i < h; ++i)
      net2 += w2[i] * std::tanh(w1[i][0] * x[0] + w1[i][1] * x[1] + w1[i][2] * x[2] + b1[i]);
    return s * net2;
  }
  double step(const X& x, double e, double eta) {
    std::vector<double> o(h);
    for (int i = 0; i < h; ++i) o[i] = std::tanh(w1[i][0] * x[0] + w1[i][1] * x[1] + w1[i][2] * x[2] + b1[i]);
    const double g = -e * s;  // dE/dnet2
    // The normalised step: eta / K, K = |dy/dW|^2 summed entry by entry.
    double k = s * s;  // b2
    for (int i = 0; i < h; ++i) {
      const double d = s * w2[i] * (1.0 - o[i] * o[i]);
      k += s * o[i] * s * o[i] + d * d * (x[0] * x[0] + x[1] * x[1] + x[2] * x[2] + 1.0);
    }
    eta /= k;
    for (int i = 0; i < h; ++i) {
      const double d = g * w2[i] * (1.0 - o[i] * o[i]);  // dE/dnet1_i, eq. (35)
      for (int j = 0; j < 3; ++j) w1[i][j] -= eta * d * x[j];
      b1[i] -= eta * d;
      w2[i] -= eta * g * o[i];  // eq. (33), (37)
    }
    b2 -= eta * g;
    return output(x);
  }
  FelWeights weights() const {
    FelWeights w;
    w.hidden = h;
    for (int i = 0; i < h; ++i) w.w1.insert(w.w1.end(), w1[i].begin(), w1[i].end());
    w.b1 = b1;
    w.w2 = w2;
    w.b2 = b2;
    return w;
  }
};

double max_abs(const std::vector<double>& a) {
  double m = 0.0;
  for (double v : a) m = std::max(m, std::fabs(v));
  return m;
}

std::vector<double> flatten(const FelWeights& w) {
  std::vector<double> v = w.w1;
  v.insert(v.end(), w.b1.begin(), w.b1.end());
  v.insert(v.end(), w.w2.begin(), w.w2.end());
  v.push_back(w.b2);
  return v;
}

FelWeights unflatten(const std::vector<double>& v, int h) {
  FelWeights w;
  w.hidden = h;
  w.w1.assign(v.begin(), v.begin() + 3 * h);
  w.b1.assign(v.begin() + 3 * h, v.begin() + 4 * h);
  w.w2.assign(v.begin() + 4 * h, v.begin() + 5 * h);
  w.b2 = v[5 * h];
  return w;
}

// ---------------------------------------------------------------------------------------------
// (a) Gradients (33), (35) and the bias gradients against central differences of
// E(W) = (tau - u_nn(W))^2 / 2 with tau = u_fb + u_nn(W0) held fixed.
TEST(FelNetwork, GradientMatchesCentralDifferences) {
  const int h = 100;
  Rng rng(12345);
  const double s = 0.25;  // != 1 so that the chain-rule factor s is exercised
  FelNetwork net(h, s, 1.0, 1.0, rng, /*use_fast_tanh=*/false);
  const X x = {rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(-1, 1)};
  const double u_fb = 0.3;
  const double tau = u_fb + net.output(x);

  FelGradient g;
  net.gradient(x, u_fb, g);
  const std::vector<double> analytic = [&] {
    std::vector<double> v = g.w1;
    v.insert(v.end(), g.b1.begin(), g.b1.end());
    v.insert(v.end(), g.w2.begin(), g.w2.end());
    v.push_back(g.b2);
    return v;
  }();

  const std::vector<double> w0 = flatten(net.weights());
  ASSERT_EQ(analytic.size(), w0.size());
  FelNetwork probe = net;
  auto energy = [&](const std::vector<double>& w) {
    probe.set_weights(unflatten(w, h));
    const double e = tau - probe.output(x);
    return 0.5 * e * e;
  };
  const double delta = 1e-5;
  int checked_relative = 0;
  for (std::size_t p = 0; p < w0.size(); ++p) {
    std::vector<double> wp = w0, wm = w0;
    wp[p] += delta;
    wm[p] -= delta;
    const double fd = (energy(wp) - energy(wm)) / (2.0 * delta);
    // 1e-6 relative; the 1e-11 floor is the finite-difference noise (eps E / delta ~ 1e-12) for
    // saturated units whose gradient is essentially zero.
    EXPECT_NEAR(analytic[p], fd, 1e-6 * std::fabs(fd) + 1e-11) << "parameter " << p;
    if (std::fabs(fd) > 1e-4) ++checked_relative;
  }
  EXPECT_GT(checked_relative, 300);  // most of the 501 parameters are tested at 1e-6 relative
}

TEST(FelNetwork, GradientSignAndScaleByHand) {
  // dE/db2 = -s u_fb; dE/dW2_i = -s u_fb o1_i (eq. 33): checks sign and the factor s.
  Rng rng(3);
  FelNetwork net(4, 0.5, 1.0, 1.0, rng, false);
  FelGradient g;
  net.gradient({0.1, 0.2, 0.3}, 2.0, g);
  EXPECT_DOUBLE_EQ(g.b2, -1.0);
  const FelWeights w = net.weights();
  for (int i = 0; i < 4; ++i) {
    const double o = std::tanh(w.w1[3 * i] * 0.1 + w.w1[3 * i + 1] * 0.2 + w.w1[3 * i + 2] * 0.3 + w.b1[i]);
    EXPECT_DOUBLE_EQ(g.w2[i], -1.0 * o);
  }
}

// ---------------------------------------------------------------------------------------------
// (b) One step() on a 3-2-1 network, worked by hand (mpmath, 40 digits):
//   s = 0.5, eta = 0.1, e = 0.2, x = (0.5, 0.25, -0.5), |x|^2 + 1 = 1.5625
//   W1 = [[0, 0, 0], [0.5, 1, 0.25]], b1 = (0, 0.175), W2 = (0.8, -0.4), b2 = 0.3
//   g = dE/dnet2 = -e s = -0.1
//   net1 = (0, 0.25 + 0.25 - 0.125 + 0.175) = (0, 0.55),  o1 = (0, tanh 0.55) = (0,
//   0.500520211190235208419953684824) K = s^2 (1 + sum o1^2 + 1.5625 sum (W2 (1 - o1^2))^2) = 0.25
//   * 2.39095036885652714775941772469
//     = 0.597737592214131786939854431171,  eta_k = eta / K = 0.167297491913769895713617096946
//   (37) with eta_k: W2' = (0.8, -0.391626422401572322474962084270), b2' = 0.316729749191376989571361709695
//         W1' row 0 = (0.00669189967655079582854468387786, 0.00334594983827539791427234193893,
//         -0.00669189967655079582854468387786) b1'_0 = 0.0133837993531015916570893677557 W1' row 1 =
//         (0.497492279127321170826273554029, 0.998746139563660585413136777014,
//         0.252507720872678829173726445971) b1'_1 = 0.169984558254642341652547108058
//   y = s (W2' tanh(W1' x + b1') + b2') = 0.0698746530778249680973756679687
//   (y before the step: 0.0498959577619529583160092630352; the change 0.01998 ~ eta e = 0.02.)
TEST(FelNetwork, OneStepMatchesHandComputation) {
  Rng rng(1);
  FelNetwork net(2, 0.5, 1.0, 1.0, rng, /*use_fast_tanh=*/false);
  FelWeights w;
  w.hidden = 2;
  w.w1 = {0.0, 0.0, 0.0, 0.5, 1.0, 0.25};
  w.b1 = {0.0, 0.175};
  w.w2 = {0.8, -0.4};
  w.b2 = 0.3;
  net.set_weights(w);
  const double y0 = net.output({0.5, 0.25, -0.5});
  EXPECT_NEAR(net.kernel({0.5, 0.25, -0.5}), 0.597737592214131786939854431171, 1e-15);
  const double u = net.step({0.5, 0.25, -0.5}, 0.2, 0.1);
  EXPECT_NEAR(net.last_kernel(), 0.597737592214131786939854431171, 1e-15);
  const FelWeights n = net.weights();
  const double tol = 1e-15;
  EXPECT_NEAR(n.w2[0], 0.8, tol);
  EXPECT_NEAR(n.w2[1], -0.391626422401572322474962084270, tol);
  EXPECT_NEAR(n.b2, 0.316729749191376989571361709695, tol);
  EXPECT_NEAR(n.w1[0], 0.00669189967655079582854468387786, tol);
  EXPECT_NEAR(n.w1[1], 0.00334594983827539791427234193893, tol);
  EXPECT_NEAR(n.w1[2], -0.00669189967655079582854468387786, tol);
  EXPECT_NEAR(n.b1[0], 0.0133837993531015916570893677557, tol);
  EXPECT_NEAR(n.w1[3], 0.497492279127321170826273554029, tol);
  EXPECT_NEAR(n.w1[4], 0.998746139563660585413136777014, tol);
  EXPECT_NEAR(n.w1[5], 0.252507720872678829173726445971, tol);
  EXPECT_NEAR(n.b1[1], 0.169984558254642341652547108058, tol);
  EXPECT_NEAR(u, 0.0698746530778249680973756679687, tol);
  EXPECT_NEAR(y0, 0.0498959577619529583160092630352, tol);
  // The same with fast_tanh: differs only by the tanh error.
  FelNetwork fast(2, 0.5, 1.0, 1.0, rng, /*use_fast_tanh=*/true);
  fast.set_weights(w);
  EXPECT_NEAR(fast.step({0.5, 0.25, -0.5}, 0.2, 0.1), 0.0698746530778249680973756679687, 1e-15);
}

// The normalised step means what eta says: to first order the output at the current input moves
// by eta e per step, whatever the output scale s, the hidden size or the weights (sim/fel.h).
TEST(FelNetwork, NormalisedStepMovesOutputByEtaTimesSignal) {
  // s = 1e-4 with H = 5 is 4.6 % off: the weights move by ~eta e / s = 3, beyond first order.
  for (double s : {1e-2, 0.1, 1.0}) {
    for (int hidden : {5, 100}) {
      Rng rng(17);
      FelNetwork net(hidden, s, 1.0, 1.0, rng, false);
      const X x = {0.05, 0.051, 0.052};
      const double e = 0.3, eta = 1e-3;
      const double y0 = net.output(x);
      const double y1 = net.step(x, e, eta);
      // Second-order remainder: the step through tanh is O(eta^2); 1 % of eta e is far above it.
      EXPECT_NEAR((y1 - y0) / (eta * e), 1.0, 1e-2) << "s=" << s << " H=" << hidden;
      // And K is the squared norm of dy/dW (the gradient of E for e = 1, sign aside).
      FelNetwork probe = net;
      FelGradient g;
      probe.gradient(x, 1.0, g);
      double k = g.b2 * g.b2;
      for (double v : g.w1) k += v * v;
      for (double v : g.b1) k += v * v;
      for (double v : g.w2) k += v * v;
      EXPECT_NEAR(probe.kernel(x), k, 1e-12 * k);
    }
  }
}

// ---------------------------------------------------------------------------------------------
// (c) fast_tanh error bound stated in the header.
TEST(FastTanh, ErrorBoundOnDenseGrid) {
  const int n = 2'000'001;
  double max_abs_err = 0.0, max_rel_err = 0.0;
  for (int i = 0; i < n; ++i) {
    const double x = -20.0 + 40.0 * i / (n - 1);
    const double t = std::tanh(x), f = fast_tanh(x);
    max_abs_err = std::max(max_abs_err, std::fabs(f - t));
    if (t != 0.0) max_rel_err = std::max(max_rel_err, std::fabs(f - t) / std::fabs(t));
  }
  EXPECT_LE(max_abs_err, kFastTanhMaxAbsError);
  EXPECT_LE(max_rel_err, kFastTanhMaxRelError);
  RecordProperty("max_abs_err_grid", std::to_string(max_abs_err));
}

TEST(FastTanh, RelativeErrorOverAllMagnitudes) {
  // Log-uniform |x| from 2^-60 to 2^5 plus uniform points in the hidden units' working range.
  Rng rng(99);
  double max_abs_err = 0.0, max_rel_err = 0.0;
  for (int i = 0; i < 2'000'000; ++i) {
    const double mag = std::ldexp(rng.uniform(0.5, 1.0), static_cast<int>(rng.uniform(-60.0, 6.0)));
    const double x = (i % 2 ? mag : -mag);
    const double y = rng.uniform(-4.0, 4.0);
    for (double v : {x, y}) {
      const double t = std::tanh(v), f = fast_tanh(v);
      max_abs_err = std::max(max_abs_err, std::fabs(f - t));
      max_rel_err = std::max(max_rel_err, std::fabs(f - t) / std::fabs(t));
    }
  }
  EXPECT_LE(max_abs_err, kFastTanhMaxAbsError);
  EXPECT_LE(max_rel_err, kFastTanhMaxRelError);
}

TEST(FastTanh, SpecialValues) {
  const double inf = std::numeric_limits<double>::infinity();
  const double denorm = std::numeric_limits<double>::denorm_min();
  EXPECT_EQ(fast_tanh(0.0), 0.0);
  EXPECT_TRUE(std::signbit(fast_tanh(-0.0)));
  EXPECT_EQ(fast_tanh(denorm), denorm);
  EXPECT_EQ(fast_tanh(-denorm), -denorm);
  EXPECT_EQ(fast_tanh(1e-310), std::tanh(1e-310));
  EXPECT_EQ(fast_tanh(std::numeric_limits<double>::min()), std::numeric_limits<double>::min());
  for (double big : {19.06, 20.0, 20.5, 25.0, 1e3, 1e10, 1e300, std::numeric_limits<double>::max(), inf}) {
    EXPECT_EQ(fast_tanh(big), std::tanh(big)) << big;
    EXPECT_EQ(fast_tanh(-big), std::tanh(-big)) << big;
  }
  EXPECT_TRUE(std::isnan(fast_tanh(std::numeric_limits<double>::quiet_NaN())));
  // Odd symmetry bit for bit.
  Rng rng(5);
  for (int i = 0; i < 10000; ++i) {
    const double x = rng.uniform(-25.0, 25.0);
    EXPECT_EQ(fast_tanh(-x), -fast_tanh(x));
  }
}

// ---------------------------------------------------------------------------------------------
// (d) The one-pass step() (rank-one shortcut for the second forward pass, SoA storage, blocked
// sum) against the naive reference over a 6000-step run with weights that move substantially.
// The learning rate sets the size of the per-step shift of net1 and so which path the second
// forward pass takes in fast mode: eta = 0.5 mixes the tanh-addition formula (shifts <= 2^-10)
// with a fresh tanh, 0.01 uses the addition formula, 1e-5 the quadratic Taylor step (<= 2^-20).
void RunFastVsNaive(bool use_fast_tanh, double eta = 0.5, double min_weight_change = 1e-2) {
  const int h = 100, steps = 6000;
  const double s = 0.1;
  Rng rng(2024);
  FelNetwork net(h, s, 1.0, 1.0, rng, use_fast_tanh);
  NaiveNet ref(net.weights(), s);
  const std::vector<double> w_init = flatten(net.weights());
  Rng sig(77);
  double max_diff = 0.0, max_u = 0.0, max_self = 0.0;
  for (int k = 0; k < steps; ++k) {
    const double t = 0.01 * k;
    auto r = [](double tt) {
      return 0.3 * std::sin(2.0 * std::numbers::pi * tt / 3.0) + 0.1 * std::sin(5.0 * tt);
    };
    const X x = {r(t), r(t + 0.01), r(t + 0.02)};
    const double u_fb = 0.02 * std::sin(1.3 * t) + 0.01 * sig.normal();
    const double a = net.step(x, u_fb, eta);
    const double b = ref.step(x, u_fb, eta);
    max_diff = std::max(max_diff, std::fabs(a - b));
    max_u = std::max(max_u, std::fabs(b));
    // The returned value is the output of the updated network at the same x.
    max_self = std::max(max_self, std::fabs(a - net.output(x)));
  }
  const std::vector<double> wa = flatten(net.weights()), wb = flatten(ref.weights());
  double max_w_diff = 0.0, max_w_change = 0.0;
  for (std::size_t i = 0; i < wa.size(); ++i) {
    max_w_diff = std::max(max_w_diff, std::fabs(wa[i] - wb[i]));
    max_w_change = std::max(max_w_change, std::fabs(wb[i] - w_init[i]));
  }
  EXPECT_GT(max_w_change, min_weight_change);  // the run does train the network
  EXPECT_LE(max_diff, 1e-12 * max_u) << "max |u_fast - u_naive| = " << max_diff << ", max |u| = " << max_u;
  EXPECT_LE(max_w_diff, 1e-12 * max_abs(wb)) << "max weight difference " << max_w_diff;
  EXPECT_LE(max_self, 1e-12 * max_u);
}

TEST(FelNetwork, OnePassStepMatchesNaiveReferenceStdTanh) { RunFastVsNaive(false); }
TEST(FelNetwork, OnePassStepMatchesNaiveReferenceFastTanh) { RunFastVsNaive(true); }
TEST(FelNetwork, OnePassStepMatchesNaiveReferenceSmallShifts) { RunFastVsNaive(true, 0.01, 1e-4); }
TEST(FelNetwork, OnePassStepMatchesNaiveReferenceTinyShifts) { RunFastVsNaive(true, 1e-5, 1e-7); }

// The library's tanh loop may run as an AVX2 clone; it must give the bits of the inline scalar
// fast_tanh (no FMA, same operations), and output() must sum in the documented order.
TEST(FelNetwork, OutputBitIdenticalToScalarFormula) {
  const int h = 100;
  Rng rng(6);
  for (bool fast : {true, false}) {
    FelNetwork net(h, 0.3, 1.0, 1.0, rng, fast);
    const FelWeights w = net.weights();
    const X x = {0.7, -0.4, 0.2};
    // net_i = W1_i0 x0 + (W1_i1 x1 + (W1_i2 x2 + b_i)) in fused multiply-adds; eight partial sums
    // of W2_i o_i by i mod 8, added in a fixed tree (sim/fel.cpp).
    double lane[8] = {};
    for (int i = 0; i < h; ++i) {
      const double n = std::fma(w.w1[3 * i], x[0], std::fma(w.w1[3 * i + 1], x[1], std::fma(w.w1[3 * i + 2], x[2], w.b1[i])));
      lane[i % 8] = std::fma(w.w2[i], fast ? fast_tanh(n) : std::tanh(n), lane[i % 8]);
    }
    const double sum = ((lane[0] + lane[1]) + (lane[2] + lane[3])) + ((lane[4] + lane[5]) + (lane[6] + lane[7]));
    const double expected = 0.3 * (sum + w.b2);
    EXPECT_EQ(net.output(x), expected) << "fast=" << fast;
  }
}

// ---------------------------------------------------------------------------------------------
TEST(FelNetwork, ConstructorDrawOrder) {
  const int h = 5;
  Rng a(42), b(42);
  FelNetwork net(h, 1e-3, 0.7, 0.2, a);
  const FelWeights w = net.weights();
  for (int i = 0; i < h; ++i) {
    for (int j = 0; j < 3; ++j) EXPECT_EQ(w.w1[3 * i + j], b.uniform(-0.7, 0.7));
  }
  for (int i = 0; i < h; ++i) EXPECT_EQ(w.b1[i], b.uniform(-0.7, 0.7));
  for (int i = 0; i < h; ++i) EXPECT_EQ(w.w2[i], b.uniform(-0.2, 0.2));
  EXPECT_EQ(w.b2, b.uniform(-0.2, 0.2));
  EXPECT_EQ(a.next_u64(), b.next_u64());  // nothing else was drawn
}

TEST(FelNetwork, ConstructorRejectsBadArguments) {
  Rng rng(1);
  EXPECT_THROW(FelNetwork(0, 1e-3, 1.0, 1.0, rng), std::invalid_argument);
  EXPECT_THROW(FelNetwork(10, std::nan(""), 1.0, 1.0, rng), std::invalid_argument);
  EXPECT_THROW(FelNetwork(10, 1e-3, -1.0, 1.0, rng), std::invalid_argument);
  EXPECT_THROW(FelNetwork(10, 1e-3, 1.0, std::numeric_limits<double>::infinity(), rng),
               std::invalid_argument);
}

// ---------------------------------------------------------------------------------------------
// (f) weights() / set_weights() round trip and size checks.
TEST(FelNetwork, WeightsRoundTrip) {
  Rng r1(1), r2(2);
  FelNetwork a(37, 1e-2, 1.0, 1.0, r1), b(37, 1e-2, 1.0, 1.0, r2);
  const X x = {0.1, -0.2, 0.05};
  ASSERT_NE(a.output(x), b.output(x));
  b.set_weights(a.weights());
  const FelWeights wa = a.weights(), wb = b.weights();
  EXPECT_EQ(wa.hidden, wb.hidden);
  EXPECT_EQ(wa.w1, wb.w1);
  EXPECT_EQ(wa.b1, wb.b1);
  EXPECT_EQ(wa.w2, wb.w2);
  EXPECT_EQ(wa.b2, wb.b2);
  EXPECT_EQ(a.output(x), b.output(x));
  EXPECT_EQ(a.step(x, 0.01, 0.3), b.step(x, 0.01, 0.3));
}

void ExpectThrowMentioning(FelNetwork& net, const FelWeights& w, const std::string& what) {
  try {
    net.set_weights(w);
    ADD_FAILURE() << "no exception for " << what;
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find(what), std::string::npos) << e.what();
  }
}

TEST(FelNetwork, SetWeightsRejectsMismatch) {
  Rng rng(1);
  FelNetwork net(10, 1e-3, 1.0, 1.0, rng);
  const FelWeights good = net.weights();
  FelWeights w = good;
  w.hidden = 11;
  ExpectThrowMentioning(net, w, "hidden");
  w = good;
  w.w1.pop_back();
  ExpectThrowMentioning(net, w, "w1 must have 30 entries");
  w = good;
  w.b1.push_back(0.0);
  ExpectThrowMentioning(net, w, "b1 must have 10 entries");
  w = good;
  w.w2.clear();
  ExpectThrowMentioning(net, w, "w2 must have 10 entries");
  w = good;
  w.w2[3] = std::nan("");
  ExpectThrowMentioning(net, w, "w2[3] is not finite");
  w = good;
  w.b2 = std::numeric_limits<double>::infinity();
  ExpectThrowMentioning(net, w, "b2");
  // A failed call leaves the network unchanged.
  const FelWeights after = net.weights();
  EXPECT_EQ(after.w2, good.w2);
}

// ---------------------------------------------------------------------------------------------
TEST(FelOptions, DefaultsAreValid) {
  std::string err;
  EXPECT_TRUE(FelOptions{}.IsValid(&err)) << err;
  EXPECT_EQ(FelOptions{}.hidden, 100);
}

TEST(FelOptions, MessagesNameTheField) {
  auto msg = [](const FelOptions& o) {
    std::string err;
    EXPECT_FALSE(o.IsValid(&err));
    return err;
  };
  FelOptions o;
  o.learning_rate[0] = 2.0;
  EXPECT_EQ(msg(o), "fel.learning_rate[phi] must be in [0, 1], got 2");
  o = {};
  o.learning_rate[2] = -0.1;
  EXPECT_EQ(msg(o), "fel.learning_rate[psi] must be in [0, 1], got -0.1");
  o = {};
  o.learning_rate[1] = std::nan("");
  EXPECT_NE(msg(o).find("fel.learning_rate[theta]"), std::string::npos);
  o = {};
  o.hidden = 0;
  EXPECT_NE(msg(o).find("fel.hidden"), std::string::npos);
  o = {};
  o.output_scale = 0.0;
  EXPECT_NE(msg(o).find("fel.output_scale"), std::string::npos);
  o = {};
  o.init_range = -1.0;
  EXPECT_NE(msg(o).find("fel.init_range"), std::string::npos);
  o = {};
  o.init_output_range = std::numeric_limits<double>::infinity();
  EXPECT_NE(msg(o).find("fel.init_output_range"), std::string::npos);
  o = {};
  o.learning_signal_bound = 0.0;
  EXPECT_NE(msg(o).find("fel.learning_signal_bound"), std::string::npos);
  EXPECT_TRUE(FelOptions{}.IsValid(nullptr));
}

// ---------------------------------------------------------------------------------------------
AttitudePidGains Gains(double kp, double ki, double kd) {
  AttitudePidGains g;
  for (auto& a : g) a = {kp, ki, kd};
  return g;
}

TEST(FelAttitude, RejectsInvalidConfiguration) {
  Rng rng(1);
  FelOptions o;
  o.learning_rate[1] = 1.5;
  EXPECT_THROW(FelAttitude(o, Gains(0.2, 0.05, 0.03), 0.01, rng), std::invalid_argument);
  EXPECT_THROW(FelAttitude(FelOptions{}, Gains(-0.2, 0.05, 0.03), 0.01, rng), std::invalid_argument);
  EXPECT_THROW(FelAttitude(FelOptions{}, Gains(0.2, 0.05, 0.03), 0.0, rng), std::invalid_argument);
}

TEST(FelAttitude, NetworksDrawnPhiThetaPsiFromOneStream) {
  FelOptions o;
  o.hidden = 7;
  Rng a(9), b(9);
  FelAttitude c(o, Gains(0.2, 0.05, 0.03), 0.01, a);
  const auto w = c.weights();
  for (int ax = 0; ax < 3; ++ax) {
    FelNetwork n(o.hidden, o.output_scale, o.init_range, o.init_output_range, b);
    EXPECT_EQ(w[ax].w1, n.weights().w1) << ax;
    EXPECT_EQ(w[ax].b2, n.weights().b2) << ax;
  }
}

// (e) With eta = 0 the networks are frozen: u_nn is the initial network's output, constant for a
// constant reference, and the weights do not move.
TEST(FelAttitude, ZeroLearningRateFreezesNetwork) {
  FelOptions o;
  o.learning_rate = {0.0, 0.0, 0.0};
  o.output_scale = 0.1;
  Rng a(31), b(31);
  FelAttitude c(o, Gains(0.2, 0.05, 0.03), 0.01, a);
  const auto w0 = c.weights();
  std::array<FelNetwork, 3> nets = {
      FelNetwork(o.hidden, o.output_scale, o.init_range, o.init_output_range, b),
      FelNetwork(o.hidden, o.output_scale, o.init_range, o.init_output_range, b),
      FelNetwork(o.hidden, o.output_scale, o.init_range, o.init_output_range, b)};
  // Constant reference (hover at a tilt), varying measurement so that u_pid is non-zero.
  AttitudeInput in;
  in.ref = in.ref_ahead1 = in.ref_ahead2 = {0.1, -0.05, 0.3};
  std::array<double, 3> first{};
  for (int k = 0; k < 500; ++k) {
    in.meas = {0.01 * std::sin(0.1 * k), 0.02 * std::cos(0.07 * k), 0.29 - 0.001 * k};
    const AttitudeOutput out = c.update(in);
    for (int ax = 0; ax < 3; ++ax) {
      EXPECT_NE(out.u_fb[ax], 0.0);
      if (k == 0) {
        first[ax] = out.u_nn[ax];
        EXPECT_DOUBLE_EQ(out.u_nn[ax], nets[ax].output({in.ref[ax], in.ref_ahead1[ax], in.ref_ahead2[ax]}));
      }
      EXPECT_EQ(out.u_nn[ax], first[ax]) << "k=" << k << " axis " << ax;
    }
  }
  // Time-varying reference: still the frozen initial network's output.
  for (int k = 0; k < 200; ++k) {
    for (int ax = 0; ax < 3; ++ax) {
      in.ref[ax] = 0.2 * std::sin(0.05 * k + ax);
      in.ref_ahead1[ax] = 0.2 * std::sin(0.05 * (k + 1) + ax);
      in.ref_ahead2[ax] = 0.2 * std::sin(0.05 * (k + 2) + ax);
    }
    const AttitudeOutput out = c.update(in);
    for (int ax = 0; ax < 3; ++ax) {
      EXPECT_DOUBLE_EQ(out.u_nn[ax], nets[ax].output({in.ref[ax], in.ref_ahead1[ax], in.ref_ahead2[ax]}));
    }
  }
  const auto w1 = c.weights();
  for (int ax = 0; ax < 3; ++ax) {
    EXPECT_EQ(w1[ax].w1, w0[ax].w1);
    EXPECT_EQ(w1[ax].w2, w0[ax].w2);
    EXPECT_EQ(w1[ax].b2, w0[ax].b2);
  }
}

TEST(FelAttitude, OutputIsPidPlusUpdatedNetwork) {
  // u_fb is the plain PID (eq. 38); u_nn is the network output after the update with that u_pid.
  FelOptions o;
  o.output_scale = 0.05;
  o.learning_rate = {0.3, 0.2, 0.1};
  const AttitudePidGains g = Gains(0.2, 0.05, 0.03);
  Rng a(8), b(8);
  FelAttitude c(o, g, 0.01, a);
  std::array<FelNetwork, 3> nets = {
      FelNetwork(o.hidden, o.output_scale, o.init_range, o.init_output_range, b),
      FelNetwork(o.hidden, o.output_scale, o.init_range, o.init_output_range, b),
      FelNetwork(o.hidden, o.output_scale, o.init_range, o.init_output_range, b)};
  PidAttitude pid(g, 0.01);
  for (int k = 0; k < 300; ++k) {
    AttitudeInput in;
    for (int ax = 0; ax < 3; ++ax) {
      in.ref[ax] = 0.1 * std::sin(0.03 * k);
      in.ref_ahead1[ax] = 0.1 * std::sin(0.03 * (k + 1));
      in.ref_ahead2[ax] = 0.1 * std::sin(0.03 * (k + 2));
      in.meas[ax] = 0.08 * std::sin(0.03 * k - 0.2 * ax);
    }
    const AttitudeOutput out = c.update(in);
    const AttitudeOutput p = pid.update(in);
    for (int ax = 0; ax < 3; ++ax) {
      EXPECT_EQ(out.u_fb[ax], p.u_fb[ax]);
      const double u =
          nets[ax].step({in.ref[ax], in.ref_ahead1[ax], in.ref_ahead2[ax]}, p.u_fb[ax], o.learning_rate[ax]);
      EXPECT_EQ(out.u_nn[ax], u);
    }
  }
}

TEST(FelAttitude, LearningSignalBoundClipsTrainingOnly) {
  FelOptions o;
  o.output_scale = 0.05;
  o.learning_signal_bound = 1e-3;
  const AttitudePidGains g = Gains(0.2, 0.05, 0.03);
  Rng a(8), b(8);
  FelAttitude c(o, g, 0.01, a);
  FelNetwork n0(o.hidden, o.output_scale, o.init_range, o.init_output_range, b);
  AttitudeInput in;
  in.ref = in.ref_ahead1 = in.ref_ahead2 = {0.2, 0.2, 0.2};
  const AttitudeOutput out = c.update(in);  // e = 0.2 rad: u_pid = 0.2 * 0.2 + 0.05 * 0.01 * 0.2
  EXPECT_DOUBLE_EQ(out.u_fb[0], 0.2 * 0.2 + 0.05 * 0.01 * 0.2);
  EXPECT_EQ(out.u_nn[0], n0.step({0.2, 0.2, 0.2}, 1e-3, o.learning_rate[0]));
}

TEST(FelAttitude, SetWeightsRoundTripAndAtomicFailure) {
  FelOptions o;
  o.hidden = 12;
  Rng a(1), b(2);
  FelAttitude c1(o, Gains(0.2, 0.05, 0.03), 0.01, a), c2(o, Gains(0.2, 0.05, 0.03), 0.01, b);
  c2.set_weights(c1.weights());
  for (int ax = 0; ax < 3; ++ax) EXPECT_EQ(c2.weights()[ax].w1, c1.weights()[ax].w1);
  auto bad = c1.weights();
  bad[2].b1.resize(3);
  Rng r3(3);
  FelAttitude c3(o, Gains(0.2, 0.05, 0.03), 0.01, r3);
  const auto before = c3.weights();
  try {
    c3.set_weights(bad);
    ADD_FAILURE() << "no exception";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("[psi]"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("b1 must have 12 entries"), std::string::npos) << e.what();
  }
  EXPECT_EQ(c3.weights()[0].w1, before[0].w1);  // phi untouched although its weights were valid
}

// ---------------------------------------------------------------------------------------------
// (g) Learning takes over from the PID. Plant per axis: I alpha'' = tau, I = 2.237568e-3 kg m^2
// (AR.Drone Ixx), exact zero-order-hold discretisation with h = 0.01 s, no noise, reference
// alpha_r(t) = 0.1 sin(2 pi t / 2) rad repeated for 120 s (60 periods). PID kp = 0.2, ki = 0.05,
// kd = 0.03. FEL hyperparameters (first found by a sweep over output_scale, eta and
// init_output_range with the earlier, unnormalised step; eta re-set for the normalised step of
// sim/fel.h so that the adaptation is about as fast as the sweep's choice, whose eta K was ~0.04):
//   output_scale = 0.1, eta = 0.04 (u_nn at the current input absorbs 4 % of u_pid per step),
//   init_output_range = 0 (W2 = b2 = 0: the network starts silent; W1, b1 are the paper's +-1).
//   u_max = 1 N m (FelAttitude's default normalisation). Measured (seed 7, axis 0): share
//   0.54 -> 0.86 -> 0.93 (first, middle, last period), RMS u_pid 2.2e-3 -> 1.7e-4 N m (PID alone:
//   1.7e-3), RMS error 6.2e-3 -> 8.0e-4 rad (PID alone 8.0e-3).
// With the paper's +-1 output initialisation the network starts with a torque bias that the PID
// has to cancel, so RMS(u_nn)/RMS(tau) starts above 1 and falls.
constexpr double kI = 2.237568e-3;  // kg m^2
constexpr double kH = 0.01;         // s

// Spectral radius of the PID + discretised double integrator loop (state alpha, omega,
// sum_{j<k} e_j, e_{k-1}; reference 0): < 1 means the feedback loop alone is stable.
double PidLoopSpectralRadius(double kp, double ki, double kd) {
  // u_k = -(kp + ki h + kd / h) alpha_k + ki h S_{k-1} - (kd / h) e_{k-1},  e_k = -alpha_k
  const double ka = kp + ki * kH + kd / kH;
  const Eigen::RowVector4d du(-ka, 0.0, ki * kH, -kd / kH);  // u_k as a function of the state
  Eigen::Matrix4d a = Eigen::Matrix4d::Zero();
  a.row(0) = Eigen::RowVector4d(1.0, kH, 0.0, 0.0) + 0.5 * kH * kH / kI * du;
  a.row(1) = Eigen::RowVector4d(0.0, 1.0, 0.0, 0.0) + kH / kI * du;
  a.row(2) = Eigen::RowVector4d(-1.0, 0.0, 1.0, 0.0);  // S_k = S_{k-1} + e_k
  a.row(3) = Eigen::RowVector4d(-1.0, 0.0, 0.0, 0.0);  // e_k
  return a.eigenvalues().cwiseAbs().maxCoeff();
}

struct PeriodStats {
  std::vector<double> rms_pid, rms_nn, rms_tau, rms_err;
};

PeriodStats RunPeriodicTracking(const FelOptions& o, std::uint64_t seed, int axis) {
  const int per = 200, periods = 60;
  Rng rng(seed);
  FelAttitude c(o, Gains(0.2, 0.05, 0.03), kH, rng);
  std::array<double, 3> alpha{}, omega{};
  PeriodStats st;
  auto ref = [](int k) { return 0.1 * std::sin(2.0 * std::numbers::pi * k * kH / 2.0); };
  double sp = 0, sn = 0, stau = 0, se = 0;
  for (int k = 0; k < per * periods; ++k) {
    AttitudeInput in;
    in.t = k * kH;
    for (int ax = 0; ax < 3; ++ax) {
      in.ref[ax] = ref(k);
      in.ref_ahead1[ax] = ref(k + 1);
      in.ref_ahead2[ax] = ref(k + 2);
      in.meas[ax] = alpha[ax];
    }
    const AttitudeOutput out = c.update(in);
    const double tau = out.u_fb[axis] + out.u_nn[axis];
    sp += out.u_fb[axis] * out.u_fb[axis];
    sn += out.u_nn[axis] * out.u_nn[axis];
    stau += tau * tau;
    se += (in.ref[axis] - alpha[axis]) * (in.ref[axis] - alpha[axis]);
    for (int ax = 0; ax < 3; ++ax) {  // exact ZOH step of I alpha'' = tau
      const double acc = (out.u_fb[ax] + out.u_nn[ax]) / kI;
      alpha[ax] += kH * omega[ax] + 0.5 * kH * kH * acc;
      omega[ax] += kH * acc;
    }
    if ((k + 1) % per == 0) {
      st.rms_pid.push_back(std::sqrt(sp / per));
      st.rms_nn.push_back(std::sqrt(sn / per));
      st.rms_tau.push_back(std::sqrt(stau / per));
      st.rms_err.push_back(std::sqrt(se / per));
      sp = sn = stau = se = 0;
    }
  }
  return st;
}

TEST(FelAttitude, PidGainsOfShareTestAreStable) {
  const double rho = PidLoopSpectralRadius(0.2, 0.05, 0.03);
  EXPECT_LT(rho, 0.999);
  EXPECT_GT(PidLoopSpectralRadius(0.2, 0.05, 0.0), 1.0);  // the check can fail: no damping, unstable
}

TEST(FelAttitude, NetworkShareGrowsOnPeriodicReference) {
  FelOptions o;
  o.output_scale = 0.1;
  o.learning_rate = {0.04, 0.04, 0.04};
  o.init_output_range = 0.0;
  FelOptions frozen = o;
  frozen.learning_rate = {0.0, 0.0, 0.0};  // PID only (the silent network stays at 0)
  for (int axis = 0; axis < 3; ++axis) {
    const PeriodStats s = RunPeriodicTracking(o, 7, axis);
    const PeriodStats pid = RunPeriodicTracking(frozen, 7, axis);
    const std::size_t first = 0, mid = s.rms_pid.size() / 2, last = s.rms_pid.size() - 1;
    auto share = [&](std::size_t p) { return s.rms_nn[p] / s.rms_tau[p]; };
    SCOPED_TRACE("axis " + std::to_string(axis));
    // The network takes over the torque...
    EXPECT_LT(share(first), share(mid));
    EXPECT_LT(share(mid), share(last));
    EXPECT_GT(share(last), 0.85);
    EXPECT_LT(share(first), 0.6);
    // ...the feedback command shrinks, well below what the PID alone needs...
    EXPECT_GT(s.rms_pid[first], s.rms_pid[mid]);
    EXPECT_GT(s.rms_pid[mid], s.rms_pid[last]);
    EXPECT_LT(s.rms_pid[last], 0.2 * pid.rms_pid[last]);
    // ...and tracking improves.
    EXPECT_LT(s.rms_err[last], 0.2 * pid.rms_err[last]);
    // Share grows period by period after the first (a few 1e-3 wiggles allowed).
    for (std::size_t p = 2; p <= last; ++p) EXPECT_GT(share(p), share(p - 1) - 2e-3) << "period " << p;
    RecordProperty("share_first_axis" + std::to_string(axis), std::to_string(share(first)));
    RecordProperty("share_last_axis" + std::to_string(axis), std::to_string(share(last)));
  }
}

// ---------------------------------------------------------------------------------------------
// (h) FEL learns what a fixed PID cannot represent, in the closed loop of sim/simulator.h: a
// noise-free periodic flight, model error in the attitude loop, repeated flights with the weights
// carried over (ControllerConfig::fel_initial_weights, what `--init-weights` sets).
//
// Flight: a circle, R = 1 m, w = 1 rad/s (period 6.28 s; tilt reference amplitude R w^2 / g =
// 0.10 rad) at z = 2 m, yaw 0.2 sin(w t), two periods per flight, starting on the reference
// (position, velocity, yaw and the feedforward roll and pitch, so that no start-up transient
// recurs that a function of the reference could not learn). No noise, no disturbances, no weight
// change. Backstepping gains: those experiments/conical.toml ships.
// Model error: actuators.time_constant = 0.05 s on T and the torques, delay_steps = 1, and the plant's
// Ix, Iy, Iz twice the values the PID was designed for.
// PID (also FEL's feedback part): pole placement on the NOMINAL plant per axis, kp = I wn^2,
// kd = 2 zeta wn I, ki = 0.1 wn kp with wn = 4 rad/s, zeta = 1.5. The PID has to survive the model
// error (a feedforward learner cannot stabilise a loop): with zeta = 1 the same design reaches an
// attitude RMSE of 0.16 rad under this error (measured), with zeta = 1.5 it stays stable.
// Measured attitude RMSE of this PID (pooled over phi, theta, psi): nominal plant 0.0061 rad;
// 2x inertia only 0.0127; torque lag + delay only 0.0063; the error here 0.0133 (phi 0.0109,
// theta 0.0081, psi 0.0186): the inertia error is what costs the PID.
// FEL: the paper's network (H = 100, W1, b1 uniform +-1) in normalised units with output_scale 1
// (no scale: the literal network, sim/fel.h), W2 = b2 = 0 (it starts silent: flight 1 starts as
// the PID), eta = 0.003 on every axis: u_nn at the current input absorbs 0.3 % of u_pid per step,
// an adaptation rate eta / h = 0.3 /s, a decade below the slowest closed-loop pole of the nominal
// design (wn (zeta - sqrt(zeta^2 - 1)) = 2.1 rad/s), the usual separation for an adaptive law.
// Measured (20 flights): pooled RMSE 0.0134 -> 0.0127 -> ... -> 0.0087 (flight 10) -> 0.0071
// (flight 20, 0.54x the PID), u_nn share 0.14 -> 0.33 -> 0.45, no torque saturation. Roll starts
// worse than the PID (0.0140 vs 0.0109: its reference comes from the position loop, which answers
// the network's own action, so the "reference" is not exogenous as FEL assumes) and ends below it
// (0.0098); pitch 0.0077 -> 0.0044 (PID 0.0081), yaw 0.0167 -> 0.0061 (PID 0.0186).
// eta = 0.01 (1 /s, only 2x below that pole) destabilises roll (0.13 rad in flight 1, 0.04 after
// 10); eta = 0.001 learns steadily but reaches share 0.19 only after 10 flights.
namespace learning {

struct Flight {
  bool ok = false;
  std::array<double, 3> rmse{};  // phi, theta, psi (rad)
  double att_rmse = 0.0;         // sqrt of the mean of the three squared RMSEs (rad)
  double share = 0.0;            // RMS u_nn / RMS (u_pid + u_nn), the three axes pooled
  long torque_saturated = 0;     // steps with a torque clipped, three axes summed
};

class ShareSink final : public StepSink {
 public:
  void record(const StepRecord& r, std::span<const double>) override {
    for (int a = 0; a < 3; ++a) {
      nn += r.attitude.u_nn[a] * r.attitude.u_nn[a];
      const double tau = r.attitude.u_fb[a] + r.attitude.u_nn[a];
      tot += tau * tau;
    }
  }
  double nn = 0.0, tot = 0.0;
};

Scenario CircleWithModelError(ControllerKind kind) {
  Scenario s;
  s.name = "fel-learning";
  s.duration_s = 4.0 * std::numbers::pi;  // two periods
  s.trajectory_spec.type = TrajectoryType::kSpiral;
  SpiralParams& c = s.trajectory_spec.spiral;
  c.radius = 1.0;
  c.omega = 1.0;
  c.climb_rate = 0.0;
  c.z0 = 2.0;
  c.yaw_amplitude = 0.2;
  c.yaw_omega = 1.0;
  s.trajectory = make_trajectory(s.trajectory_spec);
  const ReferencePoint r0 = s.trajectory->at(0.0);
  s.initial_state.setZero();
  for (int i = 0; i < 3; ++i) {
    s.initial_state[kX + i] = r0.pos[i];
    s.initial_state[kVx + i] = r0.vel[i];
  }
  s.initial_state[kPsi] = r0.psi;
  feedforward_attitude(r0, s.plant.g, s.initial_state[kPhi], s.initial_state[kTheta]);
  s.noise.enabled = false;
  s.disturbances_enabled = false;
  s.weight_change.enabled = false;
  s.position_gains = {0.11638086342156205, 5.566615996249942, 0.10517587474004722,
                      8.99869002126753,    49.99999999999999, 0.16318663142518375};
  const double wn = 4.0, zeta = 1.5;
  const double I_nominal[3] = {s.plant.Ix, s.plant.Iy, s.plant.Iz};
  for (int a = 0; a < 3; ++a) {
    const double kp = I_nominal[a] * wn * wn;
    s.controller.pid[a] = {kp, 0.1 * wn * kp, 2.0 * zeta * wn * I_nominal[a]};
  }
  s.actuators.time_constant_s = {0.05, 0.05, 0.05, 0.05};
  s.actuators.delay_steps = 1;
  s.plant.Ix *= 2.0;
  s.plant.Iy *= 2.0;
  s.plant.Iz *= 2.0;
  s.controller.kind = kind;
  FelOptions& o = s.controller.fel;
  o.hidden = 100;
  o.init_range = 1.0;
  o.init_output_range = 0.0;
  o.output_scale = 1.0;
  o.learning_rate = {0.003, 0.003, 0.003};
  return s;
}

// One flight; with `weights`, starts from them (if set) and leaves the final weights there.
Flight Fly(const Scenario& s, std::optional<std::array<FelWeights, 3>>* weights) {
  Scenario sc = s;
  if (weights && *weights) sc.controller.fel_initial_weights = *weights;
  ShareSink sink;
  const RunResult r = simulate(sc, &sink);
  Flight f;
  f.ok = r.status == RunStatus::kOk;
  if (!f.ok) return f;
  double ss = 0.0;
  for (int a = 0; a < 3; ++a) {
    f.rmse[a] = r.metrics.channel[kChPhi + a][0];  // metric 0: RMSE
    ss += f.rmse[a] * f.rmse[a];
  }
  f.att_rmse = std::sqrt(ss / 3.0);
  f.share = std::sqrt(sink.nn / sink.tot);
  for (long n : r.saturation.torque) f.torque_saturated += n;
  if (weights) *weights = r.fel_final_weights;
  return f;
}

}  // namespace learning

TEST(FelClosedLoop, LearnsOverRepeatedFlightsWithActuatorLagAndInertiaError) {
  using namespace learning;
  const Flight pid = Fly(CircleWithModelError(ControllerKind::kPid), nullptr);
  ASSERT_TRUE(pid.ok);
  const Scenario fel = CircleWithModelError(ControllerKind::kFel);
  std::optional<std::array<FelWeights, 3>> w;
  std::vector<Flight> f;
  for (int i = 0; i < 20; ++i) {
    f.push_back(Fly(fel, &w));
    ASSERT_TRUE(f.back().ok) << "flight " << i + 1;
    EXPECT_EQ(f.back().torque_saturated, 0) << "flight " << i + 1;
    RecordProperty("flight" + std::to_string(i + 1) + "_att_rmse", std::to_string(f.back().att_rmse));
    RecordProperty("flight" + std::to_string(i + 1) + "_share", std::to_string(f.back().share));
  }
  RecordProperty("pid_att_rmse", std::to_string(pid.att_rmse));
  for (int a = 0; a < 3; ++a) {
    RecordProperty("pid_rmse_axis" + std::to_string(a), std::to_string(pid.rmse[a]));
    RecordProperty("first_rmse_axis" + std::to_string(a), std::to_string(f.front().rmse[a]));
    RecordProperty("last_rmse_axis" + std::to_string(a), std::to_string(f.back().rmse[a]));
  }
  // The attitude error falls flight after flight, and u_nn's share of the command grows.
  for (std::size_t i = 1; i < f.size(); ++i) {
    EXPECT_LT(f[i].att_rmse, f[i - 1].att_rmse) << "flight " << i + 1;
    EXPECT_GT(f[i].share, f[i - 1].share) << "flight " << i + 1;
  }
  // The network carries a substantial share of the command...
  EXPECT_GE(f.back().share, 0.2);
  // ...and the learned controller ends below the same PID, pooled and on every axis.
  EXPECT_LT(f.back().att_rmse, 0.75 * pid.att_rmse);
  for (int a = 0; a < 3; ++a) EXPECT_LT(f.back().rmse[a], pid.rmse[a]) << "axis " << a;
}

}  // namespace
}  // namespace quadtune

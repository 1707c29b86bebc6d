#include "sim/fel.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>

#include "sim/keys.h"

namespace quadtune {
namespace {

constexpr const char* kAxisName[3] = {"phi", "theta", "psi"};

int round_up8(int n) { return (n + 7) / 8 * 8; }

}  // namespace

bool FelOptions::IsValid(std::string* error) const {
  auto fail = [&](const std::string& msg) {
    if (error) *error = "fel." + msg;
    return false;
  };
  if (hidden < 1 || hidden > 100000)
    return fail("hidden must be in [1, 100000], got " + std::to_string(hidden));
  for (int a = 0; a < 3; ++a) {
    const double eta = learning_rate[a];
    if (!(eta >= 0.0 && eta <= 1.0)) {  // also rejects NaN
      return fail("learning_rate[" + std::string(kAxisName[a]) + "] must be in [0, 1], got " +
                  number_text(eta));
    }
  }
  if (!(std::isfinite(output_scale) && output_scale > 0.0)) {
    return fail("output_scale must be finite and > 0, got " + number_text(output_scale));
  }
  if (!(std::isfinite(init_range) && init_range >= 0.0)) {
    return fail("init_range must be finite and >= 0, got " + number_text(init_range));
  }
  if (!(std::isfinite(init_output_range) && init_output_range >= 0.0)) {
    return fail("init_output_range must be finite and >= 0, got " + number_text(init_output_range));
  }
  if (!(learning_signal_bound > 0.0)) {  // +inf (off) allowed, NaN rejected
    return fail("learning_signal_bound must be > 0 (N m; inf = off), got " +
                number_text(learning_signal_bound));
  }
  return true;
}

// ---------------------------------------------------------------------------------------------
FelNetwork::FelNetwork(int hidden, double output_scale, double init_range, double init_output_range, Rng& rng,
                       bool use_fast_tanh)
    : hidden_(hidden), stride_(0), scale_(output_scale), fast_(use_fast_tanh) {
  if (hidden < 1)
    throw std::invalid_argument("FelNetwork: hidden must be >= 1, got " + std::to_string(hidden));
  if (!std::isfinite(output_scale))
    throw std::invalid_argument("FelNetwork: output_scale must be finite, got " + number_text(output_scale));
  if (!(std::isfinite(init_range) && init_range >= 0.0)) {
    throw std::invalid_argument("FelNetwork: init_range must be finite and >= 0, got " +
                                number_text(init_range));
  }
  if (!(std::isfinite(init_output_range) && init_output_range >= 0.0)) {
    throw std::invalid_argument("FelNetwork: init_output_range must be finite and >= 0, got " +
                                number_text(init_output_range));
  }
  stride_ = round_up8(hidden);
  buf_.assign(static_cast<std::size_t>(5) * stride_, 0.0);
  scratch_.assign(static_cast<std::size_t>(stride_), 0.0);
  const double r1 = init_range, r2 = init_output_range;
  for (int i = 0; i < hidden_; ++i) {
    for (int j = 0; j < 3; ++j) w1c(j)[i] = rng.uniform(-r1, r1);
  }
  for (int i = 0; i < hidden_; ++i) b1()[i] = rng.uniform(-r1, r1);
  for (int i = 0; i < hidden_; ++i) w2()[i] = rng.uniform(-r2, r2);
  b2_ = rng.uniform(-r2, r2);
}

namespace {

// tanh over an array: the bulk of the cost of a step. On x86-64, x86-64-v4 (AVX-512) and -v3
// (AVX2 and FMA) copies of this and the other per-unit loops are selected at load time when the
// CPU has them; they vectorise 8- and 4-wide instead of 2-wide, and their multiply-adds are the
// explicit std::fma of the source (-ffp-contract=off contracts nothing else), one rounding each:
// the instruction in those copies, libm's exact software fma in the default one. So each element
// goes through the same correctly rounded IEEE operations in every copy, and the copies agree by
// construction (a process runs one copy, the CPU's, so no test here can run two side by side).
#if defined(__x86_64__) && defined(__GNUC__) && !defined(__AVX2__)
#define QUADTUNE_FEL_CLONES __attribute__((target_clones("arch=x86-64-v4", "arch=x86-64-v3", "default")))
#else
#define QUADTUNE_FEL_CLONES
#endif

QUADTUNE_FEL_CLONES void tanh_array(const double* __restrict in, double* __restrict out, int n, bool fast) {
  if (fast) {
    for (int i = 0; i < n; ++i) out[i] = fast_tanh(in[i]);
  } else {
    for (int i = 0; i < n; ++i) out[i] = std::tanh(in[i]);
  }
}

// net[i] = W1 row i . x + b1[i]
QUADTUNE_FEL_CLONES void hidden_net(const double* __restrict w0, const double* __restrict w1,
                                    const double* __restrict w2c, const double* __restrict b,
                                    double* __restrict net, int n, const std::array<double, 3>& x) {
  const double x0 = x[0], x1 = x[1], x2 = x[2];
  for (int i = 0; i < n; ++i) net[i] = std::fma(w0[i], x0, std::fma(w1[i], x1, std::fma(w2c[i], x2, b[i])));
}

// The eight partial sums of a fixed-order sum, added in a fixed tree.
inline double sum8(const double (&s)[8]) { return ((s[0] + s[1]) + (s[2] + s[3])) + ((s[4] + s[5]) + (s[6] + s[7])); }

// What pass A of a step sums over the hidden units, each as eight partial sums by unit mod 8
// (n a multiple of 8, so the chains of dependent additions are n/8 long) added by sum8.
struct ForwardSums {
  double y = 0.0;      // sum_i v_i o_i: the output before s and b2
  double k = 0.0;      // K / s^2 = 1 + sum_i o_i^2 + xx1 sum_i (v_i (1 - o_i^2))^2
  double max_d = 0.0;  // max_i |v_i (1 - o_i^2)|
};

// Pass A: the forward pass with W(k), o = tanh(W1 x + b1) (stored: pass B reads it), the output
// and the kernel of the normalised step (header), and the largest |dE/dnet1| / |s g|: one read of
// the weights.
// (A template body, inlined into the per-CPU copies below: clang clones no templates.)
template <bool Fast>
[[gnu::always_inline]] inline ForwardSums forward_pass(const double* __restrict w0, const double* __restrict w1,
                                            const double* __restrict w2c, const double* __restrict b,
                                            const double* __restrict v, double* __restrict o, int n,
                                            const std::array<double, 3>& x, double xx1) {
  const double x0 = x[0], x1 = x[1], x2 = x[2];
  double sy[8] = {}, so[8] = {}, sd[8] = {}, md[8] = {};
  for (int i = 0; i < n; i += 8) {
    for (int j = 0; j < 8; ++j) {
      const int u = i + j;
      const double net = std::fma(w0[u], x0, std::fma(w1[u], x1, std::fma(w2c[u], x2, b[u])));
      const double oi = Fast ? fast_tanh(net) : std::tanh(net);
      const double d = v[u] * std::fma(-oi, oi, 1.0);
      o[u] = oi;
      sy[j] = std::fma(v[u], oi, sy[j]);
      so[j] = std::fma(oi, oi, so[j]);
      sd[j] = std::fma(d, d, sd[j]);
      md[j] = std::max(md[j], std::fabs(d));
    }
  }
  ForwardSums f;
  f.y = sum8(sy);
  f.k = 1.0 + sum8(so) + xx1 * sum8(sd);
  f.max_d = std::max(std::max(std::max(md[0], md[1]), std::max(md[2], md[3])),
                     std::max(std::max(md[4], md[5]), std::max(md[6], md[7])));
  return f;
}

// How pass B gets tanh(net1) with W(k+1) from o = tanh(net1) with W(k), net1 moving by
// delta_i = -eta_k g v_i (1 - o_i^2) xx1 (the rank-one update), |delta_i| <= bound:
//  - kTaylor (bound <= 2^-20): tanh(a + d) = o + (1 - o^2) d (1 - o d) + R, |R| <= |d|^3 / 3
//    <= 3e-19 (the third derivative of tanh is at most 2 in magnitude): exact to double precision;
//  - kAddition (bound <= 2^-10): tanh(a + d) = (o + tanh d) / (1 + o tanh d), with the odd series
//    tanh d = d - d^3/3 + 2 d^5/15 - 17 d^7/315 exact to double precision (the next term,
//    62 d^9/2835, is below 2.2e-29 |d|);
//  - kFresh: a forward pass with W(k+1) (also without fast_tanh).
// Either shortcut is within a few ulp of tanh(net_new) (tests/sim/test_fel.cpp bounds the whole
// step against a naive reference).
enum class NextTanh { kTaylor, kAddition, kFresh };

// Pass B: the update (33), (35), (37) of one step, element-wise over hidden units, and for the
// shortcuts the output sum_i v_new,i tanh(net1_new,i) (eight partial sums, as pass A), one read
// and one write of the weights. For kFresh it returns 0 and the caller runs pass A anew.
template <NextTanh next>
[[gnu::always_inline]] inline double update_pass(double* __restrict w0, double* __restrict w1, double* __restrict w2c,
                                       double* __restrict b, double* __restrict v, const double* __restrict o,
                                       int n, const std::array<double, 3>& x, double g, double eta, double xx1) {
  const double x0 = x[0], x1 = x[1], x2 = x[2];
  const double eg = eta * g;
  constexpr double c3 = -1.0 / 3.0, c5 = 2.0 / 15.0, c7 = -17.0 / 315.0;
  double sy[8] = {};
  for (int i = 0; i < n; i += 8) {
    for (int j = 0; j < 8; ++j) {
      const int u = i + j;
      const double oi = o[u];
      const double d = g * (v[u] * std::fma(-oi, oi, 1.0));  // dE/dnet1_i with the old W2, eq. (35)
      const double ed = eta * d;
      const double vn = std::fma(-eg, oi, v[u]);  // eq. (33), (37)
      v[u] = vn;
      w0[u] = std::fma(-ed, x0, w0[u]);  // eq. (35), (37): row i of W1 moves along x
      w1[u] = std::fma(-ed, x1, w1[u]);
      w2c[u] = std::fma(-ed, x2, w2c[u]);
      b[u] -= ed;
      if constexpr (next == NextTanh::kFresh) continue;
      const double dn = -ed * xx1;  // the shift of net1 (W1_new x + b1_new without the product)
      double on;
      if constexpr (next == NextTanh::kTaylor) {
        on = std::fma(std::fma(-oi, oi, 1.0) * dn, std::fma(-oi, dn, 1.0), oi);
      } else {
        const double d2 = dn * dn;
        const double t = std::fma(dn * d2, std::fma(d2, std::fma(d2, c7, c5), c3), dn);
        on = (oi + t) / std::fma(oi, t, 1.0);
      }
      sy[j] = std::fma(vn, on, sy[j]);
    }
  }
  return next == NextTanh::kFresh ? 0.0 : sum8(sy);
}

// The per-CPU copies of the passes, one per template argument.
QUADTUNE_FEL_CLONES ForwardSums forward_fast(const double* w0, const double* w1, const double* w2c, const double* b,
                                            const double* v, double* o, int n, const std::array<double, 3>& x,
                                            double xx1) {
  return forward_pass<true>(w0, w1, w2c, b, v, o, n, x, xx1);
}
QUADTUNE_FEL_CLONES ForwardSums forward_libm(const double* w0, const double* w1, const double* w2c, const double* b,
                                            const double* v, double* o, int n, const std::array<double, 3>& x,
                                            double xx1) {
  return forward_pass<false>(w0, w1, w2c, b, v, o, n, x, xx1);
}
QUADTUNE_FEL_CLONES double update_taylor(double* w0, double* w1, double* w2c, double* b, double* v, const double* o,
                                         int n, const std::array<double, 3>& x, double g, double eta, double xx1) {
  return update_pass<NextTanh::kTaylor>(w0, w1, w2c, b, v, o, n, x, g, eta, xx1);
}
QUADTUNE_FEL_CLONES double update_addition(double* w0, double* w1, double* w2c, double* b, double* v,
                                           const double* o, int n, const std::array<double, 3>& x, double g,
                                           double eta, double xx1) {
  return update_pass<NextTanh::kAddition>(w0, w1, w2c, b, v, o, n, x, g, eta, xx1);
}
QUADTUNE_FEL_CLONES double update_fresh(double* w0, double* w1, double* w2c, double* b, double* v, const double* o,
                                        int n, const std::array<double, 3>& x, double g, double eta, double xx1) {
  return update_pass<NextTanh::kFresh>(w0, w1, w2c, b, v, o, n, x, g, eta, xx1);
}

ForwardSums forward(const double* w0, const double* w1, const double* w2c, const double* b, const double* v,
                    double* o, int n, const std::array<double, 3>& x, double xx1, bool fast) {
  return fast ? forward_fast(w0, w1, w2c, b, v, o, n, x, xx1) : forward_libm(w0, w1, w2c, b, v, o, n, x, xx1);
}
double update(double* w0, double* w1, double* w2c, double* b, double* v, const double* o, int n,
              const std::array<double, 3>& x, double g, double eta, double xx1, NextTanh next) {
  switch (next) {
    case NextTanh::kTaylor: return update_taylor(w0, w1, w2c, b, v, o, n, x, g, eta, xx1);
    case NextTanh::kAddition: return update_addition(w0, w1, w2c, b, v, o, n, x, g, eta, xx1);
    case NextTanh::kFresh: break;
  }
  return update_fresh(w0, w1, w2c, b, v, o, n, x, g, eta, xx1);
}

}  // namespace

double FelNetwork::output(const std::array<double, 3>& x) const {
  // Blocks of 64 units on the stack keep output() const and allocation-free; the sum order is
  // that of dot8 over the whole array, as in step().
  constexpr int kBlock = 64;
  double net[kBlock], o[kBlock];
  double s[8] = {};
  for (int i0 = 0; i0 < stride_; i0 += kBlock) {
    const int n = std::min(kBlock, stride_ - i0);
    hidden_net(w1c(0) + i0, w1c(1) + i0, w1c(2) + i0, b1() + i0, net, n, x);
    tanh_array(net, o, n, fast_);
    const double* v = w2() + i0;
    for (int i = 0; i < n; i += 8) {
      for (int j = 0; j < 8; ++j) s[j] = std::fma(v[i + j], o[i + j], s[j]);
    }
  }
  return scale_ * (sum8(s) + b2_);
}

void FelNetwork::gradient(const std::array<double, 3>& x, double e, FelGradient& g) const {
  const std::size_t h = static_cast<std::size_t>(hidden_);
  g.w1.resize(3 * h);
  g.b1.resize(h);
  g.w2.resize(h);
  const double gn2 = -e * scale_;  // dE/dnet2 = dE/de * de/dy * dy/dnet2 = e * (-1) * s
  const double* w0 = w1c(0);
  const double* w1 = w1c(1);
  const double* w2c = w1c(2);
  const double* b = b1();
  const double* v = w2();
  for (int i = 0; i < hidden_; ++i) {
    const double o = std::tanh(w0[i] * x[0] + w1[i] * x[1] + w2c[i] * x[2] + b[i]);
    const double d = gn2 * v[i] * (1.0 - o * o);
    g.w2[i] = gn2 * o;  // (33)
    g.b1[i] = d;
    for (int j = 0; j < 3; ++j) g.w1[3 * i + j] = d * x[j];  // (35)
  }
  g.b2 = gn2;
}

double FelNetwork::kernel(const std::array<double, 3>& x) const {
  const double xx1 = x[0] * x[0] + x[1] * x[1] + x[2] * x[2] + 1.0;
  double so = 0.0, sv = 0.0;
  for (int i = 0; i < hidden_; ++i) {
    const double o = std::tanh(w1c(0)[i] * x[0] + w1c(1)[i] * x[1] + w1c(2)[i] * x[2] + b1()[i]);
    const double d = w2()[i] * (1.0 - o * o);
    so += o * o;
    sv += d * d;
  }
  return scale_ * scale_ * (1.0 + so + xx1 * sv);
}

double FelNetwork::step(const std::array<double, 3>& x, double e, double eta) {
  const double xx1 = x[0] * x[0] + x[1] * x[1] + x[2] * x[2] + 1.0;
  double* o = scratch_.data();
  const ForwardSums f = forward(w1c(0), w1c(1), w1c(2), b1(), w2(), o, stride_, x, xx1, fast_);  // W(k)
  // The normalised step (header): eta_k dE/dnet2 = (eta / (s^2 K')) (-s e) = (eta / K') (-e / s),
  // K' = K / s^2 >= 1, so that s^2 never has to be formed (it may underflow).
  last_kernel_ = scale_ * scale_ * f.k;
  const double g = -e / scale_, eta_k = eta / f.k;
  // The largest shift of net1 decides how pass B continues the forward pass with W(k+1).
  const double bound = std::fabs(eta_k * g) * xx1 * f.max_d;
  const NextTanh next = !fast_ ? NextTanh::kFresh
                        : bound <= 0x1p-20 ? NextTanh::kTaylor
                        : bound <= 0x1p-10 ? NextTanh::kAddition
                                           : NextTanh::kFresh;
  double y = update(w1c(0), w1c(1), w1c(2), b1(), w2(), o, stride_, x, g, eta_k, xx1, next);
  b2_ -= eta_k * g;
  if (next == NextTanh::kFresh) y = forward(w1c(0), w1c(1), w1c(2), b1(), w2(), o, stride_, x, xx1, fast_).y;
  return scale_ * (y + b2_);
}

FelWeights FelNetwork::weights() const {
  FelWeights w;
  w.hidden = hidden_;
  w.w1.resize(3 * static_cast<std::size_t>(hidden_));
  w.b1.assign(b1(), b1() + hidden_);
  w.w2.assign(w2(), w2() + hidden_);
  for (int i = 0; i < hidden_; ++i) {
    for (int j = 0; j < 3; ++j) w.w1[3 * i + j] = w1c(j)[i];
  }
  w.b2 = b2_;
  return w;
}

void FelNetwork::set_weights(const FelWeights& w) {
  const std::size_t h = static_cast<std::size_t>(hidden_);
  if (w.hidden != hidden_) {
    throw std::invalid_argument("FelNetwork::set_weights: hidden must be " + std::to_string(hidden_) +
                                ", got " + std::to_string(w.hidden));
  }
  auto check = [&](const std::vector<double>& a, std::size_t n, const char* name) {
    if (a.size() != n) {
      throw std::invalid_argument(std::string("FelNetwork::set_weights: ") + name + " must have " +
                                  std::to_string(n) + " entries (hidden = " + std::to_string(hidden_) +
                                  "), got " + std::to_string(a.size()));
    }
    for (std::size_t i = 0; i < n; ++i) {
      if (!std::isfinite(a[i])) {
        throw std::invalid_argument(std::string("FelNetwork::set_weights: ") + name + "[" +
                                    std::to_string(i) + "] is not finite (" + number_text(a[i]) + ")");
      }
    }
  };
  check(w.w1, 3 * h, "w1");
  check(w.b1, h, "b1");
  check(w.w2, h, "w2");
  if (!std::isfinite(w.b2))
    throw std::invalid_argument("FelNetwork::set_weights: b2 is not finite (" + number_text(w.b2) + ")");
  for (int i = 0; i < hidden_; ++i) {
    for (int j = 0; j < 3; ++j) w1c(j)[i] = w.w1[3 * i + j];
    b1()[i] = w.b1[i];
    w2()[i] = w.w2[i];
  }
  b2_ = w.b2;
}

// ---------------------------------------------------------------------------------------------
namespace {

const FelOptions& checked(const FelOptions& opt, const AttitudePidGains& gains, double h, const Axes& u_max) {
  std::string err;
  for (int a = 0; a < 3; ++a)
    if (!(std::isfinite(u_max[a]) && u_max[a] > 0.0))
      throw std::invalid_argument(std::string("FelAttitude: u_max[") + kAxisName[a] +
                                  "] must be finite and > 0 (N m), got " + number_text(u_max[a]));
  if (!opt.IsValid(&err)) throw std::invalid_argument("FelAttitude: " + err);
  if (!validate(gains, &err)) throw std::invalid_argument("FelAttitude: PID gains: " + err);
  if (!(std::isfinite(h) && h > 0.0))
    throw std::invalid_argument("FelAttitude: h must be finite and > 0 (s), got " + number_text(h));
  return opt;
}

FelNetwork make_net(const FelOptions& o, Rng& rng) {
  return FelNetwork(o.hidden, o.output_scale, o.init_range, o.init_output_range, rng, o.fast_tanh);
}

}  // namespace

// Braced initialisers run left to right, so the networks are drawn phi, theta, psi.
FelAttitude::FelAttitude(const FelOptions& opt, const AttitudePidGains& pid_gains, double h, Rng& init_rng,
                         const Axes& u_max_Nm, const DerivativeOptions& derivative)
    : opt_(checked(opt, pid_gains, h, u_max_Nm)),
      gains_(pid_gains),
      u_max_(u_max_Nm),
      pid_{Pid(h, derivative), Pid(h, derivative), Pid(h, derivative)},
      net_{make_net(opt_, init_rng), make_net(opt_, init_rng), make_net(opt_, init_rng)} {}

AttitudeOutput FelAttitude::update(const AttitudeInput& in) {
  AttitudeOutput out;
  const double bound = opt_.learning_signal_bound;
  for (int a = 0; a < 3; ++a) {
    const double u_pid =
        pid_[a].update(in.ref[a] - in.meas[a], gains_[a], in.ref[a], in.euler_rate_meas[a]);  // (38)
    const double signal = std::clamp(u_pid, -bound, bound);
    out.u_fb[a] = u_pid;
    // Normalised command units (header): the network sees u_pid / u_max and outputs u_nn / u_max.
    out.u_nn[a] = u_max_[a] * net_[a].step({in.ref[a], in.ref_ahead1[a], in.ref_ahead2[a]},
                                           signal / u_max_[a], opt_.learning_rate[a]);
  }
  return out;
}

std::array<FelWeights, 3> FelAttitude::weights() const {
  return {net_[0].weights(), net_[1].weights(), net_[2].weights()};
}

void FelAttitude::set_weights(const std::array<FelWeights, 3>& w) {
  // Check all three before touching any, so a failed call leaves the controller unchanged.
  std::array<FelNetwork, 3> copy = net_;
  for (int a = 0; a < 3; ++a) {
    try {
      copy[a].set_weights(w[a]);
    } catch (const std::invalid_argument& e) {
      throw std::invalid_argument(std::string("FelAttitude::set_weights[") + kAxisName[a] + "]: " + e.what());
    }
  }
  net_ = std::move(copy);
}

}  // namespace quadtune

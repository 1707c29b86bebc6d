// Feedback-error learning (FEL) attitude controller, paper section 4.B, eq. (29)-(39)
// (Miyamoto, Kawato, Setoyama, Suzuki, Neural Networks 1(3), 1988).
//
// Per axis alpha in {phi, theta, psi}, one 3-H-1 network maps the reference window
//   x(k) = [alpha_r(k), alpha_r(k+1), alpha_r(k+2)]^T                         (29)  (rad)
// to a feedforward torque in normalised command units (fractions of the axis' torque limit
// u_max = limits.torque_max of that axis; not in the paper, see below):
//   net1 = W1 x + b1,  o1 = tanh(net1),  net2 = W2 o1 + b2,                   (30)
//   y = s * net2,  u_nn = u_max * y                  (s = output_scale, NOT in the paper)
// and is trained online on the PID command (the "feedback error"), normalised the same way:
//   e_n = u_pid / u_max,  E = e_n^2 / 2,  de_n/dy = -1                         (31)
//   dE/dW2 = -s e_n o1^T,                  dE/db2 = -s e_n                     (33)
//   dE/dW1 = -s e_n (W2^T .* (1 - o1.^2)) x^T, dE/db1 = -s e_n W2^T .* (1 - o1.^2)  (35)
//   W(k+1) = W(k) - eta_k dE/dW(k),  eta_k = eta / K(k)                       (36), (37)
//   K(k) = |dy/dW|^2 = s^2 (1 + sum_i o1_i^2 + (|x|^2 + 1) sum_i (W2_i (1 - o1_i^2))^2)
//   tau = u_pid + u_nn                                                        (39)
// The factor s in (33), (35) is the chain rule through y = s net2; with s = 1 and K = 1 they are
// the paper's equations in normalised units. E is differentiated with tau held fixed (the plant is
// not differentiated).
//
// Why eta / K (normalised LMS; assumed, the paper uses eta itself): to first order the step moves
// the network's output at the current input by eta_k K e_n = eta e_n, i.e. u_nn(x(k)) moves by
// eta * u_pid(k) (N m), whatever s, H, the weights or u_max (first order in the weight change,
// which is ~ eta e_n / s: a very small s makes the weights move far and the step nonlinear). So the paper's
// "0 < eta <= 1" bounds the adaptation: eta is the fraction of the current feedback command the network
// absorbs per control step (eta / h per second), and eta = 1 absorbs all of it. Without the division (and in
// N m, as before) the output moved by eta K u_pid per step with K ~ 40 s^2 (H = 100, +-1 hidden
// weights): the effective gain was ~40 eta s^2, which the tuner drove to ~1e-9 (no learning at
// all), and eta <= 1 bounded nothing.
//
// Order within control step k (paper: "Before the neural controller's input is transformed into
// a control signal during each iteration, its weights and biases are adjusted"):
//   1. u_pid(k) from eq. (38) on e(k) = alpha_r(k) - alpha_meas(k);
//   2. forward pass of x(k) with W(k) gives o1 (and y with W(k), which is not used), and K(k);
//   3. gradient (33), (35) with the learning signal e_n(k); update (37) to W(k+1);
//   4. u_nn(k) = u_max * network output for x(k) with W(k+1); the command is u_pid(k) + u_nn(k).
#pragma once

#include <array>
#include <bit>
#include <cmath>
#include <cstdint>
#include <limits>
#include <string>
#include <vector>

#include "sim/attitude_controller.h"
#include "sim/pid.h"
#include "sim/rng.h"

namespace quadtune {

// ---------------------------------------------------------------------------------------------
// Fast tanh: branch-free, vectorisable (no gathers, no tables), IEEE arithmetic with explicit
// fused multiply-adds (std::fma: one rounding, so the same bits with the instruction or libm's
// software fma on a processor without it), deterministic. With y = 2|x|:
//   tanh|x| = expm1(y) / (expm1(y) + 2),
//   expm1(y) = 2^n expm1(r) + (2^n - 1),  n = round(y / ln 2),  r = y - n ln 2 (Cody-Waite,
//   |r| <= ln2/2),  expm1(r) = r P(r), P a degree-12 Taylor polynomial (Estrin's scheme),
//   2^n built from the exponent bits (|n| <= 58 after capping y at 40).
// The sign is restored with copysign, so fast_tanh(-x) = -fast_tanh(x) bit for bit, +-0 and
// denormals map to themselves, +-inf to +-1, NaN to NaN.
// Error against glibc's tanh: |fast_tanh(x) - tanh(x)| <= kFastTanhMaxAbsError and
// <= kFastTanhMaxRelError |tanh(x)|. Largest seen before the fused multiply-adds: 3.3e-16
// absolute, 7.9e-16 (3.6 ulp) relative, over 2e8 random points; tests/sim/test_fel.cpp checks
// both bounds on the 2e6-point grid on [-20, 20], random points and the special values. The relative bound leaves room for the ~4 roundings of the
// small-|x| path plus the reference's own error.
inline constexpr double kFastTanhMaxAbsError = 5e-16;
inline constexpr double kFastTanhMaxRelError = 1.5e-15;

inline double fast_tanh(double x) {
  constexpr double kLog2e = 1.4426950408889634074;
  // ln 2 split (fdlibm) so that n * kLn2Hi is exact: kLn2Hi has its low 32 bits zero.
  constexpr double kLn2Hi = 6.93147180369123816490e-01;
  constexpr double kLn2Lo = 1.90821492927058770002e-10;
  constexpr double kShift = 0x1.8p52;  // adding it rounds to an integer kept in the low bits
  // y = 2|x|, capped at 40 (|x| > 20, where tanh rounds to +-1) so that 2^n below stays in range.
  // The capped value is copysign(40, x), not 40: tanh(+-20) are both +-1 after the final
  // copysign, and a non-constant arm keeps GCC's PRE from specialising the rest of the body on a
  // constant, which would leave a conditional trapping FP op and block vectorisation.
  // NaN fails the comparison and propagates.
  const double y2 = 2.0 * std::fabs(x);
  const double y = y2 > 40.0 ? std::copysign(40.0, x) : y2;
  const double z = std::fma(y, kLog2e, kShift);
  const double n = z - kShift;  // round(y / ln 2), exact, |n| <= 58
  const double r = std::fma(-n, kLn2Lo, std::fma(-n, kLn2Hi, y));
  // expm1(r) = r P(r), P = sum_{k=0}^{12} r^k / (k+1)! the Taylor polynomial of (e^r - 1)/r
  // (truncation < 1.3e-17 relative for |r| <= ln2/2), by Estrin's scheme: a dependency chain
  // about 8 operations deep instead of Horner's 24, which is what bounds the throughput here.
  constexpr double c0 = 1.0, c1 = 0.5, c2 = 1.0 / 6.0, c3 = 1.0 / 24.0, c4 = 1.0 / 120.0, c5 = 1.0 / 720.0,
                   c6 = 1.0 / 5040.0, c7 = 1.0 / 40320.0, c8 = 1.0 / 362880.0, c9 = 1.0 / 3628800.0,
                   c10 = 1.0 / 39916800.0, c11 = 1.0 / 479001600.0, c12 = 1.0 / 6227020800.0;
  const double r2 = r * r, r4 = r2 * r2, r8 = r4 * r4;
  const double p01 = std::fma(c1, r, c0), p23 = std::fma(c3, r, c2), p45 = std::fma(c5, r, c4),
               p67 = std::fma(c7, r, c6), p89 = std::fma(c9, r, c8), p1011 = std::fma(c11, r, c10);
  const double p03 = std::fma(p23, r2, p01), p47 = std::fma(p67, r2, p45), p811 = std::fma(p1011, r2, p89);
  const double p07 = std::fma(p47, r4, p03), p812 = std::fma(c12, r4, p811);
  const double p = std::fma(p812, r8, p07);
  const double q = r * p;
  // 2^n: the low mantissa bits of z hold n (two's complement), and (n + 1023) << 52 is the IEEE
  // bit pattern of 2^n; the shift discards z's exponent bits.
  const double scale = std::bit_cast<double>((std::bit_cast<std::uint64_t>(z) + 1023u) << 52);
  const double em = std::fma(scale, q, scale - 1.0);  // expm1(y); scale - 1 is exact for |n| <= 53
  return std::copysign(em / (em + 2.0), x);
}

// ---------------------------------------------------------------------------------------------
// Options of the FEL attitude controller. Validate with IsValid() before constructing.
struct FelOptions {
  // Hidden units H per axis network (paper: 100).
  int hidden = 100;
  // eta per axis (phi, theta, psi) in eq. (37). Paper: "between 0 and 1", no value given. With
  // the normalised step it is the fraction of the current feedback command that the network
  // absorbs per control step at the current input (first order; header). 0 freezes the network
  // (evaluation of warm-started weights). Placeholder default; the experiment file sets it.
  Axes learning_rate = {0.1, 0.1, 0.1};
  // s in y = s * net2, u_nn = u_max * y (dimensionless: fractions of the torque limit per unit of
  // net2; before the normalised step it was N m per unit of net2). NOT in the paper: with +-1
  // initialisation, 100 tanh units give net2 of RMS about 3, i.e. three times the torque limit at
  // s = 1. With the normalised step (eta / K, header) the adaptation speed does not depend on s;
  // s sets the size of the initial output (with init_output_range) and of a unit of W2.
  double output_scale = 1e-3;
  // W1, b1 drawn uniform in [-init_range, init_range] (paper: 1).
  double init_range = 1.0;
  // W2, b2 drawn uniform in [-init_output_range, init_output_range] (paper: 1). With 1 the
  // initial u_nn is a random torque bias (RMS 3.0 s u_max over seeds, H = 100) that the PID must
  // cancel first; 0 starts the network silent (W1 still learns once W2 has moved).
  double init_output_range = 1.0;
  // The learning signal is clamp(u_pid, -bound, bound) (N m); only the training uses it, the
  // command keeps the unclipped u_pid. Infinity = off (the paper clips nothing).
  double learning_signal_bound = std::numeric_limits<double>::infinity();
  // Use fast_tanh() in the control loop instead of std::tanh (difference <= 5e-16 absolute;
  // a step is about 3 times faster).
  bool fast_tanh = true;

  // True if every field is in range; otherwise writes a message naming the field to *error.
  bool IsValid(std::string* error) const;
};

// All parameters of one network, for saving, loading and warm starts.
struct FelWeights {
  int hidden = 0;
  std::vector<double> w1;  // H x 3, row-major: w1[3 i + j] = W1(i, j) (1/rad)
  std::vector<double> b1;  // H
  std::vector<double> w2;  // H (W2 is 1 x H)
  double b2 = 0.0;
};

// dE/dparameters of one network for one sample (same layout as FelWeights).
struct FelGradient {
  std::vector<double> w1;  // H x 3 row-major
  std::vector<double> b1;  // H
  std::vector<double> w2;  // H
  double b2 = 0.0;
};

// One 3-H-1 network of eq. (30) with the online update (33)-(37). Storage is structure-of-arrays
// in one contiguous buffer (columns of W1, b1, W2), each padded to a multiple of 8 with zeros;
// padded units have zero weights, receive zero gradient and so stay inert forever.
class FelNetwork {
 public:
  // Draws, each uniform in [-r, r) via rng.uniform(-r, r), in this order: W1 row by row
  // (for i in 0..H-1: W1(i,0), W1(i,1), W1(i,2)) with r = init_range, then b1(0..H-1) with
  // r = init_range, then W2(0..H-1), then b2 with r = init_output_range.
  // Throws std::invalid_argument if hidden < 1, output_scale is not finite, or a range is
  // negative or not finite.
  FelNetwork(int hidden, double output_scale, double init_range, double init_output_range, Rng& rng,
             bool use_fast_tanh = true);

  int hidden() const { return hidden_; }
  double output_scale() const { return scale_; }
  bool uses_fast_tanh() const { return fast_; }

  // y = s (W2 tanh(W1 x + b1) + b2) (normalised command units), forward only; uses fast_tanh if
  // enabled.
  double output(const std::array<double, 3>& x) const;

  // dE/dW for E = e^2 / 2 with e = y_target - y(W), y_target fixed: eq. (33), (35) and their bias
  // counterparts, times s. Always uses std::tanh (it is the reference the tests compare with).
  // g is resized to H.
  void gradient(const std::array<double, 3>& x, double e, FelGradient& g) const;

  // K(x) = |dy/dW|^2 at x (the sum of the squared gradient entries for e = 1), std::tanh.
  double kernel(const std::array<double, 3>& x) const;

  // One control step in the paper's order: forward pass on x(k) with W(k), K(k), gradient with
  // the learning signal e(k) (normalised units), W(k+1) = W(k) - (eta / K(k)) grad (37), and
  // returns y(k) computed with W(k+1). Two passes over the units (sim/fel.cpp): A, the forward
  // pass with the kernel's sums; B, the update, which also continues the forward pass with W(k+1)
  // from the rank-one shift of net1,
  //   net1_new = W1_new x + b1_new = net1 - eta_k delta (|x|^2 + 1),  delta = dE/db1,
  // with a shortcut for tanh(net1_new) when every shift is small (fast_tanh only), else pass A
  // again. This differs from a literal second pass only by rounding (tests: <= 1e-12 relative over
  // a 6000-step run). The loops' x86-64-v4 and -v3 copies (runtime dispatch) compute the same
  // correctly rounded operations as the default one, so results do not depend on the CPU.
  double step(const std::array<double, 3>& x, double e, double eta);
  // K(k) of the last step() (0 before the first): for diagnostics.
  double last_kernel() const { return last_kernel_; }

  FelWeights weights() const;
  // Throws std::invalid_argument (naming the field, the expected and the found size) unless
  // w.hidden == hidden() and w1, b1, w2 have 3H, H, H entries, all finite.
  void set_weights(const FelWeights& w);

 private:
  double* w1c(int j) { return buf_.data() + j * stride_; }
  const double* w1c(int j) const { return buf_.data() + j * stride_; }
  double* b1() { return buf_.data() + 3 * stride_; }
  const double* b1() const { return buf_.data() + 3 * stride_; }
  double* w2() { return buf_.data() + 4 * stride_; }
  const double* w2() const { return buf_.data() + 4 * stride_; }

  int hidden_;
  int stride_;    // hidden_ rounded up to a multiple of 8
  double scale_;  // s (normalised command units per unit of net2)
  bool fast_;
  std::vector<double> buf_;      // [W1 col 0 | W1 col 1 | W1 col 2 | b1 | W2], each stride_ long
  std::vector<double> scratch_;  // o1 = tanh(net1) of pass A, stride_ long: per-step work space
  double b2_ = 0.0;
  double last_kernel_ = 0.0;
};

// FEL attitude controller: tau_alpha = u_pid_alpha + u_nn_alpha (39) per axis, PID (38) as the
// feedback controller and learning signal. Each run constructs its own instance.
class FelAttitude final : public AttitudeController {
 public:
  // Networks for phi, theta, psi are drawn in that order from init_rng (see FelNetwork).
  // u_max_Nm: the normalisation per axis (N m, > 0; the simulator passes limits.torque_max).
  // derivative: the PID's D term source (sim/pid.h).
  // Throws std::invalid_argument if opt, the gains, h (s, > 0) or u_max are invalid.
  FelAttitude(const FelOptions& opt, const AttitudePidGains& pid_gains, double h, Rng& init_rng,
              const Axes& u_max_Nm = {1.0, 1.0, 1.0}, const DerivativeOptions& derivative = {});

  // Per axis a: u_pid = Pid(38) on ref - meas; signal = clamp(u_pid, +-learning_signal_bound);
  // u_nn = u_max_a net.step([ref, ref_ahead1, ref_ahead2], signal / u_max_a, eta_a).
  // out.u_fb = u_pid (unclipped).
  AttitudeOutput update(const AttitudeInput& in) override;
  const Axes& u_max() const { return u_max_; }

  std::array<FelWeights, 3> weights() const;
  void set_weights(const std::array<FelWeights, 3>& w);  // throws as FelNetwork::set_weights
  const FelNetwork& network(int axis) const { return net_[axis]; }

 private:
  FelOptions opt_;
  AttitudePidGains gains_;
  Axes u_max_;  // normalisation per axis (N m)
  std::array<Pid, 3> pid_;
  std::array<FelNetwork, 3> net_;
};

}  // namespace quadtune

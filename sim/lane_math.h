// The project's own elementary functions, written once as templates on a lane type T: double (one
// flight) or an xsimd batch of W flights (sim/plant_lanes_impl.h specialises LaneOps for it). Plain
// IEEE +, -, *, /, sqrt and bit operations only, with no FMA contraction (-ffp-contract=off for the
// whole build), so a lane of a batch gets exactly the bits of the double path whatever its lane,
// its batch-mates and W: the kernels behind "the same bytes" of flights in lanes. libm is not used
// where a lane can run, because its results differ from any vector kernel's in the last bit.
//   lane_sincos, lane_cos  fdlibm's kernels after a three-part Cody-Waite reduction by pi/2
//   lane_asin              fdlibm's e_asin.c (a batch computes every branch and selects per lane;
//                          a double takes its own branch only, through the same operations)
//   lane_log               fdlibm's e_log.c for positive normal arguments
// Each gives up (libm) outside its domain, per lane, so the double and lane paths still agree.
// Accuracy against libm: tests/sim/test_lane_math.cpp.
#pragma once

#include <bit>
#include <cmath>
#include <cstdint>
#include <type_traits>

namespace quadtune {

// The operations a lane type offers beyond +, -, *, / and comparisons: the double ones here, a
// batch's in sim/plant_lanes_impl.h.
template <class T>
struct LaneOps;

template <>
struct LaneOps<double> {
  using U = std::uint64_t;  // the bits of a lane
  static double sel(bool m, double a, double b) { return m ? a : b; }
  static bool both(bool a, bool b) { return a && b; }  // masks: && and || on one flight's
  static bool either(bool a, bool b) { return a || b; }
  static double abs(double x) { return std::fabs(x); }
  static double sqrt(double x) { return std::sqrt(x); }
  static U sel_bits(bool m, U a, U b) { return m ? a : b; }
  static double exact_double(U u) { return static_cast<double>(u); }  // u < 2^53: exact
  static U bits(double x) { return std::bit_cast<U>(x); }
  static double from_bits(U u) { return std::bit_cast<double>(u); }
  static bool all(bool m) { return m; }
  // libm where the kernels give up (`bad`).
  static void sincos_libm(bool bad, double x, double& s, double& c) {
    if (bad) s = std::sin(x), c = std::cos(x);
  }
  static void log_libm(bool bad, double x, double& y) {
    if (bad) y = std::log(x);
  }
};

// fdlibm's minimax kernels __kernel_sin(x, 0, 0) and __kernel_cos(x, 0) (Sun fdlibm 5.3) for
// |x| <= pi/4, on any T with +, - and * (double, a batch of lanes, or a Jet).
template <class T>
inline void fdlibm_sincos_kernel(const T& x, T& sn, T& cs) {
  constexpr double S1 = -1.66666666666666324348e-01, S2 = 8.33333333332248946124e-03,
                   S3 = -1.98412698298579493134e-04, S4 = 2.75573137070700676789e-06,
                   S5 = -2.50507602534068634195e-08, S6 = 1.58969099521155010221e-10;
  constexpr double C1 = 4.16666666666666019037e-02, C2 = -1.38888888888741095749e-03,
                   C3 = 2.48015872894767294178e-05, C4 = -2.75573143513906633035e-07,
                   C5 = 2.08757232129817482790e-09, C6 = -1.13596475577881948265e-11;
  const T z = x * x;
  const T v = z * x;
  // The polynomials in z are evaluated in Estrin's form: the RK4 stages are sequential, so the
  // latency of this chain (not the operation count) sets the speed of the plant.
  const T z2 = z * z, z4 = z2 * z2;
  // __kernel_sin(x, 0, 0): x + v (S1 + z S2 + ... + z^5 S6)
  const T ps = (S1 + z * S2) + z2 * (S3 + z * S4) + z4 * (S5 + z * S6);
  sn = x + v * ps;
  // __kernel_cos(x, 0) for |x| <= pi/4: with hz = z/2 and w = 1 - hz, w + ((1 - w - hz) + z r)
  const T r = z * ((C1 + z * C2) + z2 * (C3 + z * C4) + z4 * (C5 + z * C6));
  const T hz = 0.5 * z;
  const T w = 1.0 - hz;
  cs = w + (((1.0 - w) - hz) + z * r);
}

// The kernels' interval, |x| <= pi/4.
inline constexpr double kSinCosKernelBound = 0.78539816339744830962;

// The reduction's domain: |x| <= 1e5 (n = round(x 2/pi) below 2^17, so n times the 33-bit first
// part of pi/2 is exact). Beyond it, and for inf and NaN, libm.
inline constexpr double kSinCosReduceBound = 1.0e5;

// sin x and cos x: x = n pi/2 + r with |r| <= pi/4 (about), r = ((x - n P1) - n P2) - n P3 with
// fdlibm's 33-bit parts of pi/2 (P1 and P2 exact in the products), the kernels on r, and the
// quadrant n mod 4 choosing and signing them. For |x| <= pi/4, n = 0 and r = x exactly: the
// kernels themselves, as the plant's Euler angles take them (sim/plant.h).
template <class T>
inline void lane_sincos(const T& x, T& s, T& c) {
  using O = LaneOps<T>;
  constexpr double kInvPio2 = 6.36619772367581382433e-01;
  constexpr double kPio2_1 = 1.57079632673412561417e+00;   // first 33 bits of pi/2
  constexpr double kPio2_2 = 6.07710050630396597660e-11;   // second 33 bits
  constexpr double kPio2_3 = 2.02226624871116645580e-21;   // third 33 bits
  constexpr double kShift = 0x1.8p52;                      // adding it rounds to an integer
  const T z = x * kInvPio2 + kShift;
  const T n = z - kShift;  // round(x 2/pi), ties to even, exact
  const T r = ((x - n * kPio2_1) - n * kPio2_2) - n * kPio2_3;
  T ks, kc;
  fdlibm_sincos_kernel(r, ks, kc);
  // n mod 4 (0, 1, 2 or 3): z's low mantissa bits hold n in two's complement.
  using U = typename O::U;
  const T q = O::from_bits((O::bits(z) & U(3)) | U(0x4330000000000000ULL)) - 0x1p52;
  const auto swap = O::either(q == 1.0, q == 3.0);
  const T s0 = O::sel(swap, kc, ks), c0 = O::sel(swap, ks, kc);
  s = O::sel(q >= 2.0, -s0, s0);
  c = O::sel(O::either(q == 1.0, q == 2.0), -c0, c0);
  const auto ok = O::abs(x) <= kSinCosReduceBound;  // false for NaN
  if (!O::all(ok)) O::sincos_libm(!ok, x, s, c);
}

template <class T>
inline T lane_cos(const T& x) {
  T s, c;
  lane_sincos(x, s, c);
  return c;
}

// asin x for |x| <= 1 (fdlibm 5.3 e_asin.c): x + x R(x^2) below 0.5; above, with t = (1 - |x|)/2
// and s = sqrt(t), pi/2 - 2 (s + s R(t)) from 0.975, else fdlibm's split of s into a high part
// and a correction. NaN for NaN and |x| > 1.
template <class T>
inline T lane_asin(const T& x) {
  using O = LaneOps<T>;
  constexpr double kPio2Hi = 1.57079632679489655800e+00, kPio2Lo = 6.12323399573676603587e-17,
                   kPio4Hi = 7.85398163397448278999e-01;
  constexpr double pS0 = 1.66666666666666657415e-01, pS1 = -3.25565818622400915405e-01,
                   pS2 = 2.01212532134862925881e-01, pS3 = -4.00555345006794114027e-02,
                   pS4 = 7.91534994289814532176e-04, pS5 = 3.47933107596021167570e-05;
  constexpr double qS1 = -2.40339491173441421878e+00, qS2 = 2.02094576023350569471e+00,
                   qS3 = -6.88283971605453293030e-01, qS4 = 7.70381505559019352791e-02;
  const auto rational = [&](const T& t) {  // R(t) = p / q
    const T p = t * (pS0 + t * (pS1 + t * (pS2 + t * (pS3 + t * (pS4 + t * pS5)))));
    const T q = 1.0 + t * (qS1 + t * (qS2 + t * (qS3 + t * qS4)));
    return p / q;
  };
  const T ax = O::abs(x);
  const auto small = [&] { return x + x * rational(x * x); };  // |x| < 0.5
  const T t = (1.0 - ax) * 0.5;
  const T w = rational(t);
  const T s = O::sqrt(t);
  const auto near1 = [&] { return kPio2Hi - (2.0 * (s + s * w) - kPio2Lo); };  // |x| >= 0.975
  const auto mid = [&] {
    const T f = O::from_bits(O::bits(s) & typename O::U(0xFFFFFFFF00000000ULL));  // s's high word
    const T c = (t - f * f) / (s + f);
    return kPio4Hi - ((2.0 * s * w - (kPio2Lo - 2.0 * c)) - (kPio4Hi - 2.0 * f));
  };
  if constexpr (std::is_same_v<T, double>) {  // one flight: only its branch (the same operations)
    if (ax < 0.5) return small();
    const double big = ax >= 0.975 ? near1() : mid();
    return x < 0.0 ? -big : big;
  } else {
    const T big = O::sel(ax >= 0.975, near1(), mid());
    return O::sel(ax < 0.5, small(), O::sel(x < 0.0, -big, big));
  }
}

// log x for positive normal x (fdlibm 5.3 e_log.c without its |f| < 2^-20 shortcut): x = 2^k (1 + f)
// with 1 + f in [sqrt(2)/2, sqrt(2)), s = f / (2 + f), log(1 + f) = f - s (f - R(s)) in the
// fdlibm form of its mantissa range. libm for 0, negatives, subnormals, inf and NaN.
template <class T>
inline T lane_log(const T& x) {
  using O = LaneOps<T>;
  using U = typename O::U;
  constexpr double kLn2Hi = 6.93147180369123816490e-01, kLn2Lo = 1.90821492927058770002e-10;
  constexpr double Lg1 = 6.666666666666735130e-01, Lg2 = 3.999999999940941908e-01,
                   Lg3 = 2.857142874366239149e-01, Lg4 = 2.222219843214978396e-01,
                   Lg5 = 1.818357216161805012e-01, Lg6 = 1.531383769920937332e-01,
                   Lg7 = 1.479819860511658591e-01;
  const U b = O::bits(x);
  const U hx = b >> 32;                     // sign 0, exponent, top 20 mantissa bits
  const U m = hx & U(0x000FFFFF);
  const U i = (m + U(0x95F64)) & U(0x100000);  // 1 + f below sqrt(2)/2: take one more 2
  const T xn = O::from_bits((((m | (i ^ U(0x3FF00000))) << 32)) | (b & U(0xFFFFFFFF)));
  // k + 1023 = the biased exponent + (i >> 20), an integer in [1, 2047]: exact through 2^52.
  const T dk = (O::from_bits(((hx >> 20) + (i >> 20)) | U(0x4330000000000000ULL)) - 0x1p52) - 1023.0;
  const T f = xn - 1.0;
  const T s = f / (2.0 + f);
  const T z = s * s;
  const T w = z * z;
  const T t1 = w * (Lg2 + w * (Lg4 + w * Lg6));
  const T t2 = z * (Lg1 + w * (Lg3 + w * (Lg5 + w * Lg7)));
  const T R = t2 + t1;
  // fdlibm's i | j > 0: the top mantissa bits m in [0x6147a, 0x6b851], compared as doubles in [1, 2).
  const T mant = O::from_bits((b & U(0x000FFFFFFFFFFFFFULL)) | U(0x3FF0000000000000ULL));
  const auto mid = O::both(mant >= O::from_bits(U(0x3FF6147A00000000ULL)), mant <= O::from_bits(U(0x3FF6B851FFFFFFFFULL)));
  const auto with_hfsq = [&] {
    const T hfsq = 0.5 * f * f;
    return dk * kLn2Hi - ((hfsq - (s * (hfsq + R) + dk * kLn2Lo)) - f);
  };
  const auto without = [&] { return dk * kLn2Hi - ((s * (f - R) - dk * kLn2Lo) - f); };
  const auto ok = O::both(x >= 0x1p-1022, x <= 0x1.fffffffffffffp1023);  // false for NaN
  if constexpr (std::is_same_v<T, double>) {  // one flight: only its branch (the same operations)
    if (!ok) return std::log(x);
    return mid ? with_hfsq() : without();
  } else {
    T y = O::sel(mid, with_hfsq(), without());
    if (!O::all(ok)) O::log_libm(!ok, x, y);
    return y;
  }
}

}  // namespace quadtune

// The lane kernel of sim/plant_lanes.h, included only by the per-instruction-set translation units
// (sim/plant_lanes_sse2.cpp, _avx2.cpp, _avx512.cpp), each compiled with its own -m flags.
// Everything here is instantiated on that unit's batch type, so no function compiled for a wider
// instruction set can be picked by the linker for the rest of the program.
#pragma once

#include <array>
#include <cmath>

#include <xsimd/xsimd.hpp>

#include "sim/plant_lanes.h"

namespace quadtune {

// sim/lane_math.h's operations on a batch of lanes; libm per lane where the kernels give up.
template <class A>
struct LaneOps<xsimd::batch<double, A>> {
  using B = xsimd::batch<double, A>;
  using U = xsimd::batch<std::uint64_t, A>;
  using M = xsimd::batch_bool<double, A>;
  static constexpr std::size_t W = B::size;
  static B sel(const M& m, const B& a, const B& b) { return xsimd::select(m, a, b); }
  static M both(const M& a, const M& b) { return a & b; }
  static M either(const M& a, const M& b) { return a | b; }
  static B abs(const B& x) { return xsimd::abs(x); }
  static B sqrt(const B& x) { return xsimd::sqrt(x); }
  static U sel_bits(const M& m, const U& a, const U& b) {
    return xsimd::bitwise_cast<U>(xsimd::select(m, xsimd::bitwise_cast<B>(a), xsimd::bitwise_cast<B>(b)));
  }
  // u < 2^53 as a double, exactly: its high 27 and low 26 bits each through the 2^52 shift.
  static B exact_double(const U& u) {
    const U shift(0x4330000000000000ULL);
    const B hi = xsimd::bitwise_cast<B>((u >> 26) | shift) - 0x1p52;
    const B lo = xsimd::bitwise_cast<B>((u & U(0x3FFFFFFULL)) | shift) - 0x1p52;
    return hi * 0x1p26 + lo;
  }
  static U bits(const B& x) { return xsimd::bitwise_cast<U>(x); }
  static B from_bits(const U& u) { return xsimd::bitwise_cast<B>(u); }
  static bool all(const M& m) { return xsimd::all(m); }
  static void sincos_libm(const M& bad, const B& x, B& s, B& c) {
    alignas(64) double xs[W], ss[W], cs[W], b[W];
    x.store_aligned(xs), s.store_aligned(ss), c.store_aligned(cs);
    xsimd::select(bad, B(1.0), B(0.0)).store_aligned(b);
    for (std::size_t l = 0; l < W; ++l)
      if (b[l] != 0.0) ss[l] = std::sin(xs[l]), cs[l] = std::cos(xs[l]);
    s = B::load_aligned(ss), c = B::load_aligned(cs);
  }
  static void log_libm(const M& bad, const B& x, B& y) {
    alignas(64) double xs[W], ys[W], b[W];
    x.store_aligned(xs), y.store_aligned(ys);
    xsimd::select(bad, B(1.0), B(0.0)).store_aligned(b);
    for (std::size_t l = 0; l < W; ++l)
      if (b[l] != 0.0) ys[l] = std::log(xs[l]);
    y = B::load_aligned(ys);
  }
};

// The Euler angles' sin and cos for a batch of lanes: the fdlibm kernels on every lane, then libm
// for the lanes whose three angles are not all within pi/4 -- the choice the double path makes
// per flight (EulerSinCos<double>, sim/plant.h), so each lane gets its flight's bits.
template <class A>
struct EulerSinCos<xsimd::batch<double, A>> {
  using B = xsimd::batch<double, A>;
  static constexpr std::size_t W = B::size;
  static void eval(const B& phi, const B& theta, const B& psi, B* sn, B* cs) {
    const B bound(kSinCosKernelBound);
    const auto in = (xsimd::abs(phi) <= bound) & (xsimd::abs(theta) <= bound) & (xsimd::abs(psi) <= bound);
    fdlibm_sincos_kernel(phi, sn[0], cs[0]);
    fdlibm_sincos_kernel(theta, sn[1], cs[1]);
    fdlibm_sincos_kernel(psi, sn[2], cs[2]);
    if (xsimd::all(in)) return;
    alignas(64) double inside[W], a[3][W], s[3][W], c[3][W];
    xsimd::select(in, B(1.0), B(0.0)).store_aligned(inside);
    const B* angles[3] = {&phi, &theta, &psi};
    for (int i = 0; i < 3; ++i) {
      angles[i]->store_aligned(a[i]);
      sn[i].store_aligned(s[i]);
      cs[i].store_aligned(c[i]);
    }
    for (std::size_t l = 0; l < W; ++l)
      if (inside[l] == 0.0)
        for (int i = 0; i < 3; ++i) s[i][l] = std::sin(a[i][l]), c[i][l] = std::cos(a[i][l]);
    for (int i = 0; i < 3; ++i) {
      sn[i] = B::load_aligned(s[i]);
      cs[i] = B::load_aligned(c[i]);
    }
  }
};

namespace lanes_detail {

// Advances periods[0..n) (n <= W) together; lanes n..W-1 fly a copy of lane 0.
template <class A>
void integrate_group(const LanePeriod* periods, int n, int substeps) {
  using B = xsimd::batch<double, A>;
  constexpr int W = static_cast<int>(B::size);
  alignas(64) double buf[W];
  const auto lane = [&](int l) -> const LanePeriod& { return periods[l < n ? l : 0]; };
  const auto gather = [&](auto&& value) {
    for (int l = 0; l < W; ++l) buf[l] = value(lane(l));
    return B::load_aligned(buf);
  };
  PeriodCoefficientsT<B> c;
  c.cx = gather([](const LanePeriod& p) { return p.c->cx; });
  c.cy = gather([](const LanePeriod& p) { return p.c->cy; });
  c.cz = gather([](const LanePeriod& p) { return p.c->cz; });
  c.a = gather([](const LanePeriod& p) { return p.c->a; });
  c.ax = gather([](const LanePeriod& p) { return p.c->ax; });
  c.ay = gather([](const LanePeriod& p) { return p.c->ay; });
  c.az = gather([](const LanePeriod& p) { return p.c->az; });
  c.g = gather([](const LanePeriod& p) { return p.c->g; });
  c.d_z = gather([](const LanePeriod& p) { return p.c->d_z; });
  // dt = h / substeps per lane, as integrate_period_t computes it.
  const B dt = gather([substeps](const LanePeriod& p) { return p.h / substeps; });
  std::array<B, 12> s;
  for (int i = 0; i < 12; ++i) s[i] = gather([i](const LanePeriod& p) { return p.state[i]; });
  for (int k = 0; k < substeps; ++k) rk4_step_t(c, dt, s);
  for (int i = 0; i < 12; ++i) {
    s[i].store_aligned(buf);
    for (int l = 0; l < n; ++l) periods[l].state[i] = buf[l];
  }
}

// group(first, n) for each run of W items of `items` (the last one n <= W long).
template <class A, class T, class F>
void in_groups(std::span<T> items, F&& group) {
  constexpr std::size_t W = xsimd::batch<double, A>::size;
  for (std::size_t i = 0; i < items.size(); i += W) group(items.data() + i, static_cast<int>(std::min(W, items.size() - i)));
}

// The position stage of lanes[0..n) (n <= W) together; lanes n..W-1 compute a copy of lane 0's.
template <class A>
void position_group(PositionLane* lanes, int n) {
  using B = xsimd::batch<double, A>;
  constexpr int W = static_cast<int>(B::size);
  constexpr int F = kPositionLawFields;
  alignas(64) double col[F + 2][W];
  for (int l = 0; l < W; ++l) {
    PositionLane& p = lanes[l < n ? l : 0];
    int f = 0;
    for_each_field(p.in, [&](double& v) { col[f++][l] = v; });
    col[F][l] = p.true_phi;
    col[F + 1][l] = p.true_theta;
  }
  PositionLawIn<B> in;
  int f = 0;
  for_each_field(in, [&](B& v) { v = B::load_aligned(col[f++]); });
  const PositionLawOut<B> out = position_law_t(in);
  const B cos_tilt = tilt_cosine_t(B::load_aligned(col[F]), B::load_aligned(col[F + 1]));
  alignas(64) double res[6][W];
  out.thrust.store_aligned(res[0]);
  out.ux.store_aligned(res[1]);
  out.uy.store_aligned(res[2]);
  out.phi_ref.store_aligned(res[3]);
  out.theta_ref.store_aligned(res[4]);
  cos_tilt.store_aligned(res[5]);
  for (int l = 0; l < n; ++l) {
    lanes[l].out = {res[0][l], res[1][l], res[2][l], res[3][l], res[4][l]};
    lanes[l].cos_tilt = res[5][l];
  }
}

template <class A>
void position_all(std::span<PositionLane> lanes) {
  in_groups<A>(lanes, [](auto* g, int n) { position_group<A>(g, n); });
}

// Three normal pairs from each of lanes[0..n) (n <= W); lanes n..W-1 draw a copy of lane 0's.
template <class A>
void noise_group(NoiseLane* lanes, int n) {
  using B = xsimd::batch<double, A>;
  using U = xsimd::batch<std::uint64_t, A>;
  constexpr int W = static_cast<int>(B::size);
  alignas(64) std::uint64_t w[4][W];
  for (int l = 0; l < W; ++l) {
    const std::uint64_t(&words)[4] = lanes[l < n ? l : 0].rng->words();
    for (int i = 0; i < 4; ++i) w[i][l] = words[i];
  }
  U s[4];
  for (int i = 0; i < 4; ++i) s[i] = U::load_aligned(w[i]);
  alignas(64) double z[kNoisePerPeriod][W];
  for (int p = 0; p < kNoisePerPeriod; p += 2) {
    B z0, z1;
    Rng::normal_pair_t<B>(s, z0, z1);
    z0.store_aligned(z[p]);
    z1.store_aligned(z[p + 1]);
  }
  for (int i = 0; i < 4; ++i) s[i].store_aligned(w[i]);
  for (int l = 0; l < n; ++l) {
    std::uint64_t(&words)[4] = lanes[l].rng->words();
    for (int i = 0; i < 4; ++i) words[i] = w[i][l];
    for (int j = 0; j < kNoisePerPeriod; ++j) lanes[l].z[j] = z[j][l];
  }
}

template <class A>
void noise_all(std::span<NoiseLane> lanes) {
  in_groups<A>(lanes, [](auto* g, int n) { noise_group<A>(g, n); });
}

// All of `periods`, W at a time.
template <class A>
void integrate_all(std::span<const LanePeriod> periods, int substeps) {
  in_groups<A>(periods, [substeps](const LanePeriod* g, int n) { integrate_group<A>(g, n, substeps); });
}

}  // namespace lanes_detail
}  // namespace quadtune

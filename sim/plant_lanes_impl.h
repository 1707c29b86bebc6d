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

// All of `periods`, W at a time.
template <class A>
void integrate_all(std::span<const LanePeriod> periods, int substeps) {
  constexpr std::size_t W = xsimd::batch<double, A>::size;
  for (std::size_t i = 0; i < periods.size(); i += W)
    integrate_group<A>(periods.data() + i, static_cast<int>(std::min(W, periods.size() - i)), substeps);
}

}  // namespace lanes_detail
}  // namespace quadtune

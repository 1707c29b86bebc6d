#include "sim/plant_lanes.h"

#include <stdexcept>
#include <string>

namespace quadtune {

namespace {
// What the processor runs, read once (CPUID and the OS's saved register state, through the
// compiler's builtin): a property of the machine, not a setting.
bool has_avx2() {
#if defined(QUADTUNE_X86_LANES)
  static const bool yes = __builtin_cpu_supports("avx2");
  return yes;
#else
  return false;
#endif
}
bool has_avx512() {
#if defined(QUADTUNE_X86_LANES)
  static const bool yes = __builtin_cpu_supports("avx512f") && __builtin_cpu_supports("avx512dq") &&
                          __builtin_cpu_supports("fma");
  return yes;
#else
  return false;
#endif
}
}  // namespace

int machine_lanes() {
#if defined(QUADTUNE_X86_LANES)
  return has_avx512() ? 8 : has_avx2() ? 4 : 2;
#else
  return 1;
#endif
}

bool lanes_supported(int width) {
  switch (width) {
    case 1: return true;
#if defined(QUADTUNE_X86_LANES)
    case 2: return true;
#endif
    case 4: return has_avx2();
    case 8: return has_avx512();
    default: return false;
  }
}

void require_lanes(int width) {
  if (!lanes_supported(width))
    throw std::invalid_argument("lanes: width " + std::to_string(width) +
                                " is not supported on this processor (1, 2, 4 or 8 where its instruction "
                                "set is present; this one runs up to " + std::to_string(machine_lanes()) + ")");
}

void integrate_lanes(int width, int substeps, std::span<const LanePeriod> periods) {
  require_lanes(width);
  switch (width) {
    case 1:
      for (const LanePeriod& p : periods) {
        StateVectorT<double> s = Eigen::Map<const StateVectorT<double>>(p.state);
        integrate_period_t(*p.c, p.h, substeps, s);
        Eigen::Map<StateVectorT<double>>(p.state) = s;
      }
      return;
#if defined(QUADTUNE_X86_LANES)
    case 2: lanes_detail::integrate_sse2(periods, substeps); return;
    case 4: lanes_detail::integrate_avx2(periods, substeps); return;
    case 8: lanes_detail::integrate_avx512(periods, substeps); return;
#endif
    default: return;
  }
}

void position_lanes(int width, std::span<PositionLane> lanes) {
  require_lanes(width);
  switch (width) {
    case 1:
      for (PositionLane& p : lanes) {
        p.out = position_law_t(p.in);
        p.cos_tilt = tilt_cosine_t(p.true_phi, p.true_theta);
      }
      return;
#if defined(QUADTUNE_X86_LANES)
    case 2: lanes_detail::position_sse2(lanes); return;
    case 4: lanes_detail::position_avx2(lanes); return;
    case 8: lanes_detail::position_avx512(lanes); return;
#endif
    default: return;
  }
}

void noise_lanes(int width, std::span<NoiseLane> lanes) {
  require_lanes(width);
  switch (width) {
    case 1:
      for (NoiseLane& n : lanes)
        for (int p = 0; p < kNoisePerPeriod; p += 2) Rng::normal_pair_t<double>(n.rng->words(), n.z[p], n.z[p + 1]);
      return;
#if defined(QUADTUNE_X86_LANES)
    case 2: lanes_detail::noise_sse2(lanes); return;
    case 4: lanes_detail::noise_avx2(lanes); return;
    case 8: lanes_detail::noise_avx512(lanes); return;
#endif
    default: return;
  }
}

}  // namespace quadtune

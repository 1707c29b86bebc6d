// The lane kernel for xsimd::avx512f (sim/plant_lanes_impl.h), compiled with -mavx512f -mavx512dq
// -mfma (sim/CMakeLists.txt); integrate_lanes() calls it only where the processor has it.
#include "sim/plant_lanes_impl.h"

namespace quadtune::lanes_detail {

void integrate_avx512(std::span<const LanePeriod> periods, int substeps) {
  integrate_all<xsimd::avx512f>(periods, substeps);
}

void position_avx512(std::span<PositionLane> lanes) { position_all<xsimd::avx512f>(lanes); }
void noise_avx512(std::span<NoiseLane> lanes) { noise_all<xsimd::avx512f>(lanes); }

}  // namespace quadtune::lanes_detail

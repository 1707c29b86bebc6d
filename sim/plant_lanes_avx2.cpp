// The lane kernel for xsimd::avx2 (sim/plant_lanes_impl.h), compiled with -mavx2
// (sim/CMakeLists.txt); integrate_lanes() calls it only where the processor has it.
#include "sim/plant_lanes_impl.h"

namespace quadtune::lanes_detail {

void integrate_avx2(std::span<const LanePeriod> periods, int substeps) {
  integrate_all<xsimd::avx2>(periods, substeps);
}

void position_avx2(std::span<PositionLane> lanes) { position_all<xsimd::avx2>(lanes); }
void noise_avx2(std::span<NoiseLane> lanes) { noise_all<xsimd::avx2>(lanes); }

}  // namespace quadtune::lanes_detail

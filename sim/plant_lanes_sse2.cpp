// The lane kernel for xsimd::sse2 (sim/plant_lanes_impl.h), compiled with every x86-64 (no flags)
// (sim/CMakeLists.txt); integrate_lanes() calls it only where the processor has it.
#include "sim/plant_lanes_impl.h"

namespace quadtune::lanes_detail {

void integrate_sse2(std::span<const LanePeriod> periods, int substeps) {
  integrate_all<xsimd::sse2>(periods, substeps);
}

void position_sse2(std::span<PositionLane> lanes) { position_all<xsimd::sse2>(lanes); }
void noise_sse2(std::span<NoiseLane> lanes) { noise_all<xsimd::sse2>(lanes); }

}  // namespace quadtune::lanes_detail

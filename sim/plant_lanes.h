// Flights in lanes: W flights at once, in structure-of-arrays form, one flight per SIMD lane (xsimd
// batches: W = 2 with SSE2, 4 with AVX2, 8 with AVX-512) -- the plant of eq. (1)-(4) over a control
// period (integrate_lanes), the position stage of eq. (22)-(28) (position_lanes) and the period's
// measurement-noise draws (noise_lanes).
//
// A lane computes exactly the operations of the one-flight path: the same templates (the RK4 step
// of sim/plant.h, the law of sim/position_law.h, the polar method of sim/rng.h) and the same
// kernels for sin, cos, asin and log (sim/lane_math.h; libm for a lane outside their domains, as
// the double path does), only IEEE +, -, *, /, sqrt and bit operations (which SIMD and scalar
// units round alike) and no FMA contraction (-ffp-contract=off for the whole build). So a flight's
// results are bit-identical whatever its lane, its batch-mates and W (tests/sim/test_plant_lanes.cpp).
// Nothing crosses lanes: there is no horizontal operation.
//
// The widths are compiled in their own translation units with their instruction sets
// (sim/plant_lanes_*.cpp) and chosen at run time, so the binary still runs on any x86-64.
#pragma once

#include <span>

#include "sim/plant.h"
#include "sim/position_law.h"
#include "sim/rng.h"

namespace quadtune {

// One flight's period for the lanes: its coefficients (inputs held over the period), its control
// period h (s) and its state (the 12 doubles of a StateVector, StateIndex order), advanced in
// place. Plain pointers: the kernels' units use no Eigen code (see sim/plant_lanes_impl.h).
struct LanePeriod {
  const PeriodCoefficientsT<double>* c = nullptr;
  double h = 0.0;
  double* state = nullptr;
};

// The widest lane count this machine runs: 8 with AVX-512F/DQ (and FMA, which
// Eigen's headers require beside them), 4 with AVX2, 2 on any other
// x86-64 (SSE2), 1 on other processors.
int machine_lanes();

// Whether `width` can run here: 1 always, 2/4/8 when the processor has the instruction set.
bool lanes_supported(int width);

// Throws std::invalid_argument, naming this processor's widths, unless lanes_supported(width).
void require_lanes(int width);

// Advances every flight of `periods` over its control period in `substeps` RK4 steps (as
// integrate_period_t), `width` flights at a time; the last group is padded with copies of its first
// flight, whose results are dropped. Throws std::invalid_argument for a width not supported here.
void integrate_lanes(int width, int substeps, std::span<const LanePeriod> periods);

// One flight's position stage for the lanes: eq. (22)-(28) on its measurements (sim/position_law.h)
// and the cosine of its true tilt at t_k, for the requirement metrics. Plain doubles, no Eigen.
struct PositionLane {
  PositionLawIn<double> in{};
  double true_phi = 0.0, true_theta = 0.0;  // the state's roll and pitch (rad)
  PositionLawOut<double> out{};
  double cos_tilt = 0.0;  // tilt_cosine_t(true_phi, true_theta)
};

// The position stage of every flight of `lanes`, `width` at a time (out and cos_tilt written), with
// the bits of width 1 in every lane. Throws std::invalid_argument for a width not supported here.
void position_lanes(int width, std::span<PositionLane> lanes);

// One flight's measurement noise of a period for the lanes: the position and attitude draws of
// step 1 (x y z phi theta psi, N(0, 1)), three polar pairs from its stream (Rng::normal_pair_t).
inline constexpr int kNoisePerPeriod = 6;
struct NoiseLane {
  Rng* rng = nullptr;  // its stream; no pair half-drawn (has_spare() false)
  double z[kNoisePerPeriod] = {};
};

// The draws of every flight of `lanes`, `width` at a time, each lane exactly its stream's own
// (the double path's draws and words). Throws std::invalid_argument for a width not supported here.
void noise_lanes(int width, std::span<NoiseLane> lanes);

namespace lanes_detail {
// The widths' entry points, one per translation unit (sim/plant_lanes_sse2.cpp, _avx2.cpp,
// _avx512.cpp); integrate_lanes() picks one.
void integrate_sse2(std::span<const LanePeriod> periods, int substeps);
void integrate_avx2(std::span<const LanePeriod> periods, int substeps);
void integrate_avx512(std::span<const LanePeriod> periods, int substeps);
void position_sse2(std::span<PositionLane> lanes);
void position_avx2(std::span<PositionLane> lanes);
void position_avx512(std::span<PositionLane> lanes);
void noise_sse2(std::span<NoiseLane> lanes);
void noise_avx2(std::span<NoiseLane> lanes);
void noise_avx512(std::span<NoiseLane> lanes);
}  // namespace lanes_detail

}  // namespace quadtune

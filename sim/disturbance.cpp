#include "sim/disturbance.h"

#include <cmath>

namespace quadtune {

DisturbanceValue evaluate_disturbances(const std::vector<DisturbanceTerm>& terms, double t) {
  DisturbanceValue v;
  for (const auto& d : terms) {
    if (!(t > d.t_start && t < d.t_end)) continue;
    double x = d.amplitude;
    switch (d.shape) {
      case DisturbanceShape::kConstant: break;
      case DisturbanceShape::kSinCos: x *= std::sin(d.omega1 * t) * std::cos(d.omega2 * t); break;
      case DisturbanceShape::kSine: x *= std::sin(d.omega1 * t + d.phase); break;
    }
    switch (d.channel) {
      case DisturbanceChannel::kZ: v.d_z += x; break;
      case DisturbanceChannel::kPhi: v.d_torque[0] += x; break;
      case DisturbanceChannel::kTheta: v.d_torque[1] += x; break;
      case DisturbanceChannel::kPsi: v.d_torque[2] += x; break;
    }
  }
  return v;
}

std::vector<DisturbanceTerm> acting_disturbances(const std::vector<DisturbanceTerm>& terms,
                                                 const PlantParams& plant, AngularDisturbanceUnit unit) {
  std::vector<DisturbanceTerm> out = terms;
  for (auto& d : out) {
    if (std::isnan(d.angular_value) || d.channel == DisturbanceChannel::kZ) continue;
    const double I = d.channel == DisturbanceChannel::kPhi     ? plant.Ix
                     : d.channel == DisturbanceChannel::kTheta ? plant.Iy
                                                               : plant.Iz;
    d.amplitude = unit == AngularDisturbanceUnit::kTorque ? d.angular_value : d.angular_value * I;
  }
  return out;
}

std::vector<DisturbanceTerm> paper_disturbances(const PlantParams& plant) {
  const double g = plant.g;
  using C = DisturbanceChannel;
  using S = DisturbanceShape;
  constexpr double inf = std::numeric_limits<double>::infinity();
  return {
      {C::kZ, S::kConstant, 0.5 * g, 0, 0, 0, 30.0, 32.1},                      // eq. (43)
      {C::kZ, S::kConstant, -0.45 * g, 0, 0, 0, 55.0, 58.1},                    // eq. (44)
      {C::kPhi, S::kSinCos, 0.002 * plant.Ix, 1.0, 2.0, 0, -inf, inf, 0.002},   // eq. (45)
      {C::kTheta, S::kConstant, 0.002 * plant.Iy, 0, 0, 0, 20.0, 23.1, 0.002},  // eq. (46)
      {C::kPsi, S::kConstant, 0.105 * plant.Iz, 0, 0, 0, 40.0, 43.1, 0.105},    // eq. (47)
  };
}

}  // namespace quadtune

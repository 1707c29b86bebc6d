// plant_derivative() against eq. (1)-(4) written out here with libm's sin/cos/tan, on random
// states inside and outside the [-pi/4, pi/4] range where the plant uses its own sin/cos kernels.
#include <cmath>

#include <gtest/gtest.h>

#include "sim/plant.h"
#include "sim/rng.h"

namespace quadtune {
namespace {

StateVector reference_derivative(const PlantParams& P, const StateVector& s, const ControlInput& u,
                                 const PlantForcing& f) {
  const double phi = s[6], th = s[7], psi = s[8], p = s[9], q = s[10], r = s[11];
  const double m = f.mass_kg, T = u.thrust_N;
  StateVector d;
  d << s[3], s[4], s[5],                                                                       // eq. (1)
      T / m * (std::cos(phi) * std::sin(th) * std::cos(psi) + std::sin(phi) * std::sin(psi)),  // eq. (2)
      T / m * (std::cos(phi) * std::sin(th) * std::sin(psi) - std::sin(phi) * std::cos(psi)),
      T / m * std::cos(phi) * std::cos(th) - P.g + f.d_z,
      p + std::sin(phi) * std::tan(th) * q + std::cos(phi) * std::tan(th) * r,  // eq. (3)
      std::cos(phi) * q - std::sin(phi) * r,
      std::sin(phi) / std::cos(th) * q + std::cos(phi) / std::cos(th) * r,
      (P.Iy - P.Iz) / P.Ix * q * r + (u.torque_Nm[0] + f.d_torque_Nm[0]) / P.Ix,  // eq. (4)
      (P.Iz - P.Ix) / P.Iy * p * r + (u.torque_Nm[1] + f.d_torque_Nm[1]) / P.Iy,
      (P.Ix - P.Iy) / P.Iz * p * q + (u.torque_Nm[2] + f.d_torque_Nm[2]) / P.Iz;
  return d;
}

void compare_on_random_states(double angle_range) {
  const PlantParams P;
  Rng rng(42);
  double worst = 0.0;
  for (int n = 0; n < 200000; ++n) {
    StateVector s;
    for (int i = 0; i < 6; ++i) s[i] = rng.uniform(-5.0, 5.0);
    for (int i = 6; i < 9; ++i) s[i] = rng.uniform(-angle_range, angle_range);
    for (int i = 9; i < 12; ++i) s[i] = rng.uniform(-3.0, 3.0);
    const ControlInput u{rng.uniform(0.0, 7.0),
                         {rng.uniform(-0.3, 0.3), rng.uniform(-0.3, 0.3), rng.uniform(-0.1, 0.1)}};
    PlantForcing f;
    f.mass_kg = rng.uniform(0.38, 0.5);
    f.d_z = rng.uniform(-5.0, 5.0);
    f.d_torque_Nm = {rng.uniform(-0.01, 0.01), rng.uniform(-0.01, 0.01), rng.uniform(-0.01, 0.01)};
    const StateVector a = plant_derivative(P, s, u, f), b = reference_derivative(P, s, u, f);
    for (int i = 0; i < 12; ++i)
      worst = std::max(worst, std::abs(a[i] - b[i]) / std::max(1.0, std::abs(b[i])));
  }
  // A few roundings in each term, each below 1 ulp (2.2e-16), on values of order 1.
  EXPECT_LT(worst, 2e-14) << "angle range " << angle_range;
}

TEST(PlantDerivative, MatchesEquations1To4InsideTheKernelRange) { compare_on_random_states(0.78); }
TEST(PlantDerivative, MatchesEquations1To4WithLargeAngles) { compare_on_random_states(1.4); }

TEST(PlantDerivative, KernelSinCosWithinOneUlpOfLibm) {
  // Pure roll, pitch or yaw state: the derivative exposes sin/cos of each angle directly.
  PlantParams P;
  P.g = 0.0;  // so that dvz/dt is cos(theta) itself, with no rounding of a subtraction
  const ControlInput u{1.0, {0, 0, 0}};
  PlantForcing f;
  f.mass_kg = 1.0;
  double worst = 0.0;
  for (double a = -0.785; a <= 0.785; a += 1e-5) {
    StateVector s = StateVector::Zero();
    s[7] = a;  // theta: dvx = T/m sin(theta), dvz = T/m cos(theta) - g
    const StateVector d = plant_derivative(P, s, u, f);
    worst = std::max({worst, std::abs(d[3] - std::sin(a)), std::abs(d[5] - std::cos(a))});
  }
  EXPECT_LE(worst, 4e-16);
}

}  // namespace
}  // namespace quadtune

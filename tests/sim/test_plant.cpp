// Plant, paper eq. (1)-(4), and its RK4 integrator against closed-form cases: hover, free fall,
// pure torque, the gyroscopic coupling of eq. (4) with hand numbers, the disturbance inputs, and
// the observed order of convergence of RK4 on a nonlinear case.
#include <cmath>
#include <string>

#include <gtest/gtest.h>

#include "sim/plant.h"

namespace quadtune {
namespace {

constexpr double kG = 9.81;

StateVector hover_state() {
  StateVector s = StateVector::Zero();
  s[kX] = 1.0;
  s[kY] = -2.0;
  s[kZ] = 3.0;
  return s;
}

PlantForcing nominal_forcing(const PlantParams& p) {
  PlantForcing f;
  f.mass_kg = p.mass;
  return f;
}

TEST(PlantDerivative, HoverAtMgIsAnExactEquilibrium) {
  const PlantParams p;  // m = 0.429 kg, g = 9.81 m/s^2
  ControlInput u;
  u.thrust_N = p.mass * p.g;
  const StateVector d = plant_derivative(p, hover_state(), u, nominal_forcing(p));
  for (int i = 0; i < 12; ++i) EXPECT_EQ(d[i], 0.0) << "component " << i;
}

TEST(PlantIntegration, HoverStaysPutFor10s) {
  const PlantParams p;
  ControlInput u;
  u.thrust_N = p.mass * p.g;
  StateVector s = hover_state();
  const StateVector s0 = s;
  for (int k = 0; k < 1000; ++k) integrate_period(p, u, nominal_forcing(p), 0.01, 4, s);
  for (int i = 0; i < 12; ++i) EXPECT_NEAR(s[i], s0[i], 1e-12) << "component " << i;
}

TEST(PlantIntegration, FreeFallIsAParabola) {
  const PlantParams p;
  ControlInput u;  // T = 0, no torque
  StateVector s = StateVector::Zero();
  const double x0 = 0.5, y0 = -1.0, z0 = 10.0, vx0 = 0.3, vy0 = -0.2, vz0 = 3.0;
  s[kX] = x0;
  s[kY] = y0;
  s[kZ] = z0;
  s[kVx] = vx0;
  s[kVy] = vy0;
  s[kVz] = vz0;
  s[kPhi] = 0.2;
  s[kTheta] = -0.1;
  s[kPsi] = 0.7;  // attitude is irrelevant without thrust
  const double h = 0.01;
  for (int k = 1; k <= 300; ++k) {
    integrate_period(p, u, nominal_forcing(p), h, 2, s);
    const double t = k * h;
    ASSERT_NEAR(s[kZ], z0 + vz0 * t - 0.5 * kG * t * t, 1e-9) << "t = " << t;
    ASSERT_NEAR(s[kVz], vz0 - kG * t, 1e-9) << "t = " << t;
    ASSERT_NEAR(s[kX], x0 + vx0 * t, 1e-9);
    ASSERT_NEAR(s[kY], y0 + vy0 * t, 1e-9);
    ASSERT_NEAR(s[kVx], vx0, 1e-12);
    ASSERT_NEAR(s[kVy], vy0, 1e-12);
  }
}

// A constant torque on one axis from rest, the others zero: the coupling terms of eq. (4) vanish,
// so the rate grows linearly, omega(t) = tau t / I, and the angle quadratically, tau t^2 / (2 I),
// while the other two rates and angles stay exactly 0.
struct PureTorqueCase {
  int axis;  // 0 roll, 1 pitch, 2 yaw
};
class PureTorque : public ::testing::TestWithParam<PureTorqueCase> {};

TEST_P(PureTorque, RateIsTauTOverI) {
  const PlantParams p;
  const int a = GetParam().axis;
  const double I[3] = {p.Ix, p.Iy, p.Iz};
  const double tau = 1e-3;  // N m
  ControlInput u;
  u.thrust_N = p.mass * p.g;
  u.torque_Nm[a] = tau;
  StateVector s = StateVector::Zero();
  const double h = 0.01;
  for (int k = 1; k <= 50; ++k) {
    integrate_period(p, u, nominal_forcing(p), h, 4, s);
    const double t = k * h;
    for (int b = 0; b < 3; ++b) {
      if (b == a) {
        ASSERT_NEAR(s[kP + b], tau * t / I[b], 1e-12) << "axis " << b << " t = " << t;
        ASSERT_NEAR(s[kPhi + b], tau * t * t / (2.0 * I[b]), 1e-12) << "axis " << b << " t = " << t;
      } else {
        ASSERT_EQ(s[kP + b], 0.0) << "axis " << b;
        ASSERT_EQ(s[kPhi + b], 0.0) << "axis " << b;
      }
    }
  }
}
INSTANTIATE_TEST_SUITE_P(
    Axes, PureTorque, ::testing::Values(PureTorqueCase{0}, PureTorqueCase{1}, PureTorqueCase{2}),
    [](const auto& info) {
      return std::string(info.param.axis == 0 ? "Roll" : info.param.axis == 1 ? "Pitch" : "Yaw");
    });

TEST(PlantDerivative, GyroscopicCouplingOfEq4) {
  PlantParams p;
  p.Ix = 0.002;
  p.Iy = 0.003;
  p.Iz = 0.005;
  StateVector s = StateVector::Zero();
  s[kP] = 1.0;
  s[kQ] = 2.0;
  s[kR] = 3.0;
  ControlInput u;
  PlantForcing f = nominal_forcing(p);
  StateVector d = plant_derivative(p, s, u, f);
  // dp = (Iy - Iz)/Ix q r = (-0.002/0.002) * 6 = -6
  // dq = (Iz - Ix)/Iy p r = (0.003/0.003) * 3 = 3
  // dr = (Ix - Iy)/Iz p q = (-0.001/0.005) * 2 = -0.4
  EXPECT_NEAR(d[kP], -6.0, 1e-12);
  EXPECT_NEAR(d[kQ], 3.0, 1e-12);
  EXPECT_NEAR(d[kR], -0.4, 1e-12);
  // With torques (0.01, 0.02, 0.03) N m: + tau/I = +5, +6.666..., +6.
  u.torque_Nm = {0.01, 0.02, 0.03};
  d = plant_derivative(p, s, u, f);
  EXPECT_NEAR(d[kP], -6.0 + 5.0, 1e-12);
  EXPECT_NEAR(d[kQ], 3.0 + 20.0 / 3.0, 1e-12);
  EXPECT_NEAR(d[kR], -0.4 + 6.0, 1e-12);
  // At level attitude the Euler rates equal the body rates (eq. 3 with phi = theta = 0).
  EXPECT_NEAR(d[kPhi], 1.0, 1e-15);
  EXPECT_NEAR(d[kTheta], 2.0, 1e-15);
  EXPECT_NEAR(d[kPsi], 3.0, 1e-15);
}

TEST(PlantDerivative, TranslationAndKinematicsOfEq2And3) {
  const PlantParams p;
  StateVector s = StateVector::Zero();
  const double phi = 0.3, theta = -0.2, psi = 0.5, pr = 0.4, qr = -0.3, rr = 0.2;
  s[kVx] = 1.0;
  s[kVy] = 2.0;
  s[kVz] = 3.0;
  s[kPhi] = phi;
  s[kTheta] = theta;
  s[kPsi] = psi;
  s[kP] = pr;
  s[kQ] = qr;
  s[kR] = rr;
  ControlInput u;
  u.thrust_N = 5.0;
  PlantForcing f;
  f.mass_kg = 0.5;  // true mass, not p.mass: T/m = 10 m/s^2
  const StateVector d = plant_derivative(p, s, u, f);
  using std::cos, std::sin, std::tan;
  EXPECT_EQ(d[kX], 1.0);
  EXPECT_EQ(d[kY], 2.0);
  EXPECT_EQ(d[kZ], 3.0);
  EXPECT_NEAR(d[kVx], 10.0 * (cos(phi) * sin(theta) * cos(psi) + sin(phi) * sin(psi)), 1e-13);
  EXPECT_NEAR(d[kVy], 10.0 * (cos(phi) * sin(theta) * sin(psi) - sin(phi) * cos(psi)), 1e-13);
  EXPECT_NEAR(d[kVz], 10.0 * cos(phi) * cos(theta) - 9.81, 1e-13);
  EXPECT_NEAR(d[kPhi], pr + sin(phi) * tan(theta) * qr + cos(phi) * tan(theta) * rr, 1e-14);
  EXPECT_NEAR(d[kTheta], cos(phi) * qr - sin(phi) * rr, 1e-14);
  EXPECT_NEAR(d[kPsi], (sin(phi) * qr + cos(phi) * rr) / cos(theta), 1e-14);
  // Hand numbers for the first: 10 (cos .3 sin -.2 cos .5 + sin .3 sin .5) = 10 (-0.166561713... +
  // 0.141679934...)
  EXPECT_NEAR(d[kVx], -0.24881779183339836, 1e-12);
}

TEST(PlantDerivative, DzIsAnAccelerationNotAForce) {
  PlantParams p;
  StateVector s = StateVector::Zero();
  ControlInput u;  // T = 0: dv_z/dt = -g + d_z whatever the mass
  for (double m : {0.2, 0.429, 3.0}) {
    PlantForcing f;
    f.mass_kg = m;
    f.d_z = 1.7;
    const StateVector d = plant_derivative(p, s, u, f);
    EXPECT_NEAR(d[kVz], -9.81 + 1.7, 1e-15) << "mass " << m;
    EXPECT_EQ(d[kVx], 0.0);
    EXPECT_EQ(d[kVy], 0.0);
  }
  // Hover thrust plus d_z = 0.5 g (eq. 43) accelerates upwards at 0.5 g.
  ControlInput hover;
  hover.thrust_N = p.mass * p.g;
  PlantForcing f = nominal_forcing(p);
  f.d_z = 0.5 * 9.81;
  EXPECT_NEAR(plant_derivative(p, s, hover, f)[kVz], 4.905, 1e-15);
}

TEST(PlantDerivative, DisturbanceTorquesAddToAppliedTorques) {
  const PlantParams p;
  StateVector s = StateVector::Zero();
  ControlInput u;
  u.torque_Nm = {1e-3, -2e-3, 3e-3};
  PlantForcing f = nominal_forcing(p);
  f.d_torque_Nm = {4e-3, 5e-3, -6e-3};
  const StateVector d = plant_derivative(p, s, u, f);
  EXPECT_NEAR(d[kP], 5e-3 / p.Ix, 1e-12);
  EXPECT_NEAR(d[kQ], 3e-3 / p.Iy, 1e-12);
  EXPECT_NEAR(d[kR], -3e-3 / p.Iz, 1e-12);
}

TEST(PlantIntegration, TrueMassDecidesTheAcceleration) {
  // Thrust designed for the nominal mass on a 10 % heavier plant: dv_z/dt = g (1/1.1 - 1).
  const PlantParams p;
  ControlInput u;
  u.thrust_N = p.mass * p.g;
  PlantForcing f;
  f.mass_kg = 1.1 * p.mass;
  const StateVector d = plant_derivative(p, StateVector::Zero(), u, f);
  EXPECT_NEAR(d[kVz], 9.81 * (1.0 / 1.1 - 1.0), 1e-14);
}

// Integrates the nonlinear case over [0, 2] s with step dt.
StateVector nonlinear_flight(double dt) {
  PlantParams p;
  ControlInput u;
  u.thrust_N = 5.0;
  u.torque_Nm = {2e-4, -1e-4, 3e-4};
  PlantForcing f = nominal_forcing(p);
  f.d_z = 0.3;
  StateVector s = StateVector::Zero();
  s[kVx] = 0.5;
  s[kVy] = -0.2;
  s[kVz] = 0.1;
  s[kPhi] = 0.3;
  s[kTheta] = -0.2;
  s[kPsi] = 0.5;
  s[kP] = 0.4;
  s[kQ] = -0.3;
  s[kR] = 0.6;
  const int n = static_cast<int>(std::lround(2.0 / dt));
  for (int i = 0; i < n; ++i) rk4_step(p, u, f, dt, s);
  return s;
}

TEST(PlantIntegration, Rk4IsFourthOrder) {
  const StateVector ref = nonlinear_flight(2.0 / 20000.0);
  const double dt = 0.04;
  double err[3];
  for (int i = 0; i < 3; ++i) err[i] = (nonlinear_flight(dt / (1 << i)) - ref).norm();
  for (int i = 0; i < 2; ++i) {
    const double order = std::log2(err[i] / err[i + 1]);
    RecordProperty("order_" + std::to_string(i), std::to_string(order));
    EXPECT_GE(order, 3.8) << "dt " << dt / (1 << i) << " err " << err[i] << " -> " << err[i + 1];
    EXPECT_LE(order, 4.2) << "dt " << dt / (1 << i) << " err " << err[i] << " -> " << err[i + 1];
  }
}

TEST(PlantIntegration, IntegratePeriodIsSubstepsOfRk4) {
  const PlantParams p;
  ControlInput u;
  u.thrust_N = 4.0;
  u.torque_Nm = {1e-4, 2e-4, -1e-4};
  StateVector a = StateVector::Zero();
  a[kPhi] = 0.1;
  a[kQ] = 0.2;
  StateVector b = a;
  integrate_period(p, u, nominal_forcing(p), 0.01, 4, a);
  for (int i = 0; i < 4; ++i) rk4_step(p, u, nominal_forcing(p), 0.0025, b);
  for (int i = 0; i < 12; ++i) EXPECT_EQ(a[i], b[i]);
}

}  // namespace
}  // namespace quadtune

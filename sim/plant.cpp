#include "sim/plant.h"

#include <cmath>

namespace quadtune {

namespace {
// Constants of eq. (2)-(4) over one control period (inertia ratios, inverse inertias, T/m,
// angular accelerations from the held torques), computed once instead of in every RK4 stage.
struct PeriodCoefficients {
  double cx, cy, cz;  // (Iy - Iz)/Ix, (Iz - Ix)/Iy, (Ix - Iy)/Iz
  double a;           // T/m (m/s^2)
  double ax, ay, az;  // (tau + d)/I per axis (rad/s^2)
  double g, d_z;      // m/s^2
  PeriodCoefficients(const PlantParams& p, const ControlInput& u, const PlantForcing& f)
      : cx((p.Iy - p.Iz) / p.Ix), cy((p.Iz - p.Ix) / p.Iy), cz((p.Ix - p.Iy) / p.Iz),
        a(u.thrust_N / f.mass_kg), ax((u.torque_Nm[0] + f.d_torque_Nm[0]) / p.Ix),
        ay((u.torque_Nm[1] + f.d_torque_Nm[1]) / p.Iy), az((u.torque_Nm[2] + f.d_torque_Nm[2]) / p.Iz),
        g(p.g), d_z(f.d_z) {}
};

// sin and cos of the three Euler angles at once. The plant spends most of its time here (libm's
// sincos was 46 % of the 60 s conical flight), so while all three angles lie in [-pi/4, pi/4] --
// normal flight -- they are evaluated together, branch-free, with fdlibm's minimax kernels
// __kernel_sin/__kernel_cos (Sun fdlibm 5.3; within 4e-16 of libm on that interval, checked against
// libm by tests/test_plant_derivative.cpp); otherwise with libm. Measured: RK4 control period
// (4 substeps) 614 -> 500 ns, 60 s conical PID flight 4.8 -> 4.5 ms. Plain IEEE operations
// only (no FMA contraction), so every path gives the same bits on every run and thread.
inline void euler_sincos(double phi, double theta, double psi, double* sn, double* cs) {
  constexpr double kPio4 = 0.78539816339744830962;
  if (!(std::abs(phi) <= kPio4 && std::abs(theta) <= kPio4 && std::abs(psi) <= kPio4)) {
    sn[0] = std::sin(phi), cs[0] = std::cos(phi);
    sn[1] = std::sin(theta), cs[1] = std::cos(theta);
    sn[2] = std::sin(psi), cs[2] = std::cos(psi);
    return;
  }
  constexpr double S1 = -1.66666666666666324348e-01, S2 = 8.33333333332248946124e-03,
                   S3 = -1.98412698298579493134e-04, S4 = 2.75573137070700676789e-06,
                   S5 = -2.50507602534068634195e-08, S6 = 1.58969099521155010221e-10;
  constexpr double C1 = 4.16666666666666019037e-02, C2 = -1.38888888888741095749e-03,
                   C3 = 2.48015872894767294178e-05, C4 = -2.75573143513906633035e-07,
                   C5 = 2.08757232129817482790e-09, C6 = -1.13596475577881948265e-11;
  const double a[4] = {phi, theta, psi, 0.0};
  for (int i = 0; i < 4; ++i) {
    const double x = a[i];
    const double z = x * x;
    const double v = z * x;
    // The polynomials in z are evaluated in Estrin's form: the RK4 stages are sequential, so the
    // latency of this chain (not the operation count) sets the speed of the plant.
    const double z2 = z * z, z4 = z2 * z2;
    // __kernel_sin(x, 0, 0): x + v (S1 + z S2 + ... + z^5 S6)
    const double ps = (S1 + z * S2) + z2 * (S3 + z * S4) + z4 * (S5 + z * S6);
    sn[i] = x + v * ps;
    // __kernel_cos(x, 0) for |x| <= pi/4: with hz = z/2 and w = 1 - hz, w + ((1 - w - hz) + z r)
    const double r = z * ((C1 + z * C2) + z2 * (C3 + z * C4) + z4 * (C5 + z * C6));
    const double hz = 0.5 * z;
    const double w = 1.0 - hz;
    cs[i] = w + (((1.0 - w) - hz) + z * r);
  }
}

inline StateVector derivative(const PeriodCoefficients& c, const StateVector& s) {
  const double phi = s[kPhi], theta = s[kTheta], psi = s[kPsi];
  const double pr = s[kP], qr = s[kQ], rr = s[kR];
  double sn[4], cs[4];
  euler_sincos(phi, theta, psi, sn, cs);
  const double sphi = sn[0], cphi = cs[0], sth = sn[1], cth = cs[1], spsi = sn[2], cpsi = cs[2];
  const double inv_cth = 1.0 / cth;
  const double tth = sth * inv_cth;

  StateVector d;
  // eq. (1)
  d[kX] = s[kVx];
  d[kY] = s[kVy];
  d[kZ] = s[kVz];
  // eq. (2), with d_z added to dv_z/dt
  d[kVx] = c.a * (cphi * sth * cpsi + sphi * spsi);
  d[kVy] = c.a * (cphi * sth * spsi - sphi * cpsi);
  d[kVz] = c.a * cphi * cth - c.g + c.d_z;
  // eq. (3)
  d[kPhi] = pr + sphi * tth * qr + cphi * tth * rr;
  d[kTheta] = cphi * qr - sphi * rr;
  d[kPsi] = (sphi * qr + cphi * rr) * inv_cth;
  // eq. (4), torques plus disturbance torques
  d[kP] = c.cx * qr * rr + c.ax;
  d[kQ] = c.cy * pr * rr + c.ay;
  d[kR] = c.cz * pr * qr + c.az;
  return d;
}

inline void rk4(const PeriodCoefficients& c, double dt, StateVector& s) {
  const StateVector k1 = derivative(c, s);
  const StateVector k2 = derivative(c, s + (0.5 * dt) * k1);
  const StateVector k3 = derivative(c, s + (0.5 * dt) * k2);
  const StateVector k4 = derivative(c, s + dt * k3);
  s += (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4);
}
}  // namespace

StateVector plant_derivative(const PlantParams& p, const StateVector& s, const ControlInput& u,
                             const PlantForcing& f) {
  return derivative(PeriodCoefficients(p, u, f), s);
}

void rk4_step(const PlantParams& p, const ControlInput& u, const PlantForcing& f, double dt, StateVector& s) {
  rk4(PeriodCoefficients(p, u, f), dt, s);
}

void integrate_period(const PlantParams& p, const ControlInput& u, const PlantForcing& f, double h,
                      int substeps, StateVector& s) {
  const PeriodCoefficients c(p, u, f);
  const double dt = h / substeps;
  for (int i = 0; i < substeps; ++i) rk4(c, dt, s);
}

}  // namespace quadtune

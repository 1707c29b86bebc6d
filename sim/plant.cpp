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

inline StateVector derivative(const PeriodCoefficients& c, const StateVector& s) {
  const double phi = s[kPhi], theta = s[kTheta], psi = s[kPsi];
  const double pr = s[kP], qr = s[kQ], rr = s[kR];
  const double sphi = std::sin(phi), cphi = std::cos(phi);
  const double sth = std::sin(theta), cth = std::cos(theta);
  const double spsi = std::sin(psi), cpsi = std::cos(psi);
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

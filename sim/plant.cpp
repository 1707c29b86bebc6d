#include "sim/plant.h"

#include <cmath>

namespace quadtune {

StateVector plant_derivative(const PlantParams& p, const StateVector& s, const ControlInput& u,
                             const PlantForcing& f) {
  const double phi = s[kPhi], theta = s[kTheta], psi = s[kPsi];
  const double pr = s[kP], qr = s[kQ], rr = s[kR];
  const double sphi = std::sin(phi), cphi = std::cos(phi);
  const double sth = std::sin(theta), cth = std::cos(theta);
  const double spsi = std::sin(psi), cpsi = std::cos(psi);
  const double tth = sth / cth;
  const double a = u.thrust_N / f.mass_kg;  // T/m (m/s^2)

  StateVector d;
  // eq. (1)
  d[kX] = s[kVx];
  d[kY] = s[kVy];
  d[kZ] = s[kVz];
  // eq. (2), with d_z added to dv_z/dt
  d[kVx] = a * (cphi * sth * cpsi + sphi * spsi);
  d[kVy] = a * (cphi * sth * spsi - sphi * cpsi);
  d[kVz] = a * cphi * cth - p.g + f.d_z;
  // eq. (3)
  d[kPhi] = pr + sphi * tth * qr + cphi * tth * rr;
  d[kTheta] = cphi * qr - sphi * rr;
  d[kPsi] = (sphi * qr + cphi * rr) / cth;
  // eq. (4), torques plus disturbance torques
  d[kP] = (p.Iy - p.Iz) / p.Ix * qr * rr + (u.torque_Nm[0] + f.d_torque_Nm[0]) / p.Ix;
  d[kQ] = (p.Iz - p.Ix) / p.Iy * pr * rr + (u.torque_Nm[1] + f.d_torque_Nm[1]) / p.Iy;
  d[kR] = (p.Ix - p.Iy) / p.Iz * pr * qr + (u.torque_Nm[2] + f.d_torque_Nm[2]) / p.Iz;
  return d;
}

void rk4_step(const PlantParams& p, const ControlInput& u, const PlantForcing& f, double dt, StateVector& s) {
  const StateVector k1 = plant_derivative(p, s, u, f);
  const StateVector k2 = plant_derivative(p, s + (0.5 * dt) * k1, u, f);
  const StateVector k3 = plant_derivative(p, s + (0.5 * dt) * k2, u, f);
  const StateVector k4 = plant_derivative(p, s + dt * k3, u, f);
  s += (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4);
}

void integrate_period(const PlantParams& p, const ControlInput& u, const PlantForcing& f, double h,
                      int substeps, StateVector& s) {
  const double dt = h / substeps;
  for (int i = 0; i < substeps; ++i) rk4_step(p, u, f, dt, s);
}

}  // namespace quadtune

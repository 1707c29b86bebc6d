// Backstepping position and thrust controller, paper eq. (15)-(28).
//   e = p_ref - p_meas, de = v_ref - v_meas                                         eq. (5)-(6), (9), (12)
//   T   = m / (cos(phi) cos(theta)) * (az_ref + g + (1 + k5 k6) e_z + (k5 + k6) de_z)    eq. (22)
//   U_x = m / T * (ax_ref + (1 + k1 k2) e_x + (k1 + k2) de_x)                           eq. (23)
//   U_y = m / T * (ay_ref + (1 + k3 k4) e_y + (k3 + k4) de_y)                           eq. (24)
//   phi_r   = asin(U_x sin(psi_r) - U_y cos(psi_r))                                     eq. (27)
//   theta_r = asin((U_x cos(psi_r) + U_y sin(psi_r)) / cos(phi_r))                       eq. (28)
// phi, theta in eq. (22) are the measured angles; m is the nominal mass. Eq. (23)-(24) use T of
// eq. (22) before any saturation, floored at 1e-3 m g (only a free-fall demand reaches it). Where the arcsine
// argument leaves [-1, 1] it is clamped (the laws ask for more tilt than exists); saturation of T and the
// tilt limit are applied afterwards by the simulator and logged.
#pragma once

#include <string>

#include <Eigen/Core>

#include "sim/trajectory.h"

namespace quadtune {

struct PositionGains {
  double k1 = 2.0, k2 = 2.0;  // x channel (1/s), k in R+
  double k3 = 2.0, k4 = 2.0;  // y channel (1/s)
  double k5 = 2.0, k6 = 2.0;  // z channel (1/s)
  // Each gain finite and > 0 (the paper's k in R+); message names the gain.
  bool IsValid(std::string* error) const;
};

struct PositionCommand {
  double thrust_N = 0.0;      // T of eq. (22) (N), before saturation
  double Ux = 0.0, Uy = 0.0;  // virtual inputs of eq. (23)-(24)
  double phi_ref = 0.0;       // eq. (27) (rad), before the tilt limit
  double theta_ref = 0.0;     // eq. (28) (rad), before the tilt limit
};

PositionCommand backstepping(double mass_kg, double g, const PositionGains& k, const ReferencePoint& ref,
                             const Eigen::Vector3d& p_meas, const Eigen::Vector3d& v_meas, double phi_meas,
                             double theta_meas);

// The roll and pitch that point the thrust along (ax_ref, ay_ref, az_ref + g): eq. (27)-(28) with
// U = (ax_ref, ay_ref) / |a| and zero tracking error. Used to look the attitude reference ahead
// for the FEL input of eq. (29).
void feedforward_attitude(const ReferencePoint& ref, double g, double& phi_ref, double& theta_ref);

}  // namespace quadtune

#include "sim/backstepping.h"

#include <algorithm>
#include <cmath>

namespace quadtune {

bool PositionGains::IsValid(std::string* error) const {
  const double v[6] = {k1, k2, k3, k4, k5, k6};
  for (int i = 0; i < 6; ++i) {
    if (!std::isfinite(v[i]) || v[i] <= 0.0) {
      if (error)
        *error = "k" + std::to_string(i + 1) + " must be finite and > 0, got " + std::to_string(v[i]);
      return false;
    }
  }
  return true;
}

namespace {
double clamped_asin(double x) { return std::asin(std::clamp(x, -1.0, 1.0)); }

// eq. (27)-(28)
void desired_tilt(double Ux, double Uy, double psi_r, double& phi_r, double& theta_r) {
  const double s = std::sin(psi_r), c = std::cos(psi_r);
  phi_r = clamped_asin(Ux * s - Uy * c);
  theta_r = clamped_asin((Ux * c + Uy * s) / std::cos(phi_r));
}
}  // namespace

PositionCommand backstepping(double m, double g, const PositionGains& k, const ReferencePoint& ref,
                             const Eigen::Vector3d& p_meas, const Eigen::Vector3d& v_meas, double phi_meas,
                             double theta_meas) {
  const Eigen::Vector3d e = ref.pos - p_meas;
  const Eigen::Vector3d de = ref.vel - v_meas;
  PositionCommand c;
  c.thrust_N = m / (std::cos(phi_meas) * std::cos(theta_meas)) *
               (ref.acc.z() + g + (1.0 + k.k5 * k.k6) * e.z() + (k.k5 + k.k6) * de.z());  // eq. (22)
  // Eq. (23)-(24) divide by T. Where eq. (22) asks for no or negative thrust (a free-fall
  // demand), the tilt laws would flip sign or blow up; they use a floor of 1e-3 m g instead.
  const double T = std::max(c.thrust_N, 1e-3 * m * g);
  c.Ux = m / T * (ref.acc.x() + (1.0 + k.k1 * k.k2) * e.x() + (k.k1 + k.k2) * de.x());  // eq. (23)
  c.Uy = m / T * (ref.acc.y() + (1.0 + k.k3 * k.k4) * e.y() + (k.k3 + k.k4) * de.y());  // eq. (24)
  desired_tilt(c.Ux, c.Uy, ref.psi, c.phi_ref, c.theta_ref);
  return c;
}

void feedforward_attitude(const ReferencePoint& ref, double g, double& phi_ref, double& theta_ref) {
  const Eigen::Vector3d a(ref.acc.x(), ref.acc.y(), ref.acc.z() + g);
  const double n = a.norm();
  desired_tilt(a.x() / n, a.y() / n, ref.psi, phi_ref, theta_ref);
}

}  // namespace quadtune

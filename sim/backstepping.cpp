#include "sim/backstepping.h"

#include <algorithm>
#include <cmath>

#include "sim/position_law.h"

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

PositionCommand backstepping(double m, double g, const PositionGains& k, const ReferencePoint& ref,
                             const Eigen::Vector3d& p_meas, const Eigen::Vector3d& v_meas, double phi_meas,
                             double theta_meas) {
  PositionLawIn<double> in{m, g, {k.k1, k.k2, k.k3, k.k4, k.k5, k.k6}, {}, {}, {}, ref.psi, {}, {},
                           phi_meas, theta_meas};
  for (int i = 0; i < 3; ++i) {
    in.ref_pos[i] = ref.pos[i];
    in.ref_vel[i] = ref.vel[i];
    in.ref_acc[i] = ref.acc[i];
    in.pos[i] = p_meas[i];
    in.vel[i] = v_meas[i];
  }
  const PositionLawOut<double> out = position_law_t(in);
  return {out.thrust, out.ux, out.uy, out.phi_ref, out.theta_ref};
}

void feedforward_attitude(const ReferencePoint& ref, double g, double& phi_ref, double& theta_ref) {
  const Eigen::Vector3d a(ref.acc.x(), ref.acc.y(), ref.acc.z() + g);
  const double n = a.norm();
  desired_tilt_t(a.x() / n, a.y() / n, ref.psi, phi_ref, theta_ref);
}

}  // namespace quadtune

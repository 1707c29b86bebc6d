// The attitude-controller interface: PID (eq. 38), fuzzy gain-scheduled PID (paper ref. [5]) and
// feedback-error learning (eq. 29-39) all implement it. Each run constructs its own instance, so
// integrators, scheduled gains and network weights are per-run state, never shared.
#pragma once

#include <array>
#include <memory>
#include <span>
#include <string>
#include <vector>

namespace quadtune {

// Axis order everywhere: 0 = phi (roll), 1 = theta (pitch), 2 = psi (yaw).
using Axes = std::array<double, 3>;

struct AttitudeInput {
  double t = 0.0;     // time t_k (s)
  Axes ref{};         // alpha_r(k): phi_ref, theta_ref, psi_ref (rad)
  Axes ref_ahead1{};  // alpha_r(k+1): the reference one control step ahead (rad), eq. (29)
  Axes ref_ahead2{};  // alpha_r(k+2): two control steps ahead (rad), eq. (29)
  Axes meas{};        // measured phi, theta, psi (rad), true + noise
  // Measured Euler rates d(phi, theta, psi)/dt (rad/s): eq. (3) at the measured angles and the
  // gyro's body rates p, q, r (true + noise.rate_std). Read by attitude.derivative = "gyro" only.
  Axes euler_rate_meas{};
};

struct AttitudeOutput {
  Axes u_fb{};  // feedback (PID or fuzzy-PID) part of the torque command (N m)
  Axes u_nn{};  // neural (FEL) part (N m); 0 for controllers without one
};

class AttitudeController {
 public:
  virtual ~AttitudeController() = default;
  // One control step k. The command before saturation is u_fb + u_nn (eq. 39).
  virtual AttitudeOutput update(const AttitudeInput& in) = 0;
  // Names of extra per-step log columns (fixed for the controller's lifetime).
  virtual std::vector<std::string> extra_column_names() const { return {}; }
  // Values of those columns after the last update(); out.size() == extra_column_names().size().
  virtual void extra_values(std::span<double> /*out*/) const {}
};

}  // namespace quadtune

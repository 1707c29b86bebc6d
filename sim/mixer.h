// The rotor mixer: per-rotor commands -> the thrust T and torques tau_phi, tau_theta, tau_psi of
// eq. (2) and (4). The paper gives u = [T tau_phi tau_theta tau_psi] directly and has no mixer;
// this is the standard quadrotor allocation (e.g. Mahony, Kumar and Corke, IEEE RAM 2012, eq. 4)
// so that `identify` can read logs of motor commands. The simulator never calls it (it applies T
// and tau); tests/data/make_export_log.sh inverts it to write a simulated flight's rotor speeds.
//
// Rotor i (1..4) turns at omega_i (rad/s) and gives thrust f_i = k_T omega_i^2 along z_B and a drag
// torque k_D omega_i^2 about z_B opposite to its spin. Body frame of the paper: x_B forward, y_B
// left, z_B up. Rotors are numbered counter-clockwise seen from above:
//   layout "+": 1 front (+x_B), 2 left (+y_B), 3 rear, 4 right; 1 and 3 spin clockwise.
//     T = sum f_i, tau_phi = l (f2 - f4), tau_theta = l (f3 - f1),
//     tau_psi = k_D (w1^2 - w2^2 + w3^2 - w4^2)
//   layout "x": 1 front-left, 2 rear-left, 3 rear-right, 4 front-right, each l from the centre on
//     the diagonals (d = l / sqrt 2 from each axis); 1 and 3 spin clockwise.
//     T = sum f_i, tau_phi = d (f1 + f2 - f3 - f4), tau_theta = d (f2 + f3 - f1 - f4),
//     tau_psi = k_D (w1^2 - w2^2 + w3^2 - w4^2)
// (a clockwise rotor has its angular momentum along -z_B; its drag torque on the body is +z_B.)
// Normalised commands c in [0, 1] become speeds by the command-to-speed curve
//   omega = c0 + c1 c + c2 c^2  (rad/s).
// Every output is linear in k_T (T, tau_phi, tau_theta), k_T l (the two tilt torques) and k_D
// (tau_psi) at fixed speeds, which is how identify fits them (tuning/identify.h).
#pragma once

#include <array>
#include <optional>
#include <string_view>

#include "sim/plant.h"

namespace quadtune {

enum class RotorLayout { kX, kPlus };
inline std::string_view to_string(RotorLayout l) { return l == RotorLayout::kX ? "x" : "+"; }
inline std::optional<RotorLayout> rotor_layout_from_string(std::string_view s) {
  if (s == "x") return RotorLayout::kX;
  if (s == "+") return RotorLayout::kPlus;
  return std::nullopt;
}

// Values: the AR.Drone 2.0 of the UFES/UFV model (/work/shared/reference/domain-notes.md), except
// the command curve, which is assumed.
struct RotorParams {
  RotorLayout layout = RotorLayout::kX;  // the AR.Drone 2.0 flies as an x
  double arm_length_m = 0.1785;          // l: centre to rotor axis (m)
  double thrust_coefficient = 8.048e-6;  // k_T (N/(rad/s)^2)
  double drag_coefficient = 2.423e-7;    // k_D (N m/(rad/s)^2)
  // c0, c1, c2 of omega = c0 + c1 c + c2 c^2 (rad/s) for normalised commands. Assumed: linear,
  // full command 600 rad/s (hover of the 0.429 kg AR.Drone at c = 0.60).
  std::array<double, 3> command_to_speed = {0.0, 600.0, 0.0};
};

// omega (rad/s) of a normalised command by the curve.
inline double command_speed(const RotorParams& r, double command) {
  const auto& c = r.command_to_speed;
  return c[0] + (c[1] + c[2] * command) * command;
}

// T, tau of four rotor speeds (rad/s), as above.
inline ControlInput mix_rotor_speeds(const RotorParams& r, const std::array<double, 4>& omega) {
  std::array<double, 4> w2{};
  for (int i = 0; i < 4; ++i) w2[i] = omega[i] * omega[i];
  const double kt = r.thrust_coefficient;
  ControlInput u;
  u.thrust_N = kt * (w2[0] + w2[1] + w2[2] + w2[3]);
  if (r.layout == RotorLayout::kPlus) {
    u.torque_Nm[0] = kt * r.arm_length_m * (w2[1] - w2[3]);
    u.torque_Nm[1] = kt * r.arm_length_m * (w2[2] - w2[0]);
  } else {
    const double d = r.arm_length_m * 0.70710678118654752440;  // l / sqrt 2
    u.torque_Nm[0] = kt * d * (w2[0] + w2[1] - w2[2] - w2[3]);
    u.torque_Nm[1] = kt * d * (w2[1] + w2[2] - w2[0] - w2[3]);
  }
  u.torque_Nm[2] = r.drag_coefficient * (w2[0] - w2[1] + w2[2] - w2[3]);
  return u;
}

}  // namespace quadtune

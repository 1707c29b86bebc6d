// The rotor mixer (sim/mixer.h) against values computed by hand for both layouts, and the
// command-to-speed curve.
#include <cmath>

#include <gtest/gtest.h>

#include "sim/mixer.h"

namespace quadtune {
namespace {

// Speeds whose squares are 1e5, 2e5, 3e5, 4e5 (rad/s)^2; k_T 1e-5, k_D 1e-7, l 0.2 m.
RotorParams hand_rotors(RotorLayout layout) {
  RotorParams r;
  r.layout = layout;
  r.thrust_coefficient = 1e-5;
  r.drag_coefficient = 1e-7;
  r.arm_length_m = 0.2;
  return r;
}
const std::array<double, 4> kOmega = {std::sqrt(1e5), std::sqrt(2e5), std::sqrt(3e5), std::sqrt(4e5)};

// T, tau_phi, tau_theta, tau_psi of kOmega through `layout`, against the values by hand.
void expect_mixed(RotorLayout layout, const std::array<double, 4>& by_hand) {
  const ControlInput u = mix_rotor_speeds(hand_rotors(layout), kOmega);
  const double got[4] = {u.thrust_N, u.torque_Nm[0], u.torque_Nm[1], u.torque_Nm[2]};
  for (int i = 0; i < 4; ++i) EXPECT_NEAR(got[i], by_hand[i], 1e-9) << to_string(layout) << " output " << i;
}

TEST(Mixer, PlusLayoutByHand) {
  // f = 1, 2, 3, 4 N. T = 10 N; tau_phi = l (f2 - f4) = 0.2 (2 - 4) = -0.4 N m;
  // tau_theta = l (f3 - f1) = 0.2 (3 - 1) = 0.4 N m; tau_psi = k_D (1 - 2 + 3 - 4) 1e5 = -0.02 N m.
  expect_mixed(RotorLayout::kPlus, {10.0, -0.4, 0.4, -0.02});
}

TEST(Mixer, XLayoutByHand) {
  // d = 0.2 / sqrt 2 = 0.14142136 m. tau_phi = d (f1 + f2 - f3 - f4) = d (3 - 7) = -0.56568542;
  // tau_theta = d (f2 + f3 - f1 - f4) = d (5 - 5) = 0; tau_psi as for "+".
  expect_mixed(RotorLayout::kX, {10.0, -0.565685425, 0.0, -0.02});
  // Front-left (1) and rear-left (2) faster than the right pair: a positive roll torque (x_B
  // forward, y_B left, z_B up); the rear pair faster: a positive pitch torque (nose down).
  const ControlInput roll = mix_rotor_speeds(hand_rotors(RotorLayout::kX), {400.0, 400.0, 300.0, 300.0});
  EXPECT_GT(roll.torque_Nm[0], 0.0);
  EXPECT_NEAR(roll.torque_Nm[1], 0.0, 1e-12);
  const ControlInput pitch = mix_rotor_speeds(hand_rotors(RotorLayout::kX), {300.0, 400.0, 400.0, 300.0});
  EXPECT_GT(pitch.torque_Nm[1], 0.0);
  EXPECT_NEAR(pitch.torque_Nm[0], 0.0, 1e-12);
}

TEST(Mixer, HoverOfTheArDroneAndTheCommandCurve) {
  const RotorParams r;  // the AR.Drone 2.0 defaults
  const double omega = std::sqrt(0.429 * 9.81 / (4.0 * r.thrust_coefficient));  // 361.5 rad/s
  const ControlInput u = mix_rotor_speeds(r, {omega, omega, omega, omega});
  EXPECT_NEAR(u.thrust_N, 0.429 * 9.81, 1e-12);
  for (int a = 0; a < 3; ++a) EXPECT_NEAR(u.torque_Nm[a], 0.0, 1e-15);
  RotorParams c;
  c.command_to_speed = {10.0, 500.0, 100.0};
  EXPECT_DOUBLE_EQ(command_speed(c, 0.0), 10.0);
  EXPECT_DOUBLE_EQ(command_speed(c, 0.5), 10.0 + 250.0 + 25.0);
  EXPECT_DOUBLE_EQ(command_speed(c, 1.0), 610.0);
  EXPECT_EQ(rotor_layout_from_string("+"), RotorLayout::kPlus);
  EXPECT_EQ(rotor_layout_from_string("x"), RotorLayout::kX);
  EXPECT_FALSE(rotor_layout_from_string("X"));
}

}  // namespace
}  // namespace quadtune

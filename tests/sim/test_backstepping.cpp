// Backstepping position controller, paper eq. (22)-(28), against hand-computed values, and the
// attitude inversion (27)-(28) as the inverse of (25)-(26).
#include <cmath>
#include <limits>
#include <string>

#include <gtest/gtest.h>

#include "sim/backstepping.h"
#include "sim/rng.h"

namespace quadtune {
namespace {

// The hand-computed state:
//   m = 0.5 kg, g = 9.81, k1..k6 = 1, 2, 3, 0.5, 2, 1.5
//   ref: pos (1, 2, 3), vel (0.1, -0.2, 0.3), acc (0.05, -0.04, 0.2), psi_r = 0.3
//   meas: pos (0.9, 2.1, 2.8), vel (0.2, -0.1, 0.1), phi = 0.1, theta = -0.05
//   e = ref - meas = (0.1, -0.1, 0.2), de = (-0.1, -0.1, 0.2)
struct HandCase {
  PositionGains k{1.0, 2.0, 3.0, 0.5, 2.0, 1.5};
  ReferencePoint ref;
  Eigen::Vector3d p{0.9, 2.1, 2.8}, v{0.2, -0.1, 0.1};
  double phi = 0.1, theta = -0.05;
  HandCase() {
    ref.pos = {1.0, 2.0, 3.0};
    ref.vel = {0.1, -0.2, 0.3};
    ref.acc = {0.05, -0.04, 0.2};
    ref.psi = 0.3;
  }
  PositionCommand run() const { return backstepping(0.5, 9.81, k, ref, p, v, phi, theta); }
};

TEST(Backstepping, ThrustMatchesEq22ByHand) {
  const HandCase c;
  const PositionCommand out = c.run();
  // az_r + g + (1 + k5 k6) e_z + (k5 + k6) de_z = 0.2 + 9.81 + 4 * 0.2 + 3.5 * 0.2 = 11.51
  // cos(0.1) cos(-0.05) = 0.99500416527802582 * 0.99875026039496628 = 0.99376066916550430
  // T = 0.5 / 0.9937606691655043 * 11.51 = 5.7911327934045485 N
  EXPECT_NEAR(out.thrust_N, 0.5 / (std::cos(0.1) * std::cos(-0.05)) * 11.51, 1e-12);
  EXPECT_NEAR(out.thrust_N, 5.7911327934045485, 1e-12);
}

TEST(Backstepping, VirtualInputsMatchEq23And24ByHand) {
  const HandCase c;
  const PositionCommand out = c.run();
  const double T = 5.7911327934045485;
  // Ux = m/T (ax_r + (1 + k1 k2) e_x + (k1 + k2) de_x) = m/T (0.05 + 3 * 0.1 + 3 * (-0.1)) = m/T * 0.05
  // Uy = m/T (ay_r + (1 + k3 k4) e_y + (k3 + k4) de_y) = m/T (-0.04 + 2.5 * (-0.1) + 3.5 * (-0.1)) = m/T *
  // (-0.64)
  EXPECT_NEAR(out.Ux, 0.5 / T * 0.05, 1e-14);
  EXPECT_NEAR(out.Uy, 0.5 / T * -0.64, 1e-14);
  EXPECT_NEAR(out.Ux, 0.004316944696635552, 1e-14);
  EXPECT_NEAR(out.Uy, -0.05525689211693508, 1e-14);
}

TEST(Backstepping, DesiredAnglesMatchEq27And28ByHand) {
  const HandCase c;
  const PositionCommand out = c.run();
  const double Ux = 0.004316944696635552, Uy = -0.05525689211693508, psi = 0.3;
  // phi_r = asin(Ux sin(psi) - Uy cos(psi)); theta_r = asin((Ux cos(psi) + Uy sin(psi)) / cos(phi_r))
  const double phi_r = std::asin(Ux * std::sin(psi) - Uy * std::cos(psi));
  const double theta_r = std::asin((Ux * std::cos(psi) + Uy * std::sin(psi)) / std::cos(phi_r));
  EXPECT_NEAR(out.phi_ref, phi_r, 1e-13);
  EXPECT_NEAR(out.theta_ref, theta_r, 1e-13);
  EXPECT_NEAR(out.phi_ref, 0.05409104280974898, 1e-13);
  EXPECT_NEAR(out.theta_ref, -0.012223575097800725, 1e-13);
}

TEST(Backstepping, HoverAtReferenceNeedsWeightAndNoTilt) {
  ReferencePoint ref;
  ref.pos = {1, 2, 3};
  const PositionCommand out = backstepping(0.429, 9.81, PositionGains{}, ref, {1, 2, 3}, {0, 0, 0}, 0.0, 0.0);
  EXPECT_NEAR(out.thrust_N, 0.429 * 9.81, 1e-14);
  EXPECT_EQ(out.Ux, 0.0);
  EXPECT_EQ(out.Uy, 0.0);
  EXPECT_EQ(out.phi_ref, 0.0);
  EXPECT_EQ(out.theta_ref, 0.0);
}

TEST(Backstepping, ArcsineArgumentIsClampedNotNan) {
  ReferencePoint ref;
  ref.acc = {50.0, 0.0, 0.0};  // Ux = 50 / 9.81 > 1 with psi_r = pi/2: phi_r argument > 1
  ref.psi = 1.5707963267948966;
  const PositionCommand out = backstepping(0.429, 9.81, PositionGains{}, ref, {0, 0, 0}, {0, 0, 0}, 0.0, 0.0);
  EXPECT_TRUE(std::isfinite(out.phi_ref));
  EXPECT_TRUE(std::isfinite(out.theta_ref));
  EXPECT_NEAR(out.phi_ref, 1.5707963267948966, 1e-12);
}

// eq. (25)-(26): the virtual inputs an attitude (phi_r, theta_r, psi_r) produces.
void forward_25_26(double phi, double theta, double psi, double& Ux, double& Uy) {
  Ux = std::cos(phi) * std::sin(theta) * std::cos(psi) + std::sin(phi) * std::sin(psi);
  Uy = std::cos(phi) * std::sin(theta) * std::sin(psi) - std::sin(phi) * std::cos(psi);
}

TEST(Backstepping, Eq27And28InvertEq25And26) {
  // With zero tracking error, level measured attitude and az_r = 0, eq. (22) gives T = m g and
  // eq. (23)-(24) give Ux = ax_r / g, Uy = ay_r / g: choose ax_r = g Ux_r, ay_r = g Uy_r.
  Rng rng(20240611);
  const double m = 0.429, g = 9.81;
  for (int i = 0; i < 200; ++i) {
    const double phi = rng.uniform(-0.5, 0.5), theta = rng.uniform(-0.5, 0.5), psi = rng.uniform(-3.1, 3.1);
    double Ux, Uy;
    forward_25_26(phi, theta, psi, Ux, Uy);
    ReferencePoint ref;
    ref.pos = {0.3, -0.7, 2.0};
    ref.acc = {g * Ux, g * Uy, 0.0};
    ref.psi = psi;
    const PositionCommand out = backstepping(m, g, PositionGains{}, ref, ref.pos, ref.vel, 0.0, 0.0);
    ASSERT_NEAR(out.Ux, Ux, 1e-14);
    ASSERT_NEAR(out.Uy, Uy, 1e-14);
    ASSERT_NEAR(out.phi_ref, phi, 1e-12) << "phi " << phi << " theta " << theta << " psi " << psi;
    ASSERT_NEAR(out.theta_ref, theta, 1e-12) << "phi " << phi << " theta " << theta << " psi " << psi;
  }
}

TEST(FeedforwardAttitude, RecoversTheAttitudeThatPointsTheThrust) {
  // The thrust direction of attitude (phi, theta, psi) is n = (Ux_r, Uy_r, cos(phi) cos(theta)), a
  // unit vector (eq. 2, 25-26). An acceleration a = c n - (0, 0, g) with c > 0 asks for that attitude.
  Rng rng(7);
  const double g = 9.81;
  for (int i = 0; i < 200; ++i) {
    const double phi = rng.uniform(-0.5, 0.5), theta = rng.uniform(-0.5, 0.5), psi = rng.uniform(-3.1, 3.1);
    const double c = rng.uniform(5.0, 15.0);
    double Ux, Uy;
    forward_25_26(phi, theta, psi, Ux, Uy);
    const double nz = std::cos(phi) * std::cos(theta);
    ReferencePoint ref;
    ref.acc = {c * Ux, c * Uy, c * nz - g};
    ref.psi = psi;
    double phi_r = 99, theta_r = 99;
    feedforward_attitude(ref, g, phi_r, theta_r);
    ASSERT_NEAR(phi_r, phi, 1e-12);
    ASSERT_NEAR(theta_r, theta, 1e-12);
  }
}

TEST(PositionGains, DefaultIsValid) {
  std::string err = "untouched";
  EXPECT_TRUE(PositionGains{}.IsValid(&err));
  EXPECT_TRUE(PositionGains{}.IsValid(nullptr));
}

TEST(PositionGains, RejectsZeroNegativeAndNonFiniteNamingTheGain) {
  const double bad[] = {0.0, -1.0, std::numeric_limits<double>::quiet_NaN(),
                        std::numeric_limits<double>::infinity()};
  for (int i = 0; i < 6; ++i) {
    for (double b : bad) {
      PositionGains k;
      double* ks[6] = {&k.k1, &k.k2, &k.k3, &k.k4, &k.k5, &k.k6};
      *ks[i] = b;
      std::string err;
      EXPECT_FALSE(k.IsValid(&err)) << "k" << i + 1 << " = " << b;
      EXPECT_NE(err.find("k" + std::to_string(i + 1)), std::string::npos) << err;
      EXPECT_FALSE(k.IsValid(nullptr));
    }
  }
}

}  // namespace
}  // namespace quadtune

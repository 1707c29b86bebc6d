// Disturbances of paper eq. (43)-(47) through paper_disturbances(): values inside, outside and at
// the boundaries of the open windows, and the always-on roll term.
#include <cmath>
#include <limits>

#include <gtest/gtest.h>

#include "sim/disturbance.h"

namespace quadtune {
namespace {

const PlantParams kPlant;  // Ix 2.237568e-3, Iy 2.985236e-3, Iz 4.80374e-3 kg m^2, g = 9.81

double roll(double t) { return 0.002 * 2.237568e-3 * std::sin(t) * std::cos(2.0 * t); }  // eq. (45), times Ix

TEST(PaperDisturbances, ZWindowsOfEq43And44) {
  const auto d = paper_disturbances(kPlant);
  // eq. (43): d_z = 0.5 g = 4.905 m/s^2 for 30 < t < 32.1; eq. (44): -0.45 g = -4.4145 m/s^2 for 55 < t
  // < 58.1.
  struct {
    double t, dz;
  } cases[] = {
      {0.0, 0.0},        {29.99, 0.0},    {30.0, 0.0},        {30.0 + 1e-9, 4.905}, {31.0, 4.905},
      {32.0999, 4.905},  {32.1, 0.0},     {32.2, 0.0},        {45.0, 0.0},          {55.0, 0.0},
      {55.001, -4.4145}, {56.5, -4.4145}, {58.0999, -4.4145}, {58.1, 0.0},          {60.0, 0.0},
  };
  for (const auto& c : cases) EXPECT_NEAR(evaluate_disturbances(d, c.t).d_z, c.dz, 1e-12) << "t = " << c.t;
}

TEST(PaperDisturbances, PitchAndYawWindowsOfEq46And47) {
  const auto d = paper_disturbances(kPlant);
  // eq. (46): 0.002 (rad/s^2, read as an angular acceleration) -> torque 0.002 Iy for 20 < t < 23.1.
  // eq. (47): 0.105 -> torque 0.105 Iz for 40 < t < 43.1.
  const double pitch = 0.002 * 2.985236e-3, yaw = 0.105 * 4.80374e-3;
  struct {
    double t, pitch, yaw;
  } cases[] = {
      {10.0, 0.0, 0.0}, {20.0, 0.0, 0.0},   {20.001, pitch, 0.0}, {23.0999, pitch, 0.0}, {23.1, 0.0, 0.0},
      {40.0, 0.0, 0.0}, {40.001, 0.0, yaw}, {43.0999, 0.0, yaw},  {43.1, 0.0, 0.0},      {50.0, 0.0, 0.0},
  };
  for (const auto& c : cases) {
    const DisturbanceValue v = evaluate_disturbances(d, c.t);
    EXPECT_NEAR(v.d_torque[1], c.pitch, 1e-15) << "t = " << c.t;
    EXPECT_NEAR(v.d_torque[2], c.yaw, 1e-15) << "t = " << c.t;
  }
  EXPECT_NEAR(yaw, 5.043927e-4, 1e-12);
}

TEST(PaperDisturbances, RollTermOfEq45IsAlwaysOn) {
  const auto d = paper_disturbances(kPlant);
  for (double t : {-5.0, 0.0, 0.3, 1.0, 7.7, 20.5, 30.0, 32.1, 41.0, 59.99, 1000.0}) {
    const DisturbanceValue v = evaluate_disturbances(d, t);
    EXPECT_NEAR(v.d_torque[0], roll(t), 1e-18) << "t = " << t;
  }
  // Hand value at t = 1: 0.002 * Ix * sin(1) cos(2) = 0.002 * 2.237568e-3 * 0.8414709848 * (-0.4161468365)
  EXPECT_NEAR(evaluate_disturbances(d, 1.0).d_torque[0], -1.5670829343401347e-6, 1e-18);
}

TEST(PaperDisturbances, ScaleWithThePlantGivenToThem) {
  PlantParams p;
  p.g = 10.0;
  p.Ix = 1.0;
  p.Iy = 2.0;
  p.Iz = 4.0;
  const auto d = paper_disturbances(p);
  EXPECT_NEAR(evaluate_disturbances(d, 31.0).d_z, 5.0, 1e-12);
  EXPECT_NEAR(evaluate_disturbances(d, 56.0).d_z, -4.5, 1e-12);
  EXPECT_NEAR(evaluate_disturbances(d, 21.0).d_torque[1], 0.004, 1e-15);
  EXPECT_NEAR(evaluate_disturbances(d, 41.0).d_torque[2], 0.42, 1e-15);
  EXPECT_NEAR(evaluate_disturbances(d, 1.0).d_torque[0], 0.002 * std::sin(1.0) * std::cos(2.0), 1e-15);
}

TEST(EvaluateDisturbances, ShapesSumAndOpenWindows) {
  std::vector<DisturbanceTerm> terms;
  DisturbanceTerm a;
  a.channel = DisturbanceChannel::kPhi;
  a.shape = DisturbanceShape::kSine;
  a.amplitude = 2.0;
  a.omega1 = 3.0;
  a.phase = 0.5;
  terms.push_back(a);
  DisturbanceTerm b;  // constant on phi too: the two add
  b.channel = DisturbanceChannel::kPhi;
  b.amplitude = -0.25;
  b.t_start = 1.0;
  b.t_end = 2.0;
  terms.push_back(b);
  DisturbanceTerm c;
  c.channel = DisturbanceChannel::kZ;
  c.amplitude = 1.5;
  c.t_end = 0.5;  // from -inf
  terms.push_back(c);
  auto v = evaluate_disturbances(terms, 1.5);
  EXPECT_NEAR(v.d_torque[0], 2.0 * std::sin(4.5 + 0.5) - 0.25, 1e-15);
  EXPECT_EQ(v.d_z, 0.0);
  EXPECT_EQ(v.d_torque[1], 0.0);
  v = evaluate_disturbances(terms, 1.0);  // b's window is open at 1.0
  EXPECT_NEAR(v.d_torque[0], 2.0 * std::sin(3.5), 1e-15);
  v = evaluate_disturbances(terms, -1e6);
  EXPECT_EQ(v.d_z, 1.5);
  v = evaluate_disturbances(terms, 0.5);
  EXPECT_EQ(v.d_z, 0.0);
  v = evaluate_disturbances({}, 3.0);
  EXPECT_EQ(v.d_z, 0.0);
  for (double x : v.d_torque) EXPECT_EQ(x, 0.0);
}

}  // namespace
}  // namespace quadtune

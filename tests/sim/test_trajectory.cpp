// Reference trajectories: analytic velocity and acceleration against central finite differences
// of position and velocity; the conical trajectory against paper eq. (48)-(51) at hand-picked
// times; the square's vertices; waypoint validation and holding outside the time range.
#include <cmath>
#include <numbers>
#include <stdexcept>
#include <vector>

#include <gtest/gtest.h>

#include "sim/trajectory.h"

namespace quadtune {
namespace {

constexpr double kPi = std::numbers::pi;

// Central differences with step d: |error| ~ d^2 |f'''| / 6 + eps |f| / d.
void expect_derivatives_match_fd(const Trajectory& tr, double t, double tol, double d = 1e-5) {
  const ReferencePoint r = tr.at(t), rp = tr.at(t + d), rm = tr.at(t - d);
  const Eigen::Vector3d fd_vel = (rp.pos - rm.pos) / (2.0 * d);
  const Eigen::Vector3d fd_acc = (rp.vel - rm.vel) / (2.0 * d);
  for (int i = 0; i < 3; ++i) {
    EXPECT_NEAR(r.vel[i], fd_vel[i], tol) << "vel[" << i << "] at t = " << t;
    EXPECT_NEAR(r.acc[i], fd_acc[i], tol) << "acc[" << i << "] at t = " << t;
  }
}

TEST(ConicalTrajectory, DerivativesMatchFiniteDifferences) {
  const ConicalTrajectory tr{ConicalParams{}};
  for (double t = 0.013; t < 60.0; t += 0.737) expect_derivatives_match_fd(tr, t, 1e-6);
}

TEST(ConicalTrajectory, MatchesEq48To51AtHandPickedTimes) {
  const ConicalTrajectory tr{
      ConicalParams{}};  // x = 0.2 t sin(t/3), y = 0.2 t cos(t/3), z = 0.8 t + 2, psi = 0.0873 sin(t/3)
  // t = 0: x = 0, y = 0, z = 2; x' = 0.2 sin + 0.2 t/3 cos = 0, y' = 0.2 cos - ... = 0.2, z' = 0.8;
  // x'' = 2 (0.2/3) cos(0) = 0.13333..., y'' = 0; psi = 0.
  {
    const ReferencePoint r = tr.at(0.0);
    EXPECT_NEAR(r.pos.x(), 0.0, 1e-15);
    EXPECT_NEAR(r.pos.y(), 0.0, 1e-15);
    EXPECT_NEAR(r.pos.z(), 2.0, 1e-15);
    EXPECT_NEAR(r.vel.x(), 0.0, 1e-15);
    EXPECT_NEAR(r.vel.y(), 0.2, 1e-15);
    EXPECT_NEAR(r.vel.z(), 0.8, 1e-15);
    EXPECT_NEAR(r.acc.x(), 0.4 / 3.0, 1e-15);
    EXPECT_NEAR(r.acc.y(), 0.0, 1e-15);
    EXPECT_NEAR(r.acc.z(), 0.0, 1e-15);
    EXPECT_NEAR(r.psi, 0.0, 1e-15);
  }
  // t = 3 pi / 2 (t/3 = pi/2): x = 0.2 t = 0.3 pi = 0.942477796..., y = 0, z = 0.8 t + 2 = 1.2 pi + 2;
  // x' = 0.2, y' = -0.2 t / 3 = -0.1 pi; x'' = -0.2 t / 9 = -pi/30, y'' = -0.4/3; psi = 0.0873.
  {
    const double t = 1.5 * kPi;
    const ReferencePoint r = tr.at(t);
    EXPECT_NEAR(r.pos.x(), 0.3 * kPi, 1e-12);
    EXPECT_NEAR(r.pos.x(), 0.94247779607693793, 1e-12);
    EXPECT_NEAR(r.pos.y(), 0.0, 1e-12);
    EXPECT_NEAR(r.pos.z(), 1.2 * kPi + 2.0, 1e-12);
    EXPECT_NEAR(r.vel.x(), 0.2, 1e-12);
    EXPECT_NEAR(r.vel.y(), -0.1 * kPi, 1e-12);
    EXPECT_NEAR(r.vel.z(), 0.8, 1e-12);
    EXPECT_NEAR(r.acc.x(), -kPi / 30.0, 1e-12);
    EXPECT_NEAR(r.acc.y(), -0.4 / 3.0, 1e-12);
    EXPECT_NEAR(r.psi, 0.0873, 1e-12);
  }
  // t = 3 pi (t/3 = pi): x = 0, y = -0.2 t = -0.6 pi, z = 2.4 pi + 2; x' = -0.2 t/3 = -0.2 pi, y' = -0.2;
  // x'' = 2 (0.2/3) cos(pi) = -0.4/3, y'' = +0.2 t / 9 = pi/15; psi = 0.
  {
    const double t = 3.0 * kPi;
    const ReferencePoint r = tr.at(t);
    EXPECT_NEAR(r.pos.x(), 0.0, 1e-12);
    EXPECT_NEAR(r.pos.y(), -0.6 * kPi, 1e-12);
    EXPECT_NEAR(r.pos.z(), 2.4 * kPi + 2.0, 1e-12);
    EXPECT_NEAR(r.vel.x(), -0.2 * kPi, 1e-12);
    EXPECT_NEAR(r.vel.y(), -0.2, 1e-12);
    EXPECT_NEAR(r.acc.x(), -0.4 / 3.0, 1e-12);
    EXPECT_NEAR(r.acc.y(), kPi / 15.0, 1e-12);
    EXPECT_NEAR(r.psi, 0.0, 1e-12);
  }
  // t = 30: x = 6 sin(10), y = 6 cos(10), z = 26, psi = 0.0873 sin(10).
  {
    const ReferencePoint r = tr.at(30.0);
    EXPECT_NEAR(r.pos.x(), 6.0 * -0.54402111088936981, 1e-12);
    EXPECT_NEAR(r.pos.y(), 6.0 * -0.83907152907645245, 1e-12);
    EXPECT_NEAR(r.pos.z(), 26.0, 1e-12);
    EXPECT_NEAR(r.psi, 0.0873 * -0.54402111088936981, 1e-12);
  }
}

TEST(SpiralTrajectory, DerivativesMatchFiniteDifferencesAndHelix) {
  const SpiralParams sp;  // R = 2, w = 2 pi / 20, c = 0.1, z0 = 2
  const SpiralTrajectory tr{sp};
  for (double t = 0.011; t < 60.0; t += 0.613) expect_derivatives_match_fd(tr, t, 1e-6);
  // Quarter period (t = 5 s): (0, R, z0 + 0.5); speed R w everywhere; |acc| = R w^2 towards the axis.
  const ReferencePoint r = tr.at(5.0);
  EXPECT_NEAR(r.pos.x(), 0.0, 1e-12);
  EXPECT_NEAR(r.pos.y(), 2.0, 1e-12);
  EXPECT_NEAR(r.pos.z(), 2.5, 1e-12);
  EXPECT_NEAR(r.vel.x(), -2.0 * kPi / 10.0, 1e-12);
  EXPECT_NEAR(r.vel.y(), 0.0, 1e-12);
  EXPECT_NEAR(r.acc.y(), -2.0 * (kPi / 10.0) * (kPi / 10.0), 1e-12);
}

std::vector<Waypoint> square(const SquareParams& p) { return square_waypoints(p); }

TEST(SquareTrajectory, VisitsItsVerticesAtMultiplesOfLegTime) {
  for (LegTiming timing : {LegTiming::kLinear, LegTiming::kQuintic}) {
    SquareParams p;
    p.side = 3.0;
    p.altitude = 1.5;
    p.leg_time = 4.0;
    p.x0 = -1.0;
    p.y0 = 0.5;
    p.laps = 2;
    p.yaw = 0.2;
    p.timing = timing;
    const WaypointTrajectory tr(square(p), timing);
    // Vertices (-1, 0.5), (2, 0.5), (2, 3.5), (-1, 3.5), repeated; 4 laps + 1 = 9 waypoints.
    ASSERT_EQ(tr.waypoints().size(), 9u);
    const double vx[4] = {-1.0, 2.0, 2.0, -1.0}, vy[4] = {0.5, 0.5, 3.5, 3.5};
    for (int k = 0; k <= 8; ++k) {
      const ReferencePoint r = tr.at(4.0 * k);
      EXPECT_NEAR(r.pos.x(), vx[k % 4], 1e-12) << "k = " << k;
      EXPECT_NEAR(r.pos.y(), vy[k % 4], 1e-12) << "k = " << k;
      EXPECT_NEAR(r.pos.z(), 1.5, 1e-12) << "k = " << k;
      EXPECT_NEAR(r.psi, 0.2, 1e-12) << "k = " << k;
    }
  }
}

TEST(SquareTrajectory, LinearTimingIsConstantSpeedAwayFromCorners) {
  SquareParams p;  // side 2, leg 5 s, 3 laps, altitude 2, from (0, 0)
  const WaypointTrajectory tr(square(p), LegTiming::kLinear);
  // Each leg at 2 m / 5 s = 0.4 m/s: +x, +y, -x, -y; zero acceleration.
  const double ux[4] = {0.4, 0.0, -0.4, 0.0}, uy[4] = {0.0, 0.4, 0.0, -0.4};
  for (double t = 0.05; t < 60.0; t += 0.1) {
    const double u = std::fmod(t, 5.0);
    if (u < 1e-3 || u > 5.0 - 1e-3) continue;  // away from the corners
    const int leg = static_cast<int>(t / 5.0) % 4;
    const ReferencePoint r = tr.at(t);
    EXPECT_NEAR(r.vel.x(), ux[leg], 1e-12) << "t = " << t;
    EXPECT_NEAR(r.vel.y(), uy[leg], 1e-12) << "t = " << t;
    EXPECT_EQ(r.vel.z(), 0.0);
    EXPECT_EQ(r.acc.norm(), 0.0);
    expect_derivatives_match_fd(tr, t, 1e-6);
  }
  // Mid first leg: (1, 0, 2); mid third leg (t = 12.5): (1, 2, 2).
  EXPECT_NEAR(tr.at(2.5).pos.x(), 1.0, 1e-12);
  EXPECT_NEAR(tr.at(12.5).pos.x(), 1.0, 1e-12);
  EXPECT_NEAR(tr.at(12.5).pos.y(), 2.0, 1e-12);
  // At a vertex the new leg's velocity is used (documented in trajectory.h).
  EXPECT_NEAR(tr.at(5.0).vel.x(), 0.0, 1e-12);
  EXPECT_NEAR(tr.at(5.0).vel.y(), 0.4, 1e-12);
}

TEST(SquareTrajectory, LinearTimingUsesTheFirstLegVelocityAtTheFirstWaypoint) {
  // trajectory.h: "the new leg's velocity is used from the waypoint on"; the hold applies
  // *before* the first waypoint's time. At t = t_0 the first leg has begun.
  SquareParams p;
  const WaypointTrajectory tr(square(p), LegTiming::kLinear);
  EXPECT_NEAR(tr.at(0.0).vel.x(), 0.4, 1e-12);
  EXPECT_NEAR(tr.at(0.0).vel.y(), 0.0, 1e-12);
  EXPECT_NEAR(tr.at(-1e-9).vel.x(), 0.0, 1e-12);  // before t_0: held
}

TEST(SquareTrajectory, QuinticTimingIsSmoothEverywhere) {
  SquareParams p;
  p.timing = LegTiming::kQuintic;
  const WaypointTrajectory tr(square(p), LegTiming::kQuintic);
  // Finite differences hold everywhere, corners included (position, velocity, acceleration
  // continuous). The jerk steps at a corner, which costs the velocity difference O(jump * d / 4)
  // there (2.4e-6 with d = 1e-5), hence the smaller step.
  for (double t = 0.0; t <= 60.0; t += 0.25) expect_derivatives_match_fd(tr, t, 1e-6, 1e-6);
  // Rest to rest: zero velocity and acceleration at every vertex.
  for (int k = 0; k <= 12; ++k) {
    EXPECT_NEAR(tr.at(5.0 * k).vel.norm(), 0.0, 1e-12) << "k = " << k;
    EXPECT_NEAR(tr.at(5.0 * k).acc.norm(), 0.0, 1e-12) << "k = " << k;
  }
  // Mid leg (u = 1/2): s = 1/2, ds/du = 30/16 = 1.875, d2s/du2 = 0: v = 1.875 * 2 m / 5 s = 0.75 m/s.
  const ReferencePoint mid = tr.at(2.5);
  EXPECT_NEAR(mid.pos.x(), 1.0, 1e-12);
  EXPECT_NEAR(mid.vel.x(), 0.75, 1e-12);
  EXPECT_NEAR(mid.acc.x(), 0.0, 1e-12);
  // u = 1/4: s = 10/64 - 15/256 + 6/1024 = 0.103515625; ds/du = 30 (1/16)(9/16) = 1.0546875;
  // d2s/du2 = 60 (1/4)(3/4)(1/2) = 5.625.  Leg 1 runs +y from (2, 0): t = 5 + 1.25.
  const ReferencePoint q = tr.at(6.25);
  EXPECT_NEAR(q.pos.x(), 2.0, 1e-12);
  EXPECT_NEAR(q.pos.y(), 2.0 * 0.103515625, 1e-12);
  EXPECT_NEAR(q.vel.y(), 2.0 * 1.0546875 / 5.0, 1e-12);
  EXPECT_NEAR(q.acc.y(), 2.0 * 5.625 / 25.0, 1e-12);
}

TEST(WaypointTrajectory, InterpolatesPositionAndYaw) {
  std::vector<Waypoint> w = {{1.0, {0, 0, 1}, 0.0}, {3.0, {2, -4, 1}, 1.0}, {4.0, {2, -4, 3}, 0.5}};
  const WaypointTrajectory tr(w, LegTiming::kLinear);
  const ReferencePoint r = tr.at(1.5);  // u = 1/4 of leg 0
  EXPECT_NEAR(r.pos.x(), 0.5, 1e-12);
  EXPECT_NEAR(r.pos.y(), -1.0, 1e-12);
  EXPECT_NEAR(r.vel.x(), 1.0, 1e-12);
  EXPECT_NEAR(r.vel.y(), -2.0, 1e-12);
  EXPECT_NEAR(r.psi, 0.25, 1e-12);
  const ReferencePoint s = tr.at(3.5);  // u = 1/2 of leg 1
  EXPECT_NEAR(s.pos.z(), 2.0, 1e-12);
  EXPECT_NEAR(s.vel.z(), 2.0, 1e-12);
  EXPECT_NEAR(s.psi, 0.75, 1e-12);
  for (double t = 1.1; t < 4.0; t += 0.1) {
    if (std::abs(t - 3.0) < 1e-3) continue;
    expect_derivatives_match_fd(tr, t, 1e-6);
  }
  const WaypointTrajectory tq(w, LegTiming::kQuintic);
  // Short legs have a large jerk step at the waypoints (60 d / T^3 = 120 m/s^3 on the last leg),
  // which the velocity difference sees there as an O(jump * step) error: skip the waypoint times.
  for (double t = 0.5; t < 4.5; t += 0.05) {
    if (std::abs(t - 1.0) < 1e-3 || std::abs(t - 3.0) < 1e-3 || std::abs(t - 4.0) < 1e-3) continue;
    expect_derivatives_match_fd(tq, t, 1e-6);
  }
}

TEST(WaypointTrajectory, HoldsFirstAndLastOutsideTheTimeRange) {
  std::vector<Waypoint> w = {{1.0, {0.5, 0.25, 1}, 0.1}, {3.0, {2, -4, 1.5}, 1.0}};
  for (LegTiming timing : {LegTiming::kLinear, LegTiming::kQuintic}) {
    const WaypointTrajectory tr(w, timing);
    for (double t : {-100.0, 0.0, 0.999}) {
      const ReferencePoint r = tr.at(t);
      EXPECT_EQ(r.pos, Eigen::Vector3d(0.5, 0.25, 1.0)) << "t = " << t;
      EXPECT_EQ(r.vel.norm(), 0.0);
      EXPECT_EQ(r.acc.norm(), 0.0);
      EXPECT_EQ(r.psi, 0.1);
    }
    for (double t : {3.0, 3.001, 1e6}) {
      const ReferencePoint r = tr.at(t);
      EXPECT_EQ(r.pos, Eigen::Vector3d(2.0, -4.0, 1.5)) << "t = " << t;
      EXPECT_EQ(r.vel.norm(), 0.0);
      EXPECT_EQ(r.acc.norm(), 0.0);
      EXPECT_EQ(r.psi, 1.0);
    }
  }
}

TEST(WaypointTrajectory, RejectsBadWaypoints) {
  const Waypoint a{0.0, {0, 0, 0}, 0.0}, b{1.0, {1, 0, 0}, 0.0}, c{1.0, {2, 0, 0}, 0.0},
      d{0.5, {2, 0, 0}, 0.0};
  EXPECT_THROW((void)WaypointTrajectory({}, LegTiming::kLinear), std::invalid_argument);
  EXPECT_THROW((void)WaypointTrajectory({a}, LegTiming::kLinear), std::invalid_argument);
  EXPECT_THROW((void)WaypointTrajectory({a, b, c}, LegTiming::kLinear),
               std::invalid_argument);  // equal times
  EXPECT_THROW((void)WaypointTrajectory({a, b, d}, LegTiming::kQuintic),
               std::invalid_argument);  // decreasing
  EXPECT_THROW((void)WaypointTrajectory({b, a}, LegTiming::kLinear), std::invalid_argument);
  Waypoint n = b;
  n.t = std::nan("");
  EXPECT_THROW((void)WaypointTrajectory({a, n}, LegTiming::kLinear), std::invalid_argument);
  Waypoint p = b;
  p.pos.y() = INFINITY;
  EXPECT_THROW((void)WaypointTrajectory({a, p}, LegTiming::kLinear), std::invalid_argument);
  EXPECT_NO_THROW((void)WaypointTrajectory({a, b}, LegTiming::kLinear));
}

TEST(HoverAndStep, HoldTheirValues) {
  const HoverTrajectory h({1, 2, 3}, 0.4);
  EXPECT_EQ(h.at(17.0).pos, Eigen::Vector3d(1, 2, 3));
  EXPECT_EQ(h.at(17.0).psi, 0.4);
  EXPECT_EQ(h.at(17.0).vel.norm(), 0.0);
  const StepTrajectory s({0, 0, 2}, {1, 0, 2}, 0.0, 0.5, 1.0);
  EXPECT_EQ(s.at(0.999).pos, Eigen::Vector3d(0, 0, 2));
  EXPECT_EQ(s.at(1.0).pos, Eigen::Vector3d(1, 0, 2));
  EXPECT_EQ(s.at(1.0).psi, 0.5);
  EXPECT_EQ(s.at(0.5).psi, 0.0);
}

}  // namespace
}  // namespace quadtune

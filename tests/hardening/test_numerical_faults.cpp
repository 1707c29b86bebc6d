// Numerical faults are data: a singular attitude, a thrust near zero, arcsine arguments outside
// [-1, 1], a non-finite command or reference end the run `diverged` with a reason and a time,
// never an exception.
#include "tests/hardening/hardening.h"

namespace quadtune::hardening {
namespace {

Scenario quiet_conical(double duration) {
  Scenario s =
      load_checked_experiment(kConical, {"experiment.duration=" + std::to_string(duration)}).scenario;
  s.noise.enabled = false;
  s.disturbances_enabled = false;
  return s;
}

void expect_diverged(const RunResult& r, const std::string& reason, double t_max) {
  std::printf("  diverged: %s\n", r.reason.c_str());
  EXPECT_EQ(r.status, RunStatus::kDiverged) << r.reason;
  EXPECT_TRUE(contains(r.reason, reason)) << r.reason;
  EXPECT_TRUE(contains(r.reason, " at t=")) << r.reason;
  EXPECT_TRUE(std::isfinite(r.t_end) && r.t_end >= 0.0 && r.t_end <= t_max) << r.t_end;
  for (int c = 0; c < kNumChannels; ++c)
    for (int m = 0; m < 7; ++m) EXPECT_TRUE(std::isnan(r.metrics.channel[c][m]));
}

TEST(NumericalFaults, SingularAttitudeAtTheStart) {
  for (double theta :
       {1.5707963267948966, -1.5707963267948966, 1.5707963267948966 + 5e-7, 3 * 1.5707963267948966}) {
    Scenario s = quiet_conical(1.0);
    s.initial_state[kTheta] = theta;
    s.initial_state[kR] = 1.0;  // eq. (3): dphi/dt = ... + cos(phi) tan(theta) r
    const RunResult r = simulate(s);
    expect_diverged(r, "singular attitude", 0.0);
    EXPECT_EQ(r.rows, 0);
    EXPECT_EQ(r.t_end, 0.0);
  }
}

TEST(NumericalFaults, SingularAttitudeInFlightWithATiltBoundAtTheSingularity) {
  // A tilt bound just below pi/2 lets the flight reach the singularity of eq. (3): a huge roll
  // torque and pitch rate drive theta through pi/2 within one control period.
  Scenario s = quiet_conical(2.0);
  s.divergence.max_tilt_rad = 1.5707963267948963;
  s.initial_state[kQ] = 40.0;
  s.initial_state[kR] = 5.0;
  s.limits.torque_max_Nm = {1e-12, 1e-12, 1e-12};
  const RunResult r = simulate(s);
  std::printf("  in flight: %s\n", r.reason.c_str());
  EXPECT_EQ(r.status, RunStatus::kDiverged);
  EXPECT_FALSE(r.reason.empty());
  EXPECT_TRUE(contains(r.reason, " at t=")) << r.reason;
}

TEST(NumericalFaults, ThrustNearZeroInEq22) {
  // The reference falls freely (az = -g): eq. (22) asks for T ~ 0 and eq. (23)-(24) divide by it.
  struct FreeFall final : Trajectory {
    ReferencePoint at(double t) const override {
      ReferencePoint r;
      r.pos = {0.0, 0.0, 100.0 - 0.5 * 9.81 * t * t};
      r.vel = {0.0, 0.0, -9.81 * t};
      r.acc = {0.0, 0.0, -9.81};
      return r;
    }
  };
  Scenario s = quiet_conical(3.0);
  s.trajectory = std::make_shared<FreeFall>();
  s.initial_state.setZero();
  s.initial_state[kZ] = 100.0;
  const RunResult r = simulate(s);
  EXPECT_TRUE(r.status == RunStatus::kOk || !r.reason.empty());
  EXPECT_TRUE(r.final_state.allFinite());
  // Directly: T = 0 and T < 0 give finite, bounded tilt references.
  PositionGains k;
  ReferencePoint ref;
  ref.acc = {1.0, -2.0, -9.81};
  for (double ez : {0.0, -1.0, -1e6}) {
    const PositionCommand c =
        backstepping(0.429, 9.81, k, ref, {0.0, 0.0, -ez}, Eigen::Vector3d::Zero(), 0.0, 0.0);
    EXPECT_TRUE(std::isfinite(c.Ux) && std::isfinite(c.Uy)) << ez;
    EXPECT_LE(std::abs(c.phi_ref), 1.5707963267948966) << ez;
    EXPECT_LE(std::abs(c.theta_ref), 1.5707963267948966) << ez;
  }
}

TEST(NumericalFaults, ArcsineArgumentsOutsideTheUnitInterval) {
  // A lateral demand far beyond what tilting can give: |U| >> 1 in eq. (27)-(28) is clamped.
  PositionGains k;
  ReferencePoint ref;
  ref.pos = {1e6, -1e6, 2.0};
  ref.psi = 0.7;
  const PositionCommand c =
      backstepping(0.429, 9.81, k, ref, {0.0, 0.0, 2.0}, Eigen::Vector3d::Zero(), 0.0, 0.0);
  EXPECT_GT(std::abs(c.Ux), 1.0);
  EXPECT_TRUE(std::isfinite(c.phi_ref) && std::isfinite(c.theta_ref));
  EXPECT_LE(std::abs(c.phi_ref), 1.5707963267948966);
  // In flight, far from the reference with stiff gains: the tilt demand is clamped and limited; the
  // flight ends ok or diverged with a reason, its state finite.
  Scenario s = quiet_conical(2.0);
  s.initial_at_reference = false;
  s.initial_state[kX] = 9.0;
  s.position_gains.k1 = s.position_gains.k2 = 1e3;
  const RunResult far = simulate(s);
  EXPECT_TRUE(far.status == RunStatus::kOk || contains(far.reason, " at t=")) << far.reason;
  EXPECT_TRUE(far.final_state.allFinite());
  // Gains so large that eq. (23) overflows: inf - inf in eq. (27) is NaN, a fault with its equation.
  Scenario o = quiet_conical(2.0);
  o.noise.enabled = true;
  for (double* g : {&o.position_gains.k1, &o.position_gains.k2, &o.position_gains.k3, &o.position_gains.k4})
    *g = 1e200;
  const RunResult r = simulate(o);
  expect_diverged(r, "eq. (27)-(28)", 2.0);
  EXPECT_TRUE(contains(r.reason, "non-finite attitude reference")) << r.reason;
}

TEST(NumericalFaults, NonFiniteCommandFromAnExtremeCandidate) {
  // A tuner's extreme candidate: kp = kd = 1e300 (PID) overflows the torque command; saturation
  // would hide an infinite command, so the run ends as diverged instead.
  for (const std::string controller : {"pid", "fel", "fuzzy_pid"}) {
    std::vector<std::string> set = {"experiment.duration=2", "experiment.controller=" + controller};
    for (const char* ax : {"phi", "theta", "psi"}) {
      for (const char* g : {"kp", "kd", "ki"})
        set.push_back(std::string("attitude.pid.") + ax + "." + g + "=1e300");
      for (const char* g : {"kp_min", "kd_min"})
        set.push_back(std::string("attitude.fuzzy_pid.") + ax + "." + g + "=1e300");
      for (const char* g : {"kp_max", "kd_max"})
        set.push_back(std::string("attitude.fuzzy_pid.") + ax + "." + g + "=1.7e308");
    }
    Scenario s = load_checked_experiment(kConical, set).scenario;
    const RunResult r = simulate(s);
    std::printf("  %s with gains 1e300: %s\n", controller.c_str(), r.reason.c_str());
    EXPECT_EQ(r.status, RunStatus::kDiverged) << controller;
    EXPECT_FALSE(r.reason.empty()) << controller;
    EXPECT_TRUE(contains(r.reason, " at t=")) << controller << ": " << r.reason;
  }
  // FEL with an unbounded learning signal and a huge learning rate: the network's output overflows.
  Scenario f = load_checked_experiment(
                   kConical, {"experiment.duration=5", "experiment.controller=fel",
                              "attitude.fel.output_scale=1e300", "attitude.fel.learning_rate=[1, 1, 1]"})
                   .scenario;
  const RunResult rf = simulate(f);
  std::printf("  fel with output_scale 1e300: %s\n", rf.reason.c_str());
  EXPECT_EQ(rf.status, RunStatus::kDiverged);
  EXPECT_FALSE(rf.reason.empty());
  // The command itself: an infinite torque is a fault, not a saturated torque.
  Scenario p = quiet_conical(1.0);
  p.initial_state[kPhi] = 1.1;  // |e| > 1: kp e overflows
  p.controller.pid[0].kp = 1.7976931348623157e308;
  const RunResult rp = simulate(p);
  expect_diverged(rp, "non-finite command tau_phi = -inf", 1.0);
  EXPECT_EQ(rp.t_end, 0.0);
  EXPECT_EQ(rp.rows, 1);  // the row of the fault is logged: the command is visible
}

// A reference that turns non-finite in flight is a diverged run naming the time; a non-finite start
// state is an invalid scenario (an exception before any step).
TEST(NumericalFaults, NonFiniteReferenceAndStartState) {
  struct Breaks final : Trajectory {
    ReferencePoint at(double t) const override {
      ReferencePoint r;
      r.pos = {0.0, 0.0, t < 0.5 ? 2.0 : std::numeric_limits<double>::quiet_NaN()};
      return r;
    }
  };
  Scenario s = quiet_conical(1.0);
  s.trajectory = std::make_shared<Breaks>();
  s.initial_state.setZero();
  s.initial_state[kZ] = 2.0;
  const RunResult r = simulate(s);
  expect_diverged(r, "non-finite reference at t=0.5", 1.0);
  EXPECT_EQ(r.rows, 50);
  // A non-finite start is an invalid scenario (the loader never builds one): simulate() says so.
  Scenario n = quiet_conical(1.0);
  n.initial_state[kVy] = std::numeric_limits<double>::infinity();
  EXPECT_THROW(simulate(n), std::invalid_argument);
}

TEST(NumericalFaults, ATunersBatchSeesDivergedRunsNotExceptions) {
  std::vector<Scenario> batch;
  for (double kp : {0.0, 1e300, 1.7976931348623157e308}) {
    Scenario s = quiet_conical(1.0);
    s.noise.enabled = true;
    if (kp > 0.0)
      for (auto& g : s.controller.pid) g.kp = kp;  // 0: the shipped gains
    batch.push_back(s);
  }
  Scenario singular = quiet_conical(1.0);
  singular.initial_state[kTheta] = 1.5707963267948966;
  batch.push_back(singular);
  const auto results = simulate_batch(batch, 2);
  ASSERT_EQ(results.size(), 4u);
  EXPECT_EQ(results[0].status, RunStatus::kOk) << results[0].reason;
  for (std::size_t i = 1; i < results.size(); ++i)
    if (results[i].status == RunStatus::kDiverged) {
      EXPECT_FALSE(results[i].reason.empty()) << i;
    }
  EXPECT_EQ(results[3].status, RunStatus::kDiverged);
}

}  // namespace
}  // namespace quadtune::hardening

// The closed loop (sim/simulator.h) on the shipped conical experiment: determinism, the
// measurement-noise stream, the weight change, saturation as logged, divergence as a status,
// batch runs across thread counts, scenario validation, and the logging contract of
// docs/outputs.md (row k = state at t_k before the command, e = reference - true state).
#include <algorithm>
#include <bit>
#include <cmath>
#include <cstdint>
#include <limits>
#include <stdexcept>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "experiments/io/config.h"
#include "experiments/workflows/settings.h"
#include "sim/simulator.h"
#include "tests/support.h"

namespace quadtune {
namespace {

using test_support::kConical;
using test_support::same_bits;

class StoreSink final : public StepSink {
 public:
  void begin(std::span<const std::string> extra) override {
    ++begins;
    begun_before_rows = rows.empty();
    extra_names.assign(extra.begin(), extra.end());
  }
  void record(const StepRecord& row, std::span<const double> extra) override {
    rows.push_back(row);
    extras.emplace_back(extra.begin(), extra.end());
  }
  int begins = 0;
  bool begun_before_rows = false;
  std::vector<std::string> extra_names;
  std::vector<StepRecord> rows;
  std::vector<std::vector<double>> extras;
};

// The shipped conical scenario, shortened to `duration` seconds.
Scenario conical(double duration) {
  Scenario s = load_checked_experiment(kConical).scenario;
  s.duration_s = duration;
  return s;
}


void expect_same_metrics(const Metrics& a, const Metrics& b) {
  EXPECT_EQ(a.rows, b.rows);
  for (int c = 0; c < kNumChannels; ++c)
    for (int m = 0; m < 7; ++m)
      EXPECT_TRUE(same_bits(a.channel[c][m], b.channel[c][m]))
          << kChannelNames[c] << " " << kMetricNames[m] << ": " << a.channel[c][m] << " vs "
          << b.channel[c][m];
}

void expect_same_result(const RunResult& a, const RunResult& b) {
  EXPECT_EQ(a.status, b.status);
  EXPECT_EQ(a.reason, b.reason);
  EXPECT_EQ(a.rows, b.rows);
  EXPECT_TRUE(same_bits(a.t_end, b.t_end));
  expect_same_metrics(a.metrics, b.metrics);
  for (int i = 0; i < 12; ++i)
    EXPECT_TRUE(same_bits(a.final_state[i], b.final_state[i])) << "final_state " << i;
  EXPECT_EQ(a.saturation.thrust, b.saturation.thrust);
  EXPECT_EQ(a.saturation.torque, b.saturation.torque);
  EXPECT_EQ(a.saturation.tilt, b.saturation.tilt);
}

// Every double of a row, in a fixed order.
std::vector<double> flatten(const StepRecord& r) {
  std::vector<double> v = {r.t,       r.phi_ref, r.theta_ref,        r.phi_ref_cmd,        r.theta_ref_cmd,
                           r.ref.psi, r.mass,    r.applied.thrust_N, r.commanded.thrust_N, r.disturbance.d_z};
  for (int i = 0; i < 12; ++i) v.push_back(r.state[i]);
  for (int i = 0; i < 3; ++i) {
    v.push_back(r.ref.pos[i]);
    v.push_back(r.ref.vel[i]);
    v.push_back(r.ref.acc[i]);
    v.push_back(r.applied.torque_Nm[i]);
    v.push_back(r.commanded.torque_Nm[i]);
    v.push_back(r.attitude.u_fb[i]);
    v.push_back(r.attitude.u_nn[i]);
    v.push_back(r.disturbance.d_torque[i]);
  }
  for (double m : r.meas) v.push_back(m);
  return v;
}

TEST(Simulator, SameSeedGivesIdenticalResultsAndRows) {
  const Scenario s = conical(10.0);
  StoreSink a, b;
  const RunResult ra = simulate(s, &a);
  const RunResult rb = simulate(s, &b);
  ASSERT_EQ(ra.status, RunStatus::kOk) << ra.reason;
  expect_same_result(ra, rb);
  ASSERT_EQ(a.rows.size(), b.rows.size());
  for (std::size_t k = 0; k < a.rows.size(); ++k) {
    const auto fa = flatten(a.rows[k]), fb = flatten(b.rows[k]);
    for (std::size_t i = 0; i < fa.size(); ++i)
      ASSERT_TRUE(same_bits(fa[i], fb[i])) << "row " << k << " field " << i;
  }
  EXPECT_EQ(a.extras, b.extras);
}

TEST(Simulator, DifferentSeedGivesDifferentMeasurementNoise) {
  Scenario s1 = conical(2.0), s2 = conical(2.0);
  s1.seed = 1;
  s2.seed = 2;
  StoreSink a, b;
  simulate(s1, &a);
  simulate(s2, &b);
  ASSERT_EQ(a.rows.size(), 200u);
  ASSERT_EQ(b.rows.size(), 200u);
  // Same start: the true state of row 0 is the initial state in both.
  for (int i = 0; i < 12; ++i) EXPECT_EQ(a.rows[0].state[i], b.rows[0].state[i]);
  for (std::size_t k = 0; k < a.rows.size(); ++k)
    for (int i = 0; i < 6; ++i)
      ASSERT_NE(a.rows[k].meas[i] - a.rows[k].state[i < 3 ? kX + i : kPhi + i - 3],
                b.rows[k].meas[i] - b.rows[k].state[i < 3 ? kX + i : kPhi + i - 3])
          << "row " << k << " meas " << i;
  EXPECT_NE(a.rows.back().state[kX], b.rows.back().state[kX]);
}

TEST(Simulator, NoiseDisabledMeasuresTheTrueState) {
  Scenario s = conical(5.0);
  s.noise.enabled = false;
  StoreSink sink;
  const RunResult r = simulate(s, &sink);
  ASSERT_EQ(r.status, RunStatus::kOk) << r.reason;
  ASSERT_EQ(sink.rows.size(), 500u);
  for (const auto& row : sink.rows) {
    for (int i = 0; i < 3; ++i) ASSERT_EQ(row.meas[i], row.state[kX + i]) << "t = " << row.t;
    for (int i = 0; i < 3; ++i) ASSERT_EQ(row.meas[3 + i], row.state[kPhi + i]) << "t = " << row.t;
  }
}

struct Stats {
  double mean = 0, std = 0, lag1 = 0;
};
Stats stats(const std::vector<double>& x) {
  Stats s;
  const double n = static_cast<double>(x.size());
  for (double v : x) s.mean += v;
  s.mean /= n;
  double ss = 0, c1 = 0;
  for (std::size_t i = 0; i < x.size(); ++i) {
    ss += (x[i] - s.mean) * (x[i] - s.mean);
    if (i > 0) c1 += (x[i] - s.mean) * (x[i - 1] - s.mean);
  }
  s.std = std::sqrt(ss / (n - 1.0));
  s.lag1 = c1 / ss;
  return s;
}

TEST(Simulator, MeasurementNoiseIsWhiteWithStd0p1) {
  // Paper: variance 0.01 on position and attitude, i.e. std 0.1 m and 0.1 rad. 2000 rows x 3
  // channels = 6000 samples per kind: the sample std has a standard error of 0.1 / sqrt(2 * 6000)
  // = 9e-4 and the mean 0.1 / sqrt(6000) = 1.3e-3; the lag-1 autocorrelation 1 / sqrt(2000) = 0.022
  // per channel. Tolerances are about 5 standard errors.
  const Scenario s = conical(20.0);
  StoreSink sink;
  ASSERT_EQ(simulate(s, &sink).status, RunStatus::kOk);
  ASSERT_EQ(sink.rows.size(), 2000u);
  std::vector<double> pos, att;
  for (int i = 0; i < 6; ++i) {
    std::vector<double> ch;
    for (const auto& row : sink.rows) ch.push_back(row.meas[i] - row.state[i < 3 ? kX + i : kPhi + i - 3]);
    const Stats c = stats(ch);
    EXPECT_LT(std::abs(c.lag1), 0.11) << "channel " << i;
    EXPECT_NEAR(c.std, 0.1, 0.008) << "channel " << i;
    (i < 3 ? pos : att).insert((i < 3 ? pos : att).end(), ch.begin(), ch.end());
  }
  const Stats p = stats(pos), a = stats(att);
  EXPECT_NEAR(p.std, 0.1, 0.0045);
  EXPECT_NEAR(a.std, 0.1, 0.0045);
  EXPECT_NEAR(p.mean, 0.0, 0.0065);
  EXPECT_NEAR(a.mean, 0.0, 0.0065);
}

TEST(Simulator, WeightChangeShowsInTheLoggedMassAtTheRightStep) {
  Scenario s = conical(3.0);
  s.weight_change.enabled = true;
  s.weight_change.time_s = 2.005;  // first t_k >= 2.005 s is t_201 = 2.01 s
  s.weight_change.factor = 1.1;
  StoreSink sink;
  ASSERT_EQ(simulate(s, &sink).status, RunStatus::kOk);
  ASSERT_EQ(sink.rows.size(), 300u);
  for (std::size_t k = 0; k < sink.rows.size(); ++k) {
    const double expected = k < 201 ? 0.429 : 0.429 * 1.1;
    ASSERT_EQ(sink.rows[k].mass, expected) << "k = " << k;
  }
  s.weight_change.enabled = false;
  StoreSink off;
  simulate(s, &off);
  for (const auto& row : off.rows) ASSERT_EQ(row.mass, 0.429);
}

TEST(Simulator, SaturationClipsTheAppliedCommandAndLogsTheCommandedOne) {
  Scenario s = conical(5.0);
  s.limits.thrust_max_N = 4.3;  // just above m g = 4.208 N: noise pushes T past it
  s.limits.torque_max_Nm = {0.05, 0.05, 0.05};
  s.limits.tilt_max_rad = 0.03;
  StoreSink sink;
  const RunResult r = simulate(s, &sink);
  ASSERT_EQ(static_cast<long>(sink.rows.size()), r.rows);
  long thrust_clipped = 0, tilt_clipped = 0;
  std::array<long, 3> torque_clipped{};
  bool saw_top = false;
  for (const auto& row : sink.rows) {
    const double T = row.commanded.thrust_N;
    ASSERT_EQ(row.applied.thrust_N, std::clamp(T, 0.0, 4.3)) << "t = " << row.t;
    ASSERT_GE(row.applied.thrust_N, 0.0);
    ASSERT_LE(row.applied.thrust_N, 4.3);
    if (row.applied.thrust_N != T) ++thrust_clipped;
    if (T > 4.3) saw_top = true;
    for (int a = 0; a < 3; ++a) {
      const double tau = row.commanded.torque_Nm[a];
      ASSERT_EQ(row.applied.torque_Nm[a], std::clamp(tau, -0.05, 0.05)) << "axis " << a << " t = " << row.t;
      if (row.applied.torque_Nm[a] != tau) ++torque_clipped[a];
    }
    ASSERT_EQ(row.phi_ref, std::clamp(row.phi_ref_cmd, -0.03, 0.03));
    ASSERT_EQ(row.theta_ref, std::clamp(row.theta_ref_cmd, -0.03, 0.03));
    if (row.phi_ref != row.phi_ref_cmd || row.theta_ref != row.theta_ref_cmd) ++tilt_clipped;
  }
  EXPECT_TRUE(saw_top);
  EXPECT_GT(thrust_clipped, 0);
  EXPECT_EQ(r.saturation.thrust, thrust_clipped);
  EXPECT_EQ(r.saturation.torque, torque_clipped);
  EXPECT_GT(torque_clipped[0], 0);
  EXPECT_GT(tilt_clipped, 0);
  EXPECT_EQ(r.saturation.tilt, tilt_clipped);
}

// ---- Issue 13: actuators, the disturbance reading, the gyro, the ground --------------------------

ControlInput saturated(const ControlInput& c, const ActuatorLimits& l) {
  ControlInput u = c;
  u.thrust_N = std::clamp(u.thrust_N, l.thrust_min_N, l.thrust_max_N);
  for (int a = 0; a < 3; ++a)
    u.torque_Nm[a] = std::clamp(u.torque_Nm[a], -l.torque_max_Nm[a], l.torque_max_Nm[a]);
  return u;
}

TEST(Simulator, ActuatorLagAndDelayFollowTheRecursion) {
  Scenario s = conical(0.5);
  s.noise.enabled = false;
  s.actuators.time_constant_s = {0.02, 0.05, 0.05, 0.0};  // psi: no lag, pure delay
  s.actuators.delay_steps = 2;
  StoreSink sink;
  ASSERT_EQ(simulate(s, &sink).status, RunStatus::kOk);
  const auto& rows = sink.rows;
  ASSERT_EQ(rows.size(), 50u);
  // a = 1 - exp(-h / c): h = 0.01 s, c = 0.02 s -> 1 - e^-0.5, c = 0.05 s -> 1 - e^-0.2 (by hand).
  const double a_T = 0.39346934028736658, a_tau = 0.18126924692201818;
  std::vector<ControlInput> sat;
  for (const auto& r : rows) sat.push_back(saturated(r.commanded, s.limits));
  // k = 0, 1, 2: the delayed command is sat[0] (commands before t = 0 equal the first) and
  // u_act[-1] = sat[0], so the plant sees sat[0] exactly.
  for (int k = 0; k < 3; ++k) {
    EXPECT_EQ(rows[k].applied.thrust_N, sat[0].thrust_N) << k;
    for (int a = 0; a < 3; ++a) EXPECT_EQ(rows[k].applied.torque_Nm[a], sat[0].torque_Nm[a]) << k;
  }
  // k = 3: one lag step towards sat[1]; k = 4: a second one towards sat[2].
  const double T3 = sat[0].thrust_N + a_T * (sat[1].thrust_N - sat[0].thrust_N);
  EXPECT_NEAR(rows[3].applied.thrust_N, T3, 1e-15 * std::abs(T3));
  EXPECT_NEAR(rows[4].applied.thrust_N, T3 + a_T * (sat[2].thrust_N - T3), 1e-15 * std::abs(T3));
  const double p3 = sat[0].torque_Nm[0] + a_tau * (sat[1].torque_Nm[0] - sat[0].torque_Nm[0]);
  EXPECT_NEAR(rows[3].applied.torque_Nm[0], p3, 1e-18);
  EXPECT_NEAR(rows[4].applied.torque_Nm[0], p3 + a_tau * (sat[2].torque_Nm[0] - p3), 1e-18);
  // Every row: the recursion, and psi (no lag) is the command two steps back, bit for bit.
  ControlInput act = sat[0];
  for (std::size_t k = 0; k < rows.size(); ++k) {
    const ControlInput& target = sat[k < 2 ? 0 : k - 2];
    act.thrust_N += a_T * (target.thrust_N - act.thrust_N);
    for (int a = 0; a < 2; ++a) act.torque_Nm[a] += a_tau * (target.torque_Nm[a] - act.torque_Nm[a]);
    EXPECT_NEAR(rows[k].applied.thrust_N, act.thrust_N, 1e-14) << k;
    for (int a = 0; a < 2; ++a) EXPECT_NEAR(rows[k].applied.torque_Nm[a], act.torque_Nm[a], 1e-17) << k;
    EXPECT_EQ(rows[k].applied.torque_Nm[2], target.torque_Nm[2]) << k;
  }
  // The lag is visible: the applied roll torque differs from the saturated command.
  EXPECT_NE(rows[20].applied.torque_Nm[0], sat[20].torque_Nm[0]);
}

TEST(Simulator, NoActuatorDynamicsAppliesTheSaturatedCommandExactly) {
  Scenario s = conical(1.0);
  StoreSink sink;
  simulate(s, &sink);
  for (const auto& r : sink.rows) {
    const ControlInput u = saturated(r.commanded, s.limits);
    ASSERT_EQ(r.applied.thrust_N, u.thrust_N);
    for (int a = 0; a < 3; ++a) ASSERT_EQ(r.applied.torque_Nm[a], u.torque_Nm[a]);
  }
}

TEST(Simulator, AngularUnitTorqueTakesEq45To47AsNewtonMetres) {
  Scenario acc = conical(41.0), torque = conical(41.0);
  torque.disturbance_angular_unit = AngularDisturbanceUnit::kTorque;
  StoreSink a, b;
  ASSERT_EQ(simulate(acc, &a).status, RunStatus::kOk);
  // Read as a torque, eq. (47)'s 0.105 N m exceeds the yaw authority (limits.torque_max 0.101 N m):
  // the flight is lost within a second of t = 40 s.
  const RunResult rt = simulate(torque, &b);
  EXPECT_EQ(rt.status, RunStatus::kDiverged);
  ASSERT_GT(b.rows.size(), 4050u);
  // Row 4050: t = 40.5 s, inside eq. (47)'s window (40, 43.1); eq. (45) acts throughout, sampled
  // at t + h/2 = 40.505 s; eq. (46)'s window (20, 23.1) is closed.
  const double t = 40.505;
  const double d45 = 0.002 * std::sin(t) * std::cos(2.0 * t);
  EXPECT_DOUBLE_EQ(b.rows[4050].disturbance.d_torque[0], d45);
  EXPECT_EQ(b.rows[4050].disturbance.d_torque[1], 0.0);
  EXPECT_EQ(b.rows[4050].disturbance.d_torque[2], 0.105);
  EXPECT_DOUBLE_EQ(a.rows[4050].disturbance.d_torque[0],
                   0.002 * acc.plant.Ix * std::sin(t) * std::cos(2.0 * t));
  EXPECT_EQ(a.rows[4050].disturbance.d_torque[2], 0.105 * acc.plant.Iz);
  EXPECT_EQ(b.rows[2100].disturbance.d_torque[1], 0.002);  // eq. (46) at t = 21 s
  // z is an acceleration either way.
  EXPECT_EQ(a.rows[3050].disturbance.d_z, b.rows[3050].disturbance.d_z);
  EXPECT_EQ(b.rows[3050].disturbance.d_z, 0.5 * acc.plant.g);
}

TEST(Simulator, GyroNoiseHasItsOwnStreamAndIsLogged) {
  Scenario s0 = conical(2.0), s1 = conical(2.0);
  s1.noise.rate_std_radps = 0.05;
  StoreSink a, b;
  simulate(s0, &a);
  simulate(s1, &b);
  ASSERT_EQ(a.rows.size(), b.rows.size());
  double ss = 0.0;
  for (std::size_t k = 0; k < a.rows.size(); ++k) {
    // With the "difference" derivative nothing reads the gyro: every other value keeps its bits.
    const auto fa = flatten(a.rows[k]), fb = flatten(b.rows[k]);
    for (std::size_t i = 0; i < fa.size(); ++i)
      ASSERT_TRUE(same_bits(fa[i], fb[i])) << "row " << k << " field " << i;
    for (int i = 0; i < 3; ++i) {
      ASSERT_EQ(a.rows[k].rates_meas[i], a.rows[k].state[kP + i]);  // no gyro noise: the true rate
      const double n = b.rows[k].rates_meas[i] - b.rows[k].state[kP + i];
      ASSERT_NE(n, 0.0);
      ss += n * n;
    }
  }
  EXPECT_NEAR(std::sqrt(ss / (3.0 * a.rows.size())), 0.05, 0.005);  // 600 draws: std error ~3 %
}

TEST(Simulator, GyroDerivativeUsesEq3EulerRatesOfTheMeasuredBodyRates) {
  Scenario s = conical(1.0);
  s.noise.enabled = false;  // measured = true: the hand formula can use the logged state
  s.controller.derivative.source = DerivativeSource::kGyro;
  s.initial_state[kP] = 0.2;  // rates and a tilt, so that eq. (3) is not the identity
  s.initial_state[kQ] = -0.1;
  s.initial_state[kR] = 0.3;
  s.initial_state[kPhi] = 0.1;
  s.initial_state[kTheta] = -0.15;
  StoreSink sink;
  ASSERT_EQ(simulate(s, &sink).status, RunStatus::kOk);
  const double h = s.control_period_s;
  std::array<double, 3> sum{}, prev_ref{};
  for (std::size_t k = 0; k < 60; ++k) {
    const StepRecord& r = sink.rows[k];
    const double phi = r.state[kPhi], th = r.state[kTheta], p = r.state[kP], q = r.state[kQ],
                 rr = r.state[kR];
    const double w[3] = {p + std::sin(phi) * std::tan(th) * q + std::cos(phi) * std::tan(th) * rr,
                         std::cos(phi) * q - std::sin(phi) * rr,
                         (std::sin(phi) * q + std::cos(phi) * rr) / std::cos(th)};
    const double ref[3] = {r.phi_ref, r.theta_ref, r.ref.psi};
    for (int a = 0; a < 3; ++a) {
      const double e = ref[a] - r.state[kPhi + a];
      sum[a] += e;
      const double D = (k == 0 ? 0.0 : (ref[a] - prev_ref[a]) / h) - w[a];
      const PidGains& g = s.controller.pid[a];
      const double u = g.kp * e + g.ki * h * sum[a] + g.kd * D;
      EXPECT_NEAR(r.attitude.u_fb[a], u, 1e-12 * (1.0 + std::abs(u))) << "k " << k << " axis " << a;
      prev_ref[a] = ref[a];
    }
  }
}

TEST(Simulator, BelowMinAltitudeEndsAsDivergedNamingAltitudeAndTime) {
  Scenario s = conical(3.0);
  s.noise.enabled = false;
  s.disturbances_enabled = false;
  s.weight_change.enabled = false;
  s.limits.thrust_max_N = 0.1;  // it falls: z = 2 + 0.8 t - (g - 0.1 / m) t^2 / 2 reaches 0 at t = 0.735 s
  s.divergence.min_altitude_m = 0.0;
  const RunResult r = simulate(s);
  ASSERT_EQ(r.status, RunStatus::kDiverged);
  EXPECT_NE(r.reason.find("below divergence.min_altitude 0 m"), std::string::npos) << r.reason;
  EXPECT_NE(r.reason.find("altitude z = -"), std::string::npos) << r.reason;
  EXPECT_NE(r.reason.find("(the ground) at t=0.7"), std::string::npos) << r.reason;
  EXPECT_LT(r.final_state[kZ], 0.0);
  EXPECT_NEAR(r.t_end, 0.74, 1e-12);
  // Off by default (-inf): the same flight goes on below the ground.
  s.divergence.min_altitude_m = -std::numeric_limits<double>::infinity();
  const RunResult off = simulate(s);
  EXPECT_GT(off.t_end, 0.74);
  EXPECT_EQ(off.reason.find("altitude"), std::string::npos) << off.reason;
}

TEST(Simulator, UnstableConfigDivergesWithAReasonAndDoesNotThrow) {
  // No torque authority and a 5 rad/s initial roll rate: the tilt passes divergence.max_tilt
  // = 1.2 rad after about 0.24 s.
  Scenario s = conical(10.0);
  s.limits.torque_max_Nm = {1e-9, 1e-9, 1e-9};
  s.initial_state[kP] = 5.0;
  StoreSink sink;
  RunResult r;
  EXPECT_NO_THROW(r = simulate(s, &sink));
  EXPECT_EQ(r.status, RunStatus::kDiverged);
  EXPECT_NE(r.reason.find("tilt"), std::string::npos) << r.reason;
  EXPECT_LT(r.rows, s.steps());
  EXPECT_GT(r.rows, 10);
  EXPECT_LT(r.t_end, 1.0);
  EXPECT_EQ(static_cast<long>(sink.rows.size()), r.rows);
  EXPECT_EQ(r.metrics.rows, r.rows);
  EXPECT_GT(std::max(std::abs(r.final_state[kPhi]), std::abs(r.final_state[kTheta])), 1.2);
}

TEST(Simulator, HugeGainsDivergeWithAReasonAndDoNotThrow) {
  Scenario s = conical(10.0);
  for (auto& g : s.controller.pid) g = {1e6, 1e6, 1e6};
  s.limits.torque_max_Nm = {1e3, 1e3, 1e3};
  RunResult r;
  EXPECT_NO_THROW(r = simulate(s));
  EXPECT_EQ(r.status, RunStatus::kDiverged);
  EXPECT_FALSE(r.reason.empty());
  EXPECT_LT(r.rows, s.steps());
}

TEST(Simulator, BatchIsIdenticalForOneAndTwoThreadsAndEqualsSequentialRuns) {
  std::vector<Scenario> sc;
  for (std::uint64_t seed = 1; seed <= 5; ++seed) {
    Scenario s = conical(3.0);
    s.seed = seed;
    s.weight_change.time_s = 1.0;
    s.weight_change.factor = 1.0 + 0.02 * static_cast<double>(seed);
    sc.push_back(s);
  }
  sc[3].limits.torque_max_Nm = {1e-9, 1e-9, 1e-9};  // one diverged run in the batch
  sc[3].initial_state[kQ] = 5.0;
  const std::vector<RunResult> one = simulate_batch(sc, 1), two = simulate_batch(sc, 2);
  ASSERT_EQ(one.size(), sc.size());
  ASSERT_EQ(two.size(), sc.size());
  for (std::size_t i = 0; i < sc.size(); ++i) {
    SCOPED_TRACE("scenario " + std::to_string(i));
    const RunResult seq = simulate(sc[i]);
    expect_same_result(one[i], two[i]);
    expect_same_result(one[i], seq);
  }
  EXPECT_EQ(one[3].status, RunStatus::kDiverged);
  EXPECT_EQ(one[0].status, RunStatus::kOk);
  EXPECT_FALSE(same_bits(one[0].metrics.channel[kChX].rmse, one[1].metrics.channel[kChX].rmse));
}

TEST(Simulator, InvalidScenarioThrowsInvalidArgumentNamingTheField) {
  struct Case {
    const char* field;
    void (*breakit)(Scenario&);
  };
  const Case cases[] = {
      {"plant.mass", [](Scenario& s) { s.plant.mass = -0.4; }},
      {"plant.Iy", [](Scenario& s) { s.plant.Iy = 0.0; }},
      {"control_period", [](Scenario& s) { s.control_period_s = 0.0; }},
      {"control_period", [](Scenario& s) { s.control_period_s = std::nan(""); }},
      {"duration", [](Scenario& s) { s.duration_s = 0.001; }},
      {"integration_substeps", [](Scenario& s) { s.integration_substeps = 0; }},
      {"trajectory", [](Scenario& s) { s.trajectory.reset(); }},
      {"initial_state", [](Scenario& s) { s.initial_state[kZ] = INFINITY; }},
      {"noise.position_std", [](Scenario& s) { s.noise.position_std_m = -0.1; }},
      {"limits.thrust_max", [](Scenario& s) { s.limits.thrust_max_N = -1.0; }},
      {"limits.tilt_max", [](Scenario& s) { s.limits.tilt_max_rad = 2.0; }},
      {"k3", [](Scenario& s) { s.position_gains.k3 = 0.0; }},
      {"theta.kd", [](Scenario& s) { s.controller.pid[1].kd = -1.0; }},
  };
  for (const auto& c : cases) {
    Scenario s = conical(1.0);
    c.breakit(s);
    std::string err;
    EXPECT_FALSE(s.IsValid(&err)) << c.field;
    EXPECT_NE(err.find(c.field), std::string::npos) << c.field << ": " << err;
    try {
      simulate(s);
      ADD_FAILURE() << c.field << ": no exception";
    } catch (const std::invalid_argument& e) {
      EXPECT_NE(std::string(e.what()).find(c.field), std::string::npos) << e.what();
    }
  }
  std::vector<Scenario> batch = {conical(1.0), conical(1.0)};
  batch[1].plant.mass = 0.0;
  try {
    simulate_batch(batch, 2);
    ADD_FAILURE() << "no exception from simulate_batch";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("scenario 1"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("plant.mass"), std::string::npos) << e.what();
  }
}

TEST(Simulator, FullConicalFlightLogsStepsRowsAsTheContractSays) {
  const Scenario s = load_checked_experiment(kConical).scenario;  // as shipped: 60 s at h = 0.01 s
  ASSERT_EQ(s.steps(), 6000);
  StoreSink sink;
  const RunResult r = simulate(s, &sink);
  ASSERT_EQ(r.status, RunStatus::kOk) << r.reason;
  EXPECT_TRUE(r.reason.empty());
  EXPECT_EQ(r.rows, 6000);
  EXPECT_EQ(r.metrics.rows, 6000);
  ASSERT_EQ(sink.rows.size(), 6000u);
  EXPECT_EQ(sink.begins, 1);
  EXPECT_TRUE(sink.begun_before_rows);
  EXPECT_NEAR(r.t_end, 60.0, 1e-9);
  // Row 0 holds the initial state (before any command acts).
  for (int i = 0; i < 12; ++i) EXPECT_EQ(sink.rows[0].state[i], s.initial_state[i]);
  const double h = 0.01;
  const double k5 = s.position_gains.k5, k6 = s.position_gains.k6;
  double sum_e = 0.0, prev_e = 0.0;
  double sum_ex2 = 0.0, sum_abs_phi = 0.0, sum_t_abs_z = 0.0, sum_T = 0.0;
  for (std::size_t k = 0; k < sink.rows.size(); ++k) {
    const StepRecord& row = sink.rows[k];
    ASSERT_EQ(row.t, static_cast<double>(k) * h);
    // Disturbances of eq. (43)-(47) over [t_k, t_k + h), evaluated at the middle of the period.
    const double t = row.t, tm = t + 0.5 * h;
    const double dz = (tm > 30.0 && tm < 32.1) ? 0.5 * 9.81 : (tm > 55.0 && tm < 58.1) ? -0.45 * 9.81 : 0.0;
    ASSERT_NEAR(row.disturbance.d_z, dz, 1e-12) << "t = " << t;
    ASSERT_NEAR(row.disturbance.d_torque[0], 0.002 * 2.237568e-3 * std::sin(tm) * std::cos(2 * tm), 1e-17);
    ASSERT_NEAR(row.disturbance.d_torque[1], (tm > 20.0 && tm < 23.1) ? 0.002 * 2.985236e-3 : 0.0, 1e-17);
    ASSERT_NEAR(row.disturbance.d_torque[2], (tm > 40.0 && tm < 43.1) ? 0.105 * 4.80374e-3 : 0.0, 1e-17);
    // The reference logged is the conical trajectory of eq. (48)-(51) at t_k.
    ASSERT_NEAR(row.ref.pos.x(), 0.2 * t * std::sin(t / 3.0), 1e-12);
    ASSERT_NEAR(row.ref.pos.z(), 0.8 * t + 2.0, 1e-12);
    ASSERT_NEAR(row.ref.psi, 0.0873 * std::sin(t / 3.0), 1e-12);
    // Eq. (22) on what the controller measured (velocity is measured noise-free in conical.toml).
    const double e_z = row.ref.pos.z() - row.meas[2], de_z = row.ref.vel.z() - row.state[kVz];
    const double T = 0.429 / (std::cos(row.meas[3]) * std::cos(row.meas[4])) *
                     (row.ref.acc.z() + 9.81 + (1.0 + k5 * k6) * e_z + (k5 + k6) * de_z);
    ASSERT_NEAR(row.commanded.thrust_N, T, 1e-12 * std::abs(T)) << "t = " << t;
    // Eq. (38) on e = phi_ref (after the tilt limit) - phi_meas; eq. (39) command = u_pid + u_nn.
    const PidGains g = s.controller.pid[0];
    const double e = row.phi_ref - row.meas[3];
    sum_e += e;
    const double u = g.kp * e + g.ki * h * sum_e + (k == 0 ? 0.0 : g.kd * (e - prev_e) / h);
    prev_e = e;
    ASSERT_NEAR(row.attitude.u_fb[0], u, 1e-12) << "t = " << t;
    ASSERT_EQ(row.attitude.u_nn[0], 0.0);
    ASSERT_EQ(row.commanded.torque_Nm[0], row.attitude.u_fb[0] + row.attitude.u_nn[0]);
    // Metrics use e = reference - TRUE state.
    const double ex = row.ref.pos.x() - row.state[kX];
    sum_ex2 += ex * ex;
    sum_abs_phi += std::abs(row.phi_ref - row.state[kPhi]);
    sum_t_abs_z += t * std::abs(row.ref.pos.z() - row.state[kZ]);
    sum_T += std::abs(row.applied.thrust_N);
  }
  EXPECT_NEAR(r.metrics.channel[kChX].rmse, std::sqrt(sum_ex2 / 6000.0), 1e-12);
  EXPECT_NEAR(r.metrics.channel[kChPhi].iae, h * sum_abs_phi, 1e-10);
  EXPECT_NEAR(r.metrics.channel[kChZ].itae, h * sum_t_abs_z, 1e-9);
  EXPECT_NEAR(r.metrics.channel[kChZ].iac, h * sum_T, 1e-9);
  // The final state is the state after the last period, not the last row.
  EXPECT_NE(r.final_state[kZ], sink.rows.back().state[kZ]);
}

TEST(Simulator, StepsIsDurationOverPeriodRounded) {
  Scenario s = conical(1.0);
  EXPECT_EQ(s.steps(), 100);
  s.control_period_s = 0.02;
  s.duration_s = 0.5;
  EXPECT_EQ(s.steps(), 25);
  StoreSink sink;
  const RunResult r = simulate(s, &sink);
  EXPECT_EQ(r.rows, 25);
  EXPECT_EQ(sink.rows.size(), 25u);
  EXPECT_NEAR(sink.rows.back().t, 0.48, 1e-15);
}

}  // namespace
}  // namespace quadtune

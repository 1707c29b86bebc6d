// Requirement metrics (sim/requirements.h) against a hand-computed 8-row series, and wired into
// simulate() on short step and hover flights.
#include <cmath>
#include <limits>
#include <vector>

#include <gtest/gtest.h>

#include "sim/position_law.h"
#include "sim/requirements.h"
#include "sim/simulator.h"
#include "tests/scenarios.h"

namespace quadtune {
namespace {

// One row of the hand series: the reference r and the true value y per channel (e = r - y).
struct HandRow {
  double t;
  std::array<double, kNumChannels> r, y;
  double phi, theta, z;
  std::array<bool, 4> clipped;
  bool tilt;
};

// 8 rows, t = 0, 0.5, ..., 3.5, the step at t0 = 1.0 (row 2):
//   x:   r 0, 0, then 2;  y 0.1, 0, 0, 0.4, 1.9, 2.3, 2.05, 2.01
//        D = 2; p = 0.2 at 1.5 (>= 10 %), 0.95 at 2.0 (>= 90 %): RISE 0.5; OVERSHOOT 100 x 0.3 / 2 = 15;
//        |e| > 0.04 last at 3.0: SETTLE 2.0; PEAK 2.
//   y:   r 0;  y 0.01, -0.02, 0.03, 0, 0, 0, 0, 0: no step (PEAK 0.03 only)
//   z:   r 2;  y 2: no step (PEAK 0)
//   phi: r (phi_ref) 0 then 0.3 from row 2, y 0: no step rows (an inner-loop reference); PEAK 0.3
//   psi: r 0 then -0.5;  y 0, 0, 0, -0.1, -0.3, -0.4, -0.42, -0.44: D = -0.5, p = 0.2 .. 0.88:
//        RISE NaN (90 % never reached), OVERSHOOT 0, SETTLE NaN (outside the band at the end); PEAK 0.5
//   true phi, theta: 0 except row 3 (0.4, 0.4) and row 5 (0.6, 0): PEAK_TILT 0.6 (row 3 has
//        acos(cos^2 0.4) = 0.5598, above max(|phi|, |theta|) = 0.4 and below their sum 0.8)
//   z (true): 2, 2, 1.9, 1.7, 1.8, 2, 2, 2: MIN_ALT 1.7
//   clipped T rows 2, 3; tau_phi row 3; tau_psi row 7: SAT z 2/8, phi 1/8, theta 0, psi 1/8, all 3/8
//   tilt clipped rows 2, 4: TILT_SAT 2/8
std::vector<HandRow> hand_rows() {
  const double yx[8] = {0.1, 0, 0, 0.4, 1.9, 2.3, 2.05, 2.01};
  const double yy[8] = {0.01, -0.02, 0.03, 0, 0, 0, 0, 0};
  const double ypsi[8] = {0, 0, 0, -0.1, -0.3, -0.4, -0.42, -0.44};
  const double z[8] = {2, 2, 1.9, 1.7, 1.8, 2, 2, 2};
  std::vector<HandRow> rows;
  for (int k = 0; k < 8; ++k) {
    const bool after = k >= 2;
    HandRow h{};
    h.t = 0.5 * k;
    h.r = {after ? 2.0 : 0.0, 0.0, 2.0, after ? 0.3 : 0.0, 0.0, after ? -0.5 : 0.0};
    h.y = {yx[k], yy[k], 2.0, 0.0, 0.0, ypsi[k]};
    h.phi = k == 3 ? 0.4 : k == 5 ? 0.6 : 0.0;
    h.theta = k == 3 ? 0.4 : 0.0;
    h.z = z[k];
    h.clipped = {k == 2 || k == 3, k == 3, false, k == 7};
    h.tilt = k == 2 || k == 4;
    rows.push_back(h);
  }
  return rows;
}

RequirementMetrics accumulate(const std::vector<HandRow>& rows, std::optional<double> t0) {
  RequirementAccumulator acc(t0);
  for (const HandRow& h : rows) {
    RequirementSample s;
    s.t = h.t;
    for (int c = 0; c < kNumChannels; ++c) {
      s.ref[c] = h.r[c];
      s.e[c] = h.r[c] - h.y[c];
    }
    s.cos_tilt = tilt_cosine_t(h.phi, h.theta);
    s.z = h.z;
    s.clipped = h.clipped;
    s.tilt_clipped = h.tilt;
    acc.add(s);
  }
  EXPECT_EQ(acc.rows(), static_cast<long>(rows.size()));
  return acc.finish();
}

TEST(Requirements, PeakSaturationTiltAltitudeByHand) {
  const RequirementMetrics m = accumulate(hand_rows(), 1.0);
  EXPECT_DOUBLE_EQ(m(kReqPeak, kChX), 2.0);
  EXPECT_DOUBLE_EQ(m(kReqPeak, kChY), 0.03);
  EXPECT_DOUBLE_EQ(m(kReqPeak, kChZ), 0.0);
  EXPECT_DOUBLE_EQ(m(kReqPeak, kChPhi), 0.3);
  EXPECT_DOUBLE_EQ(m(kReqPeak, kChTheta), 0.0);
  EXPECT_DOUBLE_EQ(m(kReqPeak, kChPsi), 0.5);
  EXPECT_DOUBLE_EQ(m(kReqSat, kChZ), 0.25);
  EXPECT_DOUBLE_EQ(m(kReqSat, kChPhi), 0.125);
  EXPECT_DOUBLE_EQ(m(kReqSat, kChTheta), 0.0);
  EXPECT_DOUBLE_EQ(m(kReqSat, kChPsi), 0.125);
  EXPECT_DOUBLE_EQ(m(kReqSat, kChAll), 0.375);
  EXPECT_TRUE(std::isnan(m(kReqSat, kChX)));
  EXPECT_DOUBLE_EQ(m(kReqTiltSat, kChAll), 0.25);
  EXPECT_NEAR(m(kReqPeakTilt, kChAll), 0.6, 1e-15);
  EXPECT_DOUBLE_EQ(m(kReqMinAlt, kChAll), 1.7);
}

TEST(Requirements, StepResponseByHand) {
  const RequirementMetrics m = accumulate(hand_rows(), 1.0);
  const std::array<bool, kNumChannels> stepped = {true, false, false, false, false, true};
  EXPECT_EQ(m.stepped, stepped);
  EXPECT_DOUBLE_EQ(m(kReqRise, kChX), 0.5);
  EXPECT_NEAR(m(kReqOvershoot, kChX), 15.0, 1e-12);
  EXPECT_DOUBLE_EQ(m(kReqSettle, kChX), 2.0);
  EXPECT_TRUE(std::isnan(m(kReqRise, kChPsi))) << "90 % never reached";
  EXPECT_DOUBLE_EQ(m(kReqOvershoot, kChPsi), 0.0);
  EXPECT_TRUE(std::isnan(m(kReqSettle, kChPsi))) << "outside the 2 % band when the flight ended";
  for (int c : {kChY, kChZ, kChPhi, kChTheta})
    for (int k : {kReqRise, kReqOvershoot, kReqSettle}) EXPECT_TRUE(std::isnan(m(k, c))) << c << " " << k;
}

TEST(Requirements, RowsInTheirOrderOnlyWhereTheyApply) {
  const auto rows = requirement_rows(accumulate(hand_rows(), 1.0));
  std::vector<std::string> got;
  for (const auto& r : rows)
    got.push_back(std::string(requirement_channel_name(r.channel)) + "/" +
                  std::string(kRequirementNames[r.metric]));
  const std::vector<std::string> expected = {
      "x/PEAK",        "x/RISE",     "x/OVERSHOOT", "x/SETTLE",     "y/PEAK",        "z/PEAK",     "z/SAT",
      "phi/PEAK",      "phi/SAT",    "theta/PEAK",  "theta/SAT",    "psi/PEAK",      "psi/SAT",    "psi/RISE",
      "psi/OVERSHOOT", "psi/SETTLE", "all/SAT",     "all/TILT_SAT", "all/PEAK_TILT", "all/MIN_ALT"};
  EXPECT_EQ(got, expected);
  // Without a step (conical, square, ...): no step rows at all.
  EXPECT_EQ(requirement_rows(accumulate(hand_rows(), std::nullopt)).size(), expected.size() - 6);
}

TEST(Requirements, HoverStepsFromTheInitialStateAndUndefinedKeepsTheRows) {
  // Hover at x_r = 1 from x = 0.5 (t0 = 0): D = 0.5; x = 0.5, 0.6, 0.98, 1.0 -> p = 0, 0.2, 0.96, 1:
  // RISE 0.2 - 0.1, OVERSHOOT 0, SETTLE 0.2 (|e| = 0.5, 0.4, 0.02, 0 against the band 0.01).
  std::vector<HandRow> rows;
  const double yx[4] = {0.5, 0.6, 0.98, 1.0};
  for (int k = 0; k < 4; ++k) {
    HandRow h{};
    h.t = 0.1 * k;
    h.r = {1.0, 0.0, 2.0, 0.0, 0.0, 0.0};
    h.y = {yx[k], 0.0, 2.0, 0.0, 0.0, 0.0};
    h.z = 2.0;
    rows.push_back(h);
  }
  const RequirementMetrics m = accumulate(rows, 0.0);
  EXPECT_TRUE(m.stepped[kChX]);
  EXPECT_FALSE(m.stepped[kChY]) << "at its reference from the start: no step";
  EXPECT_NEAR(m(kReqRise, kChX), 0.2 - 0.1, 1e-15);
  EXPECT_DOUBLE_EQ(m(kReqOvershoot, kChX), 0.0);
  EXPECT_DOUBLE_EQ(m(kReqSettle, kChX), 0.2) << "|e| = 0.02 > 0.02 |D| = 0.01 last at 0.2 s";
  const RequirementMetrics u = m.undefined();
  EXPECT_EQ(requirement_rows(u).size(), requirement_rows(m).size());
  for (const auto& r : requirement_rows(u)) EXPECT_TRUE(std::isnan(r.value));
}

TEST(Requirements, SimulatedStepHasStepRowsOnlyOnTheSteppedChannel) {
  // 1 m step in x at 0.5 s, 3 s of flight; the log gives PEAK and PEAK_TILT independently.
  Scenario s = test_support::hover_scenario(3.0);
  s.trajectory_spec.type = TrajectoryType::kStep;
  s.trajectory_spec.step.from = {0.0, 0.0, 2.0};
  s.trajectory_spec.step.to = {1.0, 0.0, 2.0};
  s.trajectory_spec.step.time = 0.5;
  s.trajectory = make_trajectory(s.trajectory_spec);
  struct Log final : StepSink {
    double peak_x = 0.0, peak_tilt = 0.0, min_z = 1e9;
    void record(const StepRecord& row, std::span<const double>) override {
      peak_x = std::max(peak_x, std::abs(row.ref.pos.x() - row.state[kX]));
      peak_tilt = std::max(peak_tilt, std::acos(std::cos(row.state[kPhi]) * std::cos(row.state[kTheta])));
      min_z = std::min(min_z, row.state[kZ]);
    }
  } log;
  const RunResult r = simulate(s, &log);
  ASSERT_EQ(r.status, RunStatus::kOk) << r.reason;
  const RequirementMetrics& m = r.requirements;
  const std::array<bool, kNumChannels> stepped = {true, false, false, false, false, false};
  EXPECT_EQ(m.stepped, stepped);
  EXPECT_EQ(m(kReqPeak, kChX), log.peak_x);
  EXPECT_EQ(m(kReqPeakTilt, kChAll), log.peak_tilt);
  EXPECT_EQ(m(kReqMinAlt, kChAll), log.min_z);
  EXPECT_GT(m(kReqPeak, kChX), 0.9);
  EXPECT_GT(m(kReqRise, kChX), 0.0);
  EXPECT_LT(m(kReqRise, kChX), 2.5);
  EXPECT_GE(m(kReqOvershoot, kChX), 0.0);
  const double rows = static_cast<double>(r.rows);
  EXPECT_EQ(m(kReqSat, kChZ), static_cast<double>(r.saturation.thrust) / rows);
  for (int a = 0; a < 3; ++a)
    EXPECT_EQ(m(kReqSat, kChPhi + a), static_cast<double>(r.saturation.torque[a]) / rows);
  EXPECT_EQ(m(kReqTiltSat, kChAll), static_cast<double>(r.saturation.tilt) / rows);
  EXPECT_GT(m(kReqTiltSat, kChAll), 0.0) << "a 1 m step asks for more than the tilt limit";
  EXPECT_GE(m(kReqSat, kChAll), m(kReqSat, kChPhi));
}

TEST(Requirements, DivergedFlightHasEveryValueNan) {
  Scenario s = test_support::hover_scenario(2.0);
  s.limits.thrust_max_N = 0.1;  // it falls from 2 m
  s.divergence.min_altitude_m = 0.0;
  const RunResult r = simulate(s);
  ASSERT_EQ(r.status, RunStatus::kDiverged);
  for (const auto& row : r.requirements.value)
    for (double v : row) EXPECT_TRUE(std::isnan(v));
  // The same fall with the ground off: it completes, and the thrust is clipped at every step.
  s.divergence.min_altitude_m = -std::numeric_limits<double>::infinity();
  s.duration_s = 1.0;
  const RunResult f = simulate(s);
  ASSERT_EQ(f.status, RunStatus::kOk) << f.reason;
  EXPECT_EQ(f.requirements(kReqSat, kChZ), 1.0);
  EXPECT_EQ(f.requirements(kReqSat, kChAll), 1.0);
  EXPECT_LT(f.requirements(kReqMinAlt, kChAll), 0.0);
}

}  // namespace
}  // namespace quadtune

// Flights in lanes (sim/plant_lanes.h, sim/simulator.cpp's fly_lanes): every width gives each
// flight the bits of the one-flight path, whatever its lane, its batch-mates and the thread count,
// on every controller and on diverging flights.
#include <atomic>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "experiments/io/config.h"
#include "experiments/workflows/settings.h"
#include "sim/plant_lanes.h"
#include "sim/simulator.h"
#include "tests/support.h"

namespace quadtune {
namespace {

using test_support::kConical;
using test_support::same_bits;

// The widths this processor runs, 1 always.
std::vector<int> supported_widths() {
  std::vector<int> w;
  for (const int width : {1, 2, 4, 8})
    if (lanes_supported(width)) w.push_back(width);
  return w;
}

// A spread of states and inputs: small angles (the kernels), angles beyond pi/4 in one lane of a
// group (libm for that lane only), a huge rate, a non-finite state.
struct LaneCase {
  StateVector s;
  PeriodCoefficientsT<double> c;
  double h;
};
std::vector<LaneCase> lane_cases() {
  std::vector<LaneCase> out;
  for (int i = 0; i < 23; ++i) {  // not a multiple of any width: the last group is padded
    const double a = 0.01 * (i + 1);
    LaneCase lc;
    lc.s << 0.1 * i, -0.2, 2.0 + 0.01 * i, 0.3, -0.2 * a, 0.8, a, -0.7 * a, 0.5 * a, 0.3, -0.2, 0.1 * i;
    if (i == 5) lc.s[kTheta] = 1.2;  // beyond pi/4: libm
    if (i == 11) lc.s[kPsi] = -3.0;  // a yaw beyond pi/4 alone also takes libm
    if (i == 13) lc.s[kQ] = 1e150;   // overflows to inf within the period
    if (i == 17) lc.s[kPhi] = std::numeric_limits<double>::quiet_NaN();
    PlantParams p;
    p.Ix *= 1.0 + 0.01 * i;
    PlantForcing f;
    f.mass_kg = 0.429 * (1.0 + 0.003 * i);
    f.d_z = 0.01 * i;
    f.d_torque_Nm = {1e-4 * i, -2e-4, 0.0};
    const ControlInput u{4.2 + 0.01 * i, {1e-3 * (i % 3), -1e-3, 2e-4}};
    lc.c = PeriodCoefficientsT<double>(to_scalar_params(p), u, to_scalar_forcing(f));
    lc.h = i % 2 ? 0.01 : 0.005;
    out.push_back(lc);
  }
  return out;
}

TEST(PlantLanes, EveryWidthGivesEachFlightTheBitsOfTheOneFlightPath) {
  const std::vector<LaneCase> cases = lane_cases();
  for (const int substeps : {1, 4}) {
    std::vector<StateVector> expected;
    for (const LaneCase& lc : cases) {
      StateVector s = lc.s;
      integrate_period_t(lc.c, lc.h, substeps, s);
      expected.push_back(s);
    }
    for (const int width : supported_widths()) {
      SCOPED_TRACE("width " + std::to_string(width) + ", substeps " + std::to_string(substeps));
      // In order, and reversed (each flight in another lane, with other batch-mates).
      for (const bool reversed : {false, true}) {
        std::vector<StateVector> states;
        std::vector<LanePeriod> periods;
        for (const LaneCase& lc : cases) states.push_back(lc.s);
        for (std::size_t i = 0; i < cases.size(); ++i) {
          const std::size_t j = reversed ? cases.size() - 1 - i : i;
          periods.push_back({&cases[j].c, cases[j].h, states[j].data()});
        }
        integrate_lanes(width, substeps, periods);
        for (std::size_t i = 0; i < cases.size(); ++i)
          for (int k = 0; k < 12; ++k)
            EXPECT_TRUE(same_bits(states[i][k], expected[i][k]))
                << "flight " << i << " component " << kStateNames[k] << ": " << states[i][k] << " vs "
                << expected[i][k];
      }
    }
  }
  // The cases do reach both branches and the faults.
  StateVector hot = cases[13].s;
  integrate_period_t(cases[13].c, cases[13].h, 4, hot);
  EXPECT_FALSE(hot.allFinite());
}

// The position stage (eq. 22-28 and the tilt's cosine) across lanes: yaw references in every
// quadrant and beyond the reduction (libm for that lane), clamped arcsines, the thrust floor, a
// NaN measurement, a true roll beyond pi/4.
std::vector<PositionLane> position_cases() {
  std::vector<PositionLane> out;
  for (int i = 0; i < 29; ++i) {
    PositionLane p;
    PositionLawIn<double>& in = p.in;
    in.mass = 0.429 * (1.0 + 0.01 * i);
    in.g = 9.81;
    for (int j = 0; j < 6; ++j) in.k[j] = 0.5 + 0.1 * ((i + j) % 7);
    for (int j = 0; j < 3; ++j) {
      in.ref_pos[j] = 0.1 * (i - j);
      in.ref_vel[j] = 0.05 * (j - i % 5);
      in.ref_acc[j] = 0.02 * ((i * (j + 1)) % 9) - 0.08;
      in.pos[j] = in.ref_pos[j] + 0.01 * ((i + 2 * j) % 5 - 2);
      in.vel[j] = in.ref_vel[j] - 0.02 * ((i + j) % 3 - 1);
    }
    in.ref_psi = -4.0 + 0.3 * i;
    in.phi = 0.02 * (i % 9) - 0.08;
    in.theta = -0.015 * (i % 7) + 0.04;
    p.true_phi = in.phi + 0.003;
    p.true_theta = in.theta - 0.002;
    if (i == 3) in.ref_psi = 2e5;                                     // beyond the reduction: libm
    if (i == 7) in.phi = std::numeric_limits<double>::quiet_NaN();    // a lost measurement
    if (i == 9) in.ref_acc[2] = -30.0;                                // a free-fall demand: the floor
    if (i == 12) in.pos[0] = in.ref_pos[0] - 40.0;                    // |U_x| > 1: the arcsine clamps
    if (i == 15) in.theta = 1.2;                                      // beyond pi/4
    if (i == 20) p.true_phi = 3.0;
    out.push_back(p);
  }
  return out;
}

TEST(PlantLanes, PositionStageGivesEveryLaneTheBitsOfWidthOne) {
  const std::vector<PositionLane> cases = position_cases();
  std::vector<PositionLane> expected = cases;
  position_lanes(1, expected);
  for (const int width : supported_widths()) {
    for (const bool reversed : {false, true}) {
      SCOPED_TRACE("width " + std::to_string(width) + (reversed ? ", reversed" : ""));
      std::vector<PositionLane> lanes;
      for (std::size_t i = 0; i < cases.size(); ++i) lanes.push_back(cases[reversed ? cases.size() - 1 - i : i]);
      position_lanes(width, lanes);
      for (std::size_t i = 0; i < cases.size(); ++i) {
        const PositionLane& a = lanes[reversed ? cases.size() - 1 - i : i];
        const PositionLane& b = expected[i];
        EXPECT_TRUE(same_bits(a.out.thrust, b.out.thrust) && same_bits(a.out.ux, b.out.ux) &&
                    same_bits(a.out.uy, b.out.uy) && same_bits(a.out.phi_ref, b.out.phi_ref) &&
                    same_bits(a.out.theta_ref, b.out.theta_ref) && same_bits(a.cos_tilt, b.cos_tilt))
            << "case " << i;
      }
    }
  }
  // Width 1 is the law itself, and the cases reach its branches.
  for (std::size_t i = 0; i < cases.size(); ++i) {
    const PositionLawOut<double> law = position_law_t(cases[i].in);
    EXPECT_TRUE(same_bits(law.thrust, expected[i].out.thrust) && same_bits(law.phi_ref, expected[i].out.phi_ref));
  }
  EXPECT_TRUE(std::isnan(expected[7].out.thrust));
  EXPECT_LT(expected[9].out.thrust, 0.0);
  EXPECT_TRUE(std::isfinite(expected[9].out.ux));
  const double half_pi = lane_asin(1.0);  // a clamped arcsine
  EXPECT_TRUE(std::fabs(expected[12].out.phi_ref) == half_pi || std::fabs(expected[12].out.theta_ref) == half_pi)
      << expected[12].out.phi_ref << " " << expected[12].out.theta_ref;
  EXPECT_THROW(position_lanes(3, std::span<PositionLane>(expected.data(), 1)), std::invalid_argument);
}

TEST(PlantLanes, WidthsAreOfThisMachine) {
  EXPECT_TRUE(lanes_supported(1));
  EXPECT_TRUE(lanes_supported(machine_lanes()));
  for (const int bad : {0, 3, 16, -1}) {
    EXPECT_FALSE(lanes_supported(bad)) << bad;
    StateVector s = StateVector::Zero();
    const PeriodCoefficientsT<double> c(to_scalar_params(PlantParams{}), ControlInput{}, to_scalar_forcing(PlantForcing{}));
    const LanePeriod p{&c, 0.01, s.data()};
    EXPECT_THROW(integrate_lanes(bad, 4, std::span<const LanePeriod>(&p, 1)), std::invalid_argument) << bad;
  }
  std::vector<Scenario> one(1, load_checked_experiment(kConical).scenario);
  try {
    simulate_batch(one, 1, {.lanes = 3});
    ADD_FAILURE() << "no exception for 3 lanes";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("lanes"), std::string::npos) << e.what();
  }
}

void expect_same_flight(const RunResult& a, const RunResult& b) {
  EXPECT_EQ(a.status, b.status);
  EXPECT_EQ(a.reason, b.reason);
  EXPECT_EQ(a.rows, b.rows);
  EXPECT_TRUE(same_bits(a.t_end, b.t_end));
  for (int c = 0; c < kNumChannels; ++c)
    for (int m = 0; m < 7; ++m) EXPECT_TRUE(same_bits(a.metrics.channel[c][m], b.metrics.channel[c][m]));
  for (int i = 0; i < 12; ++i) EXPECT_TRUE(same_bits(a.final_state[i], b.final_state[i])) << kStateNames[i];
  EXPECT_EQ(a.saturation.thrust, b.saturation.thrust);
  EXPECT_EQ(a.saturation.torque, b.saturation.torque);
  EXPECT_EQ(a.saturation.tilt, b.saturation.tilt);
  for (int m = 0; m < kNumRequirementMetrics; ++m)
    for (int c = 0; c <= kNumChannels; ++c) EXPECT_TRUE(same_bits(a.requirements(m, c), b.requirements(m, c)));
  ASSERT_EQ(a.fel_final_weights.has_value(), b.fel_final_weights.has_value());
  if (a.fel_final_weights)
    for (int n = 0; n < 3; ++n) {
      const FelWeights &wa = (*a.fel_final_weights)[n], &wb = (*b.fel_final_weights)[n];
      ASSERT_EQ(wa.w2.size(), wb.w2.size());
      for (std::size_t i = 0; i < wa.w2.size(); ++i) EXPECT_TRUE(same_bits(wa.w2[i], wb.w2[i]));
      EXPECT_TRUE(same_bits(wa.b2, wb.b2));
    }
}

TEST(SimulatorLanes, EveryWidthAndThreadCountGivesSimulatesBitsOnEveryController) {
  const Scenario base = load_checked_experiment(kConical).scenario;
  ASSERT_TRUE(base.disturbances_enabled);
  ASSERT_FALSE(base.disturbances.empty());
  std::vector<Scenario> batch;
  for (const ControllerKind kind : {ControllerKind::kPid, ControllerKind::kFuzzyPid, ControllerKind::kFel})
    for (std::uint64_t seed = 1; seed <= 6; ++seed) {
      Scenario s = base;
      s.controller.kind = kind;
      s.seed = seed;
      s.duration_s = 1.0 + 0.25 * static_cast<double>(seed % 3);  // flights of different lengths
      if (seed == 2) {  // diverges within a few steps: its lane refills mid-batch
        s.limits.torque_max_Nm = {1e-9, 1e-9, 1e-9};
        s.initial_state[kQ] = 5.0;
      }
      if (seed == 4) s.integration_substeps = 2;  // moves in a group of its own
      if (seed == 5) s.control_period_s = 0.005;  // another h in the same group
      if (seed == 6) s.initial_state[kTheta] = 1.0;  // starts beyond pi/4: libm in its lane
      // Flights that share the batch's reference and disturbance samples, and some that do not:
      // another disturbance set, none, another trajectory object.
      if (seed == 3 && kind == ControllerKind::kPid) s.disturbances.at(0).amplitude *= 2.0;
      if (seed == 3 && kind == ControllerKind::kFuzzyPid) s.disturbances_enabled = false;
      if (seed == 1 && kind == ControllerKind::kFel) s.trajectory = make_trajectory(s.trajectory_spec);
      batch.push_back(s);
    }
  std::vector<RunResult> expected;
  for (const Scenario& s : batch) expected.push_back(simulate(s));
  int diverged = 0;
  for (const RunResult& r : expected) diverged += r.status == RunStatus::kDiverged;
  EXPECT_GE(diverged, 3);
  EXPECT_LT(diverged, static_cast<int>(batch.size()));
  for (const int width : supported_widths())
    for (const int threads : {1, 2}) {
      SCOPED_TRACE("lanes " + std::to_string(width) + ", threads " + std::to_string(threads));
      std::atomic<long> flown{0};
      const std::vector<RunResult> got = simulate_batch(batch, threads, {.lanes = width, .flights_done = &flown});
      ASSERT_EQ(got.size(), batch.size());
      EXPECT_EQ(flown.load(), static_cast<long>(batch.size()));
      for (std::size_t i = 0; i < batch.size(); ++i) {
        SCOPED_TRACE("scenario " + std::to_string(i));
        expect_same_flight(got[i], expected[i]);
      }
    }
}

}  // namespace
}  // namespace quadtune

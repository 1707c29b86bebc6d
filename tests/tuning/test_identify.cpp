// Plant identification (tuning/identify.h) and flight logs from CSV (experiments/flight_log.h):
// the templated plant of sim/plant.h against the simulator's double path (bit for bit) and against
// finite differences (Jets); recovery of a known plant from noise-free logs; honest standard errors
// on noisy logs (20 seeds); rank deficiency reported; determinism across thread counts; every bad
// CSV the reader must reject.
#include <sys/stat.h>
#include <unistd.h>

#include <bit>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

#include <ceres/jet.h>
#include <gtest/gtest.h>

#include "experiments/io/config.h"
#include "experiments/io/flight_log.h"
#include "experiments/io/output.h"
#include "sim/rng.h"
#include "sim/simulator.h"
#include "tuning/identify.h"

#include "tests/support.h"

namespace quadtune {
namespace {

namespace fs = std::filesystem;

using test_support::same_bits;

// ---- The templated plant ---------------------------------------------------------------------

struct RandomCase {
  PlantParams P;
  StateVector s;
  ControlInput u;
  PlantForcing f;
};

RandomCase random_case(Rng& rng, double angle_range) {
  RandomCase c;
  c.P.Ix = rng.uniform(1e-3, 5e-3), c.P.Iy = rng.uniform(1e-3, 5e-3), c.P.Iz = rng.uniform(2e-3, 8e-3);
  for (int i = 0; i < 6; ++i) c.s[i] = rng.uniform(-5.0, 5.0);
  for (int i = 6; i < 9; ++i) c.s[i] = rng.uniform(-angle_range, angle_range);
  for (int i = 9; i < 12; ++i) c.s[i] = rng.uniform(-3.0, 3.0);
  c.u = {rng.uniform(0.0, 7.0), {rng.uniform(-0.3, 0.3), rng.uniform(-0.3, 0.3), rng.uniform(-0.1, 0.1)}};
  c.f.mass_kg = rng.uniform(0.38, 0.5);
  c.f.d_z = rng.uniform(-5.0, 5.0);
  c.f.d_torque_Nm = {rng.uniform(-0.01, 0.01), rng.uniform(-0.01, 0.01), rng.uniform(-0.01, 0.01)};
  return c;
}

TEST(PlantTemplate, DoubleInstantiationIsPlantDerivativeBitForBit) {
  Rng rng(7);
  for (double range : {0.7, 1.4}) {  // inside the fdlibm-kernel range and beyond it (libm)
    for (int n = 0; n < 20000; ++n) {
      const RandomCase c = random_case(rng, range);
      const StateVector a = plant_derivative(c.P, c.s, c.u, c.f);
      const StateVector b =
          plant_derivative_t<double>(to_scalar_params(c.P), c.s, c.u, to_scalar_forcing(c.f));
      for (int i = 0; i < 12; ++i)
        ASSERT_TRUE(same_bits(a[i], b[i])) << "component " << i << ": " << a[i] << " vs " << b[i];
      StateVector s1 = c.s, s2 = c.s;
      integrate_period(c.P, c.u, c.f, 0.01, 4, s1);
      integrate_period_t(PeriodCoefficientsT<double>(to_scalar_params(c.P), c.u, to_scalar_forcing(c.f)),
                         0.01, 4, s2);
      for (int i = 0; i < 12; ++i) ASSERT_TRUE(same_bits(s1[i], s2[i])) << "integrated component " << i;
    }
  }
}

// With a Jet the scalar part is the double path (to rounding), and the derivative part matches
// central finite differences of the double path (what the identification differentiates).
TEST(PlantTemplate, JetValueIsTheDoublePathAndItsDerivativeMatchesFiniteDifferences) {
  using J = ceres::Jet<double, 4>;  // d/d(mass, Ix, phi, q)
  Rng rng(11);
  double worst = 0.0;
  for (double range : {0.7, 1.3}) {
    for (int n = 0; n < 300; ++n) {
      const RandomCase c = random_case(rng, range);
      const auto run = [&](const PlantParamsT<J>& p, const PlantForcingT<J>& f, StateVectorT<J> s) {
        integrate_period_t(PeriodCoefficientsT<J>(p, c.u, f), 0.01, 4, s);
        return s;
      };
      PlantParamsT<J> pj{J(c.P.mass), J(c.P.Ix, 1), J(c.P.Iy), J(c.P.Iz), J(c.P.g)};
      PlantForcingT<J> fj{J(c.f.mass_kg, 0),
                          J(c.f.d_z),
                          {J(c.f.d_torque_Nm[0]), J(c.f.d_torque_Nm[1]), J(c.f.d_torque_Nm[2])}};
      StateVectorT<J> sj;
      for (int i = 0; i < 12; ++i) sj[i] = J(c.s[i]);
      sj[kPhi].v[2] = 1.0;
      sj[kQ].v[3] = 1.0;
      const StateVectorT<J> out = run(pj, fj, sj);
      StateVector ref = c.s;
      integrate_period(c.P, c.u, c.f, 0.01, 4, ref);
      // ceres::Jet divides through the reciprocal: a few ulp from the double path.
      for (int i = 0; i < 12; ++i)
        ASSERT_NEAR(out[i].a, ref[i], 1e-14 * std::max(1.0, std::abs(ref[i]))) << "value of component " << i;
      // Central differences, step relative to each variable.
      for (int v = 0; v < 4; ++v) {
        const double x = v == 0 ? c.f.mass_kg : v == 1 ? c.P.Ix : v == 2 ? c.s[kPhi] : c.s[kQ];
        const double step = 1e-5 * std::max(std::abs(x), 1e-3);
        StateVector sp = c.s, sm = c.s;
        PlantParams Pp = c.P, Pm = c.P;
        PlantForcing fp = c.f, fm = c.f;
        if (v == 0) fp.mass_kg += step, fm.mass_kg -= step;
        if (v == 1) Pp.Ix += step, Pm.Ix -= step;
        if (v == 2) sp[kPhi] += step, sm[kPhi] -= step;
        if (v == 3) sp[kQ] += step, sm[kQ] -= step;
        integrate_period(Pp, c.u, fp, 0.01, 4, sp);
        integrate_period(Pm, c.u, fm, 0.01, 4, sm);
        for (int i = 0; i < 12; ++i) {
          const double fd = (sp[i] - sm[i]) / (2.0 * step);
          const double ad = out[i].v[v];
          worst =
              std::max(worst, std::abs(fd - ad) / std::max(1.0, std::abs(ad)) * std::max(std::abs(x), 1e-3));
        }
      }
    }
  }
  // Truncation (step^2 ~ 1e-10 relative) and cancellation (1e-16 / 1e-5): ~1e-10 of x * d/dx.
  EXPECT_LT(worst, 1e-8);
}

// ---- Logged flights ------------------------------------------------------------------------

// The plant the logs are flown with (the controller is designed for it too); identification
// starts from PlantParams{} (the AR.Drone values), 10-25 % away.
PlantParams true_plant() {
  PlantParams p;
  p.mass = 0.5;
  p.Ix = 2.5e-3;
  p.Iy = 3.3e-3;
  p.Iz = 5.6e-3;
  return p;
}

// The paper's conical flight (eq. 48-51) with the shipped PID gains, no disturbances, no weight
// change, noise off (switch it on per test).
Scenario conical_scenario(double duration) {
  Scenario s;
  s.plant = true_plant();
  s.control_period_s = 0.01;
  s.duration_s = duration;
  s.integration_substeps = 4;
  s.trajectory = std::make_shared<ConicalTrajectory>(ConicalParams{});
  const ReferencePoint r0 = s.trajectory->at(0.0);
  s.initial_state.segment<3>(kX) = r0.pos;
  s.initial_state.segment<3>(kVx) = r0.vel;
  s.initial_state[kPsi] = r0.psi;
  s.disturbances_enabled = false;
  s.weight_change.enabled = false;
  s.noise.enabled = false;
  s.controller.kind = ControllerKind::kPid;
  s.controller.pid = {
      {{0.018, 0.0006, 0.008}, {0.018, 0.0006, 0.008}, {0.05, 0.0007, 0.002}}};  // experiments/conical.toml
  return s;
}

// Records the true-state log and the measured log of a flight.
class LogSink final : public StepSink {
 public:
  LogSink(double h, int substeps) {
    truth.control_period_s = meas.control_period_s = h;
    truth.integration_substeps = meas.integration_substeps = substeps;
  }
  void record(const StepRecord& row, std::span<const double>) override {
    truth.t.push_back(row.t);
    truth.state.push_back(row.state);
    truth.input.push_back(row.applied);
    StateVector m = StateVector::Constant(std::numeric_limits<double>::quiet_NaN());
    for (int i = 0; i < 3; ++i) m[kX + i] = row.meas[i], m[kPhi + i] = row.meas[3 + i];
    meas.t.push_back(row.t);
    meas.state.push_back(m);
    meas.input.push_back(row.applied);
  }
  FlightLog truth, meas;
};

LogSink fly(const Scenario& sc) {
  LogSink sink(sc.control_period_s, sc.integration_substeps);
  const RunResult r = simulate(sc, &sink);
  EXPECT_EQ(r.status, RunStatus::kOk) << r.reason;
  return sink;
}

ModelParameters start_values() { return ModelParameters{}; }  // PlantParams{} and no disturbance

double truth_of(const std::string& name, const PlantParams& p, const DisturbanceValue& d) {
  if (name == "plant.mass") return p.mass;
  if (name == "plant.Ix") return p.Ix;
  if (name == "plant.Iy") return p.Iy;
  if (name == "plant.Iz") return p.Iz;
  if (name == "d_z") return d.d_z;
  if (name == "d_phi") return d.d_torque[0];
  if (name == "d_theta") return d.d_torque[1];
  return d.d_torque[2];
}

const ParameterEstimate& find(const IdentifyResult& r, const std::string& name) {
  for (const auto& p : r.parameters)
    if (p.name == name) return p;
  throw std::logic_error("no parameter " + name);
}

TEST(Identify, NoiseFreeTrueColumnsRecoverMassAndInertias) {
  const Scenario sc = conical_scenario(10.0);
  const LogSink log = fly(sc);
  IdentifyOptions o;  // fits mass, Ix, Iy, Iz; columns true
  const IdentifyResult r = identify(log.truth, start_values(), o);
  EXPECT_TRUE(r.converged) << r.full_report;
  ASSERT_EQ(r.parameters.size(), 4u);
  for (const auto& p : r.parameters) {
    const double truth = truth_of(p.name, sc.plant, {});
    EXPECT_TRUE(p.identifiable) << p.name;
    EXPECT_NEAR(p.estimate / truth, 1.0, 1e-6) << p.name << ": " << p.estimate << " vs " << truth;
    EXPECT_NE(p.start, truth);
  }
  for (int i = 0; i < 12; ++i) EXPECT_LT(r.residual_rms[i], 1e-9) << "component " << i;
  EXPECT_EQ(r.num_segments, 19);  // 999 intervals / 50, the last taking the remainder
  EXPECT_EQ(r.num_residuals, 12 * 999);
  EXPECT_FALSE(r.brief_report.empty());
  EXPECT_NE(r.full_report.find("Termination"), std::string::npos);
}

TEST(Identify, NoiseFreeTrueColumnsRecoverConstantDisturbances) {
  Scenario sc = conical_scenario(10.0);
  sc.disturbances_enabled = true;
  const auto term = [](DisturbanceChannel ch, double a) {
    DisturbanceTerm d;
    d.channel = ch;
    d.shape = DisturbanceShape::kConstant;
    d.amplitude = a;
    return d;
  };
  sc.disturbances = {term(DisturbanceChannel::kZ, 0.8), term(DisturbanceChannel::kPhi, 4e-4),
                     term(DisturbanceChannel::kTheta, -3e-4), term(DisturbanceChannel::kPsi, 5e-4)};
  const DisturbanceValue dv = evaluate_disturbances(sc.disturbances, 1.0);
  const LogSink log = fly(sc);
  IdentifyOptions o;
  o.fit = {"plant.mass", "plant.Ix", "plant.Iy", "plant.Iz", "d_z", "d_phi", "d_theta", "d_psi"};
  const IdentifyResult r = identify(log.truth, start_values(), o);
  EXPECT_TRUE(r.converged) << r.full_report;
  for (const auto& p : r.parameters) {
    const double truth = truth_of(p.name, sc.plant, dv);
    EXPECT_TRUE(p.identifiable) << p.name;
    EXPECT_NEAR(p.estimate / truth, 1.0, 1e-6) << p.name << ": " << p.estimate << " vs " << truth;
  }
  EXPECT_DOUBLE_EQ(r.estimate.d_z, find(r, "d_z").estimate);
  EXPECT_DOUBLE_EQ(r.estimate.plant.g, 9.81);
}

TEST(Identify, UnfittedParametersStayAtTheirStart) {
  const Scenario sc = conical_scenario(5.0);
  const LogSink log = fly(sc);
  IdentifyOptions o;
  o.fit = {"plant.Iy"};
  ModelParameters start = start_values();
  start.plant.mass = sc.plant.mass;  // known
  const IdentifyResult r = identify(log.truth, start, o);
  ASSERT_EQ(r.parameters.size(), 1u);
  EXPECT_EQ(r.estimate.plant.mass, sc.plant.mass);
  EXPECT_EQ(r.estimate.plant.Ix, start.plant.Ix);
  EXPECT_EQ(r.estimate.plant.Iz, start.plant.Iz);
  EXPECT_TRUE(r.parameters[0].identifiable);
  // Ix and Iz held at wrong values: Iy absorbs some of it, but stays within 15 % of the truth.
  EXPECT_NEAR(r.parameters[0].estimate / sc.plant.Iy, 1.0, 0.15);
}

// A step in x without yaw, noise-free: phi, p and r stay exactly 0, so nothing in the log depends on
// Ix or Iz (their Jacobian columns vanish). Reported, not a failure; mass and Iy still recovered.
TEST(Identify, InertiasWithoutMotionAreReportedNotIdentifiable) {
  Scenario sc = conical_scenario(6.0);
  const Eigen::Vector3d p0(0.0, 0.0, 1.0), p1(1.0, 0.0, 1.5);
  sc.trajectory = std::make_shared<StepTrajectory>(p0, p1, 0.0, 0.0, 1.0);
  sc.initial_state = StateVector::Zero();
  sc.initial_state.segment<3>(kX) = p0;
  const LogSink log = fly(sc);
  IdentifyOptions o;
  const IdentifyResult r = identify(log.truth, start_values(), o);
  EXPECT_FALSE(find(r, "plant.Iz").identifiable);
  EXPECT_FALSE(find(r, "plant.Ix").identifiable);
  EXPECT_TRUE(std::isinf(find(r, "plant.Iz").std_error));
  EXPECT_NE(r.covariance_message.find("plant.Iz"), std::string::npos) << r.covariance_message;
  EXPECT_TRUE(r.covariance_ok) << r.covariance_message;
  for (const char* name : {"plant.mass", "plant.Iy"}) {
    const ParameterEstimate& p = find(r, name);
    EXPECT_TRUE(p.identifiable) << name;
    EXPECT_TRUE(std::isfinite(p.std_error)) << name;
    EXPECT_NEAR(p.estimate / truth_of(name, sc.plant, {}), 1.0, 1e-6) << name;
  }
  EXPECT_TRUE(std::isnan(r.correlation(1, 0)));
  EXPECT_DOUBLE_EQ(r.correlation(0, 0), 1.0);
}

IdentifyOptions measured_options() {
  IdentifyOptions o;
  o.columns = LogColumns::kMeasured;
  o.position_noise_std_m = 0.1;  // the simulator's noise (NoiseOptions defaults)
  o.attitude_noise_std_rad = 0.1;
  return o;
}

TEST(Identify, NoisyMeasuredLogEstimatesWithinThreeStandardErrors) {
  Scenario sc = conical_scenario(12.0);
  sc.noise.enabled = true;
  sc.seed = 3;
  const LogSink log = fly(sc);
  const IdentifyResult r = identify(log.meas, start_values(), measured_options());
  EXPECT_TRUE(r.converged) << r.full_report;
  EXPECT_TRUE(r.covariance_ok) << r.covariance_message;
  for (const auto& p : r.parameters) {
    const double truth = truth_of(p.name, sc.plant, {});
    EXPECT_TRUE(p.identifiable) << p.name;
    EXPECT_LT(std::abs(p.estimate - truth), 3.0 * p.std_error)
        << p.name << ": " << p.estimate << " +- " << p.std_error << " vs " << truth;
    EXPECT_LT(p.std_error / truth, 0.1) << p.name;  // informative, not just wide
    EXPECT_LE(p.ci_low, p.estimate);
    EXPECT_NEAR(p.ci_high - p.estimate, 1.96 * p.std_error, 1e-15 * std::abs(p.estimate));
  }
  // Residuals are the noise: unit variance after scaling by its std, RMS 0.1 on observed components.
  EXPECT_NEAR(r.residual_variance, 1.0, 0.05);
  for (int i : {kX, kY, kZ, kPhi, kTheta, kPsi}) EXPECT_NEAR(r.residual_rms[i], 0.1, 0.01) << i;
  for (int i : {kVx, kVy, kVz, kP, kQ, kR}) EXPECT_TRUE(std::isnan(r.residual_rms[i])) << i;
  EXPECT_EQ(r.num_free_parameters, 4 + 12 * r.num_segments);
  EXPECT_EQ(r.num_residuals, 6 * 1200 + 12 * (r.num_segments - 1));  // observations + junction defects
  for (int a = 0; a < 4; ++a) {
    EXPECT_DOUBLE_EQ(r.correlation(a, a), 1.0);
    for (int b = 0; b < 4; ++b) {
      EXPECT_EQ(r.correlation(a, b), r.correlation(b, a));
      EXPECT_LE(std::abs(r.correlation(a, b)), 1.0);
    }
  }
}

// Why measured mode ties its segments together: left independent (continuity_scale = 0), each
// segment's 12 free initial states soak up noise that, through the controller, also drove the
// inputs, and the inertias come out biased by many standard errors.
TEST(Identify, IndependentSegmentsAreBiasedInClosedLoop) {
  Scenario sc = conical_scenario(12.0);
  sc.noise.enabled = true;
  sc.seed = 3;
  const LogSink log = fly(sc);
  IdentifyOptions o = measured_options();
  o.continuity_scale = 0.0;
  const IdentifyResult r = identify(log.meas, start_values(), o);
  EXPECT_NE(r.brief_report.find("independent segments"), std::string::npos);
  double worst = 0.0;
  for (const auto& p : r.parameters)
    worst = std::max(worst, std::abs(p.estimate - truth_of(p.name, sc.plant, {})) / p.std_error);
  std::printf("  independent segments: largest |estimate - truth| / se = %.1f\n", worst);
  EXPECT_GT(worst, 5.0);
}

// Over 20 noise seeds the standardised errors (estimate - truth) / se of each parameter have a
// spread near 1: the standard errors are honest. 6 s logs keep it quick (also under the
// sanitizers); measured on these seeds: sd 0.84-1.17 at 6 s, 0.92-1.03 at 12 s, 0.80-0.97 at
// 20 s; at 4 s the linearisation starts to show (Ix: 1.8).
// The coverage statistics need the 20 seeds and run in the Release pass. Under the sanitizers
// (every fit about 6x slower) 4 seeds check the same code for memory and undefined behaviour, and
// each fit's covariance, without the statistics (tests/README.md, "Time").
#ifdef QUADTUNE_SANITIZED_BUILD
constexpr std::uint64_t kCoverageSeeds = 4;
#else
constexpr std::uint64_t kCoverageSeeds = 20;
#endif

TEST(Identify, StandardErrorsAreHonestOverTwentySeeds) {
  const std::vector<std::string> names = {"plant.mass", "plant.Ix", "plant.Iy", "plant.Iz"};
  std::vector<std::vector<double>> z(names.size());
  for (std::uint64_t seed = 1; seed <= kCoverageSeeds; ++seed) {
    Scenario sc = conical_scenario(6.0);
    sc.noise.enabled = true;
    sc.seed = seed;
    const LogSink log = fly(sc);
    IdentifyOptions o = measured_options();
    o.threads = 2;
    const IdentifyResult r = identify(log.meas, start_values(), o);
    ASSERT_TRUE(r.covariance_ok) << "seed " << seed << ": " << r.covariance_message;
    for (std::size_t j = 0; j < names.size(); ++j) {
      const ParameterEstimate& p = find(r, names[j]);
      z[j].push_back((p.estimate - truth_of(names[j], sc.plant, {})) / p.std_error);
    }
  }
  if (kCoverageSeeds < 20) return;  // the sanitizer pass: no statistics on 4 seeds
  std::vector<double> pooled;
  for (std::size_t j = 0; j < names.size(); ++j) {
    double mean = 0.0, ss = 0.0;
    for (double v : z[j]) mean += v / z[j].size();
    for (double v : z[j]) ss += (v - mean) * (v - mean);
    const double sd = std::sqrt(ss / (z[j].size() - 1));
    std::printf("  %-10s standardised error: mean %+.3f, sd %.3f\n", names[j].c_str(), mean, sd);
    EXPECT_GT(sd, 0.6) << names[j];
    EXPECT_LT(sd, 1.5) << names[j];
    pooled.insert(pooled.end(), z[j].begin(), z[j].end());
  }
  double ss = 0.0;
  for (double v : pooled) ss += v * v;
  const double rms = std::sqrt(ss / pooled.size());
  std::printf("  pooled RMS of standardised errors over %zu: %.3f\n", pooled.size(), rms);
  EXPECT_GT(rms, 0.75);
  EXPECT_LT(rms, 1.3);
}

void expect_same_result(const IdentifyResult& a, const IdentifyResult& b) {
  ASSERT_EQ(a.parameters.size(), b.parameters.size());
  for (std::size_t j = 0; j < a.parameters.size(); ++j) {
    const ParameterEstimate &pa = a.parameters[j], &pb = b.parameters[j];
    EXPECT_TRUE(same_bits(pa.estimate, pb.estimate))
        << pa.name << ": relative difference " << (pa.estimate - pb.estimate) / pa.estimate;
    EXPECT_TRUE(same_bits(pa.std_error, pb.std_error)) << pa.name;
    for (std::size_t k = 0; k < a.parameters.size(); ++k)
      EXPECT_TRUE(same_bits(a.correlation(j, k), b.correlation(j, k)));
  }
  EXPECT_TRUE(same_bits(a.final_cost, b.final_cost));
  EXPECT_EQ(a.iterations, b.iterations);
  for (int i = 0; i < 12; ++i)
    EXPECT_TRUE(same_bits(a.residual_rms[i], b.residual_rms[i])) << "residual_rms " << i;
}

TEST(Identify, SameBitsForOneAndTwoThreads) {
  Scenario sc = conical_scenario(5.0);
  sc.noise.enabled = true;
  const LogSink log = fly(sc);
  IdentifyOptions o = measured_options();
  o.fit = {"plant.mass", "plant.Ix", "plant.Iy", "plant.Iz", "d_z"};
  o.threads = 1;
  const IdentifyResult r1 = identify(log.meas, start_values(), o);
  for (int threads : {2, 3}) {
    o.threads = threads;
    expect_same_result(r1, identify(log.meas, start_values(), o));
  }
  IdentifyOptions t;
  t.threads = 1;
  const IdentifyResult t1 = identify(log.truth, start_values(), t);
  t.threads = 2;
  expect_same_result(t1, identify(log.truth, start_values(), t));
}

TEST(Identify, OptionsAreValidatedWithTheirNames) {
  const auto message = [](const IdentifyOptions& o) {
    std::string e;
    EXPECT_FALSE(o.IsValid(&e));
    return e;
  };
  IdentifyOptions o;
  EXPECT_TRUE(o.IsValid(nullptr));
  o.fit = {"plant.g"};
  EXPECT_NE(message(o).find("fit: unknown parameter \"plant.g\""), std::string::npos);
  o.fit = {"plant.Ix", "plant.Ix"};
  EXPECT_NE(message(o).find("named twice"), std::string::npos);
  o.fit = {};
  EXPECT_NE(message(o).find("fit"), std::string::npos);
  o = IdentifyOptions{};
  o.segment_steps = 0;
  EXPECT_NE(message(o).find("segment_steps"), std::string::npos);
  o = IdentifyOptions{};
  o.columns = LogColumns::kMeasured;
  o.segment_steps = 2;
  EXPECT_NE(message(o).find("segment_steps"), std::string::npos);
  o = IdentifyOptions{};
  o.threads = 0;
  EXPECT_NE(message(o).find("threads"), std::string::npos);
  o = IdentifyOptions{};
  o.position_noise_std_m = 0.0;
  EXPECT_NE(message(o).find("position_noise_std"), std::string::npos);
  o = IdentifyOptions{};
  o.attitude_noise_std_rad = std::nan("");
  EXPECT_NE(message(o).find("attitude_noise_std"), std::string::npos);
  o = IdentifyOptions{};
  o.true_state_scale = -1.0;
  EXPECT_NE(message(o).find("true_state_scale"), std::string::npos);
  o = IdentifyOptions{};
  o.min_reciprocal_condition_number = 1.0;
  EXPECT_NE(message(o).find("min_reciprocal_condition_number"), std::string::npos);
  EXPECT_EQ(log_columns_from_string("measured"), LogColumns::kMeasured);
  EXPECT_EQ(log_columns_from_string("true"), LogColumns::kTrue);
  EXPECT_FALSE(log_columns_from_string("meas").has_value());
}

TEST(Identify, RejectsALogShorterThanOneSegmentOrInvalid) {
  const LogSink log = fly(conical_scenario(0.3));  // 30 rows
  IdentifyOptions o;
  try {
    identify(log.truth, start_values(), o);
    FAIL() << "no exception";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("fewer than one segment"), std::string::npos) << e.what();
  }
  o.segment_steps = 10;
  FlightLog bad = log.truth;
  bad.t[5] += 0.001;
  EXPECT_THROW(identify(bad, start_values(), o), std::invalid_argument);
  bad = log.truth;
  bad.state[3][kVx] = std::nan("");
  EXPECT_THROW(identify(bad, start_values(), o), std::invalid_argument);
  o.columns = LogColumns::kMeasured;
  EXPECT_NO_THROW(identify(log.meas, start_values(), o));  // velocities are NaN there: unobserved
  EXPECT_THROW(identify(log.meas, start_values(), IdentifyOptions{}),
               std::invalid_argument);  // not in true mode
}

// Wall time of the 60 s, 100 Hz log (6000 rows) in both modes on 2 threads. Run by hand:
//   test_identify --gtest_also_run_disabled_tests --gtest_filter='*Speed*'
TEST(Identify, DISABLED_SpeedOfASixtySecondLog) {
  Scenario sc = conical_scenario(60.0);
  sc.noise.enabled = true;
  const LogSink log = fly(sc);
  for (LogColumns c : {LogColumns::kTrue, LogColumns::kMeasured}) {
    for (int threads : {1, 2}) {
      IdentifyOptions o = c == LogColumns::kTrue ? IdentifyOptions{} : measured_options();
      o.threads = threads;
      const auto t0 = std::chrono::steady_clock::now();
      const IdentifyResult r = identify(c == LogColumns::kTrue ? log.truth : log.meas, start_values(), o);
      const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
      std::printf("  %s columns, %d thread(s): %.2f s wall (Ceres %.2f s, %d iterations, %s)\n",
                  std::string(to_string(c)).c_str(), threads, wall, r.solver_seconds, r.iterations,
                  r.termination.c_str());
      for (const auto& p : r.parameters)
        std::printf("    %-10s %.6g +- %.3g (truth %.6g)\n", p.name.c_str(), p.estimate, p.std_error,
                    truth_of(p.name, sc.plant, {}));
      for (std::size_t at = r.full_report.find("Jacobian & residual"); at != std::string::npos;
           at = r.full_report.find("Jacobian & residual", at + 1))
        std::printf("    %s\n", r.full_report.substr(at, r.full_report.find('\n', at) - at).c_str());
    }
  }
}

// ---- Flight logs from CSV ------------------------------------------------------------------

class ScratchDir {
 public:
  ScratchDir() {
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    path_ = fs::temp_directory_path() /
            ("quadtune_test_identify_" + std::string(info->name()) + "_" + std::to_string(::getpid()));
    fs::remove_all(path_);
    fs::create_directories(path_);
  }
  ~ScratchDir() { fs::remove_all(path_); }
  const fs::path& path() const { return path_; }

 private:
  fs::path path_;
};

void write_file(const fs::path& p, const std::string& s) {
  std::ofstream out(p, std::ios::binary);
  out << s;
}

std::string config_error(const fs::path& file, const FlightLogReadOptions& o) {
  try {
    read_flight_log_csv(file, o);
  } catch (const ConfigError& e) {
    return e.what();
  }
  ADD_FAILURE() << "no ConfigError for " << file;
  return {};
}

TEST(FlightLogCsv, ReadsWhatSimulateWritesBitForBit) {
  ScratchDir dir;
  Scenario sc = conical_scenario(1.0);
  sc.noise.enabled = true;
  LogSink mem(sc.control_period_s, sc.integration_substeps);
  const fs::path csv = dir.path() / "timeseries.csv";
  {
    TimeseriesCsvSink file(csv);
    struct Both final : StepSink {
      StepSink* a;
      StepSink* b;
      void begin(std::span<const std::string> x) override { a->begin(x), b->begin(x); }
      void record(const StepRecord& r, std::span<const double> x) override {
        a->record(r, x), b->record(r, x);
      }
    } both;
    both.a = &mem;
    both.b = &file;
    simulate(sc, &both);
    file.commit();
  }
  for (LogColumns c : {LogColumns::kTrue, LogColumns::kMeasured}) {
    FlightLogReadOptions o;
    o.columns = c;
    o.min_rows = 51;
    const FlightLog log = read_flight_log_csv(csv, o);
    const FlightLog& want = c == LogColumns::kTrue ? mem.truth : mem.meas;
    ASSERT_EQ(log.rows(), want.rows());
    EXPECT_EQ(log.control_period_s, 0.01);
    EXPECT_EQ(log.integration_substeps, 4);
    for (std::size_t k = 0; k < log.rows(); ++k) {
      ASSERT_TRUE(same_bits(log.t[k], want.t[k])) << k;
      for (int i = 0; i < 12; ++i)
        ASSERT_TRUE(same_bits(log.state[k][i], want.state[k][i]) ||
                    (std::isnan(log.state[k][i]) && std::isnan(want.state[k][i])))
            << "row " << k << " component " << i;
      ASSERT_TRUE(same_bits(log.input[k].thrust_N, want.input[k].thrust_N));
      for (int a = 0; a < 3; ++a)
        ASSERT_TRUE(same_bits(log.input[k].torque_Nm[a], want.input[k].torque_Nm[a]));
    }
  }
}

// A small log in true columns plus an extra column, as text, to be broken by each test.
std::string small_csv(int rows, const std::string& eol = "\n") {
  std::string s =
      "t,x,y,z,vx,vy,vz,phi,theta,psi,p,q,r,x_meas,y_meas,z_meas,phi_meas,theta_meas,psi_meas,T,tau_phi,tau_"
      "theta,tau_psi,mass" +
      eol;
  for (int k = 0; k < rows; ++k) {
    s += std::to_string(k * 0.01);  // "0.000000", "0.010000", ...
    for (int i = 0; i < 18; ++i) s += "," + std::to_string(0.001 * (i + 1) * k);
    s += ",4.2,0.001,-0.002,0.0005,0.429" + eol;
  }
  return s;
}

// Replaces the first occurrence of `from` after the header's end... in line `line` (1-based).
std::string replace_in_line(std::string s, int line, const std::string& from, const std::string& to) {
  std::size_t at = 0;
  for (int l = 1; l < line; ++l) at = s.find('\n', at) + 1;
  const std::size_t p = s.find(from, at);
  s.replace(p, from.size(), to);
  return s;
}

TEST(FlightLogCsv, AcceptsCrlfAndAByteOrderMark) {
  ScratchDir dir;
  const fs::path p = dir.path() / "bom_crlf.csv";
  write_file(p, "\xEF\xBB\xBF" + small_csv(5, "\r\n") + "\r\n");
  FlightLogReadOptions o;
  const FlightLog log = read_flight_log_csv(p, o);
  ASSERT_EQ(log.rows(), 5u);
  EXPECT_DOUBLE_EQ(log.t[4], 0.04);
  EXPECT_DOUBLE_EQ(log.state[2][kR], 0.001 * 12 * 2);
  EXPECT_DOUBLE_EQ(log.input[3].torque_Nm[2], 0.0005);
  o.columns = LogColumns::kMeasured;
  const FlightLog m = read_flight_log_csv(p, o);
  EXPECT_DOUBLE_EQ(m.state[2][kX], 0.001 * 13 * 2);    // x_meas
  EXPECT_DOUBLE_EQ(m.state[2][kPsi], 0.001 * 18 * 2);  // psi_meas
  EXPECT_TRUE(std::isnan(m.state[2][kVx]));            // not observed
}

TEST(FlightLogCsv, RejectsEveryBadLogNamingFileLineAndColumn) {
  ScratchDir dir;
  FlightLogReadOptions o;
  int n = 0;
  // Writes `text`, reads it and checks the message holds every fragment.
  const auto check = [&](const std::string& text, std::vector<std::string> fragments,
                         FlightLogReadOptions opts) {
    const fs::path p = dir.path() / ("bad" + std::to_string(n++) + ".csv");
    write_file(p, text);
    const std::string msg = config_error(p, opts);
    fragments.insert(fragments.begin(), p.string() + ":");
    for (const auto& f : fragments)
      EXPECT_NE(msg.find(f), std::string::npos) << "'" << f << "' not in: " << msg;
  };
  const std::string good = small_csv(6);
  check(replace_in_line(good, 1, "tau_theta,", ""), {":1: tau_theta: found no such column"}, o);
  {
    FlightLogReadOptions m = o;
    m.columns = LogColumns::kMeasured;
    check(replace_in_line(good, 1, "psi_meas", "psi_mes"), {":1: psi_meas: found no such column"}, m);
    const fs::path p = dir.path() / "no_vx.csv";  // measured mode needs no true-state column
    write_file(p, replace_in_line(good, 1, ",vx,", ",vx_true,"));
    EXPECT_NO_THROW(read_flight_log_csv(p, m));
    EXPECT_NE(config_error(p, o).find(":1: vx: found no such column"), std::string::npos);
  }
  check(replace_in_line(good, 1, ",mass", ",phi"), {":1: phi: found the column twice"}, o);
  check(replace_in_line(good, 4, ",4.2,", ",4.2x,"), {":4: T: found \"4.2x\", expected a number"}, o);
  check(replace_in_line(good, 4, ",4.2,", ",,"), {":4: T: found an empty cell, expected a finite number"}, o);
  check(replace_in_line(good, 5, ",0.001,", ",nan,"),
        {":5: tau_phi: found \"nan\", expected a finite number"}, o);
  check(replace_in_line(good, 5, ",0.001,", ",-inf,"),
        {":5: tau_phi: found \"-inf\", expected a finite number"}, o);
  check(replace_in_line(good, 3, ",4.2,", ",1e999,"), {":3: T: found \"1e999\"", "finite"}, o);
  check(replace_in_line(good, 4, "0.020000,", "0.010000,"),
        {":4: t: found 0.01 after 0.01", "expected t increasing"}, o);
  check(replace_in_line(good, 4, "0.020000,", "0.005000,"),
        {":4: t: found 0.005 after 0.01", "expected t increasing"}, o);
  check(replace_in_line(good, 4, "0.020000,", "0.021000,"),
        {":4: t: found 0.021 after 0.01", "expected a step of the control period 0.01 s"}, o);
  check(replace_in_line(good, 3, ",0.429", ""), {":3: found 23 cells, expected 24"}, o);
  check(replace_in_line(good, 3, "0.010000", ""), {":3: t: found an empty cell"}, o);
  {
    FlightLogReadOptions shortlog = o;
    shortlog.min_rows = 51;
    check(good, {":7: found 6 data rows, expected at least 51"}, shortlog);
  }
  check("", {":1: found an empty file"}, o);
  check(good.substr(0, good.find('\n') + 1) + "\n" + good.substr(good.find('\n') + 1),
        {":2: found an empty line"}, o);
  // The control period is the experiment's: a 0.02 s log read as 0.01 s is an error.
  {
    FlightLogReadOptions h2 = o;
    h2.control_period_s = 0.02;
    check(good, {":3: t: found 0.01 after 0", "expected a step of the control period 0.02 s"}, h2);
  }
  // Not a regular file: a directory, a fifo, nothing.
  EXPECT_NE(config_error(dir.path(), o)
                .find(dir.path().string() + ": found a directory, expected a timeseries.csv flight log (a "
                                            "regular file of at most 256 MiB)"),
            std::string::npos);
  const fs::path fifo = dir.path() / "fifo.csv";
  ASSERT_EQ(::mkfifo(fifo.c_str(), 0600), 0);
  EXPECT_NE(config_error(fifo, o).find("found a FIFO, expected a timeseries.csv flight log"),
            std::string::npos);
  EXPECT_NE(config_error(dir.path() / "missing.csv", o).find("found no such file"), std::string::npos);
  // Options are checked.
  FlightLogReadOptions bad = o;
  bad.control_period_s = 0.0;
  EXPECT_THROW(read_flight_log_csv(dir.path() / "x.csv", bad), std::invalid_argument);
}

}  // namespace
}  // namespace quadtune

#include "sim/simulator.h"

#include <algorithm>
#include <cmath>
#include <sstream>
#include <stdexcept>

#include <omp.h>

#include "sim/rng.h"

namespace quadtune {

std::string_view to_string(ControllerKind k) {
  switch (k) {
    case ControllerKind::kPid: return "pid";
    case ControllerKind::kFuzzyPid: return "fuzzy_pid";
    case ControllerKind::kFel: return "fel";
  }
  return "?";
}

std::optional<ControllerKind> controller_kind_from_string(std::string_view s) {
  if (s == "pid") return ControllerKind::kPid;
  if (s == "fuzzy_pid") return ControllerKind::kFuzzyPid;
  if (s == "fel") return ControllerKind::kFel;
  return std::nullopt;
}

std::string_view to_string(RunStatus s) { return s == RunStatus::kOk ? "ok" : "diverged"; }

long Scenario::steps() const { return std::lround(duration_s / control_period_s); }  // IsValid bounds it

namespace {
bool fail(std::string* error, const std::string& msg) {
  if (error) *error = msg;
  return false;
}
std::string num(double v) {
  std::ostringstream o;
  o.precision(17);
  o << v;
  return o.str();
}
bool positive(double v) { return std::isfinite(v) && v > 0.0; }
}  // namespace

bool Scenario::IsValid(std::string* error) const {
  if (!positive(plant.mass)) return fail(error, "plant.mass must be finite and > 0 (kg), got " + num(plant.mass));
  if (!positive(plant.Ix)) return fail(error, "plant.Ix must be finite and > 0 (kg m^2), got " + num(plant.Ix));
  if (!positive(plant.Iy)) return fail(error, "plant.Iy must be finite and > 0 (kg m^2), got " + num(plant.Iy));
  if (!positive(plant.Iz)) return fail(error, "plant.Iz must be finite and > 0 (kg m^2), got " + num(plant.Iz));
  if (!positive(plant.g)) return fail(error, "plant.g must be finite and > 0 (m/s^2), got " + num(plant.g));
  if (!positive(control_period_s)) return fail(error, "control_period must be finite and > 0 (s), got " + num(control_period_s));
  if (!positive(duration_s)) return fail(error, "duration must be finite and > 0 (s), got " + num(duration_s));
  const double n_steps = duration_s / control_period_s;
  if (!(n_steps >= 0.5 && n_steps <= kMaxSteps))
    return fail(error, "duration / control_period must give between 1 and " + num(kMaxSteps) + " control steps, got duration " +
                           num(duration_s) + " s / control_period " + num(control_period_s) + " s = " + num(n_steps));
  if (integration_substeps < 1 || integration_substeps > 100000)
    return fail(error, "integration_substeps must be in [1, 100000], got " + std::to_string(integration_substeps));
  if (!initial_state.allFinite()) return fail(error, "initial_state must be finite");
  if (!trajectory) return fail(error, "trajectory is missing");
  for (const auto& d : disturbances) {
    if (!std::isfinite(d.amplitude) || !std::isfinite(d.omega1) || !std::isfinite(d.omega2) || !std::isfinite(d.phase))
      return fail(error, "disturbance amplitude, omega1, omega2 and phase must be finite");
    if (std::isnan(d.t_start) || std::isnan(d.t_end) || !(d.t_start < d.t_end))
      return fail(error, "disturbance window needs t_start < t_end, got " + num(d.t_start) + " .. " + num(d.t_end));
  }
  if (!(noise.position_std_m >= 0.0) || !std::isfinite(noise.position_std_m))
    return fail(error, "noise.position_std must be finite and >= 0 (m), got " + num(noise.position_std_m));
  if (!(noise.attitude_std_rad >= 0.0) || !std::isfinite(noise.attitude_std_rad))
    return fail(error, "noise.attitude_std must be finite and >= 0 (rad), got " + num(noise.attitude_std_rad));
  if (!(noise.velocity_std_mps >= 0.0) || !std::isfinite(noise.velocity_std_mps))
    return fail(error, "noise.velocity_std must be finite and >= 0 (m/s), got " + num(noise.velocity_std_mps));
  if (!std::isfinite(weight_change.time_s)) return fail(error, "weight_change.time must be finite (s), got " + num(weight_change.time_s));
  if (!positive(weight_change.factor)) return fail(error, "weight_change.factor must be finite and > 0, got " + num(weight_change.factor));
  if (!std::isfinite(limits.thrust_min_N) || limits.thrust_min_N < 0.0)
    return fail(error, "limits.thrust_min must be finite and >= 0 (N), got " + num(limits.thrust_min_N));
  if (!(limits.thrust_max_N > limits.thrust_min_N) || std::isnan(limits.thrust_max_N))
    return fail(error, "limits.thrust_max (" + num(limits.thrust_max_N) + " N) must be > limits.thrust_min (" +
                           num(limits.thrust_min_N) + " N)");
  for (int a = 0; a < 3; ++a)
    if (!(limits.torque_max_Nm[a] > 0.0))
      return fail(error, "limits.torque_max must be > 0 on every axis (N m), got " + num(limits.torque_max_Nm[a]));
  if (!(limits.tilt_max_rad > 0.0 && limits.tilt_max_rad <= 1.5707963267948966))
    return fail(error, "limits.tilt_max must be in (0, pi/2] (rad), got " + num(limits.tilt_max_rad));
  if (!(divergence.max_tilt_rad > 0.0 && divergence.max_tilt_rad < 1.5707963267948966))
    return fail(error, "divergence.max_tilt must be in (0, pi/2) (rad), got " + num(divergence.max_tilt_rad));
  if (!positive(divergence.max_position_error_m))
    return fail(error, "divergence.max_position_error must be > 0 (m), got " + num(divergence.max_position_error_m));
  std::string sub;
  if (!position_gains.IsValid(&sub)) return fail(error, "position_controller." + sub);
  if (!validate(controller.pid, &sub)) return fail(error, "attitude.pid." + sub);
  // Every controller's options are checked whichever is selected: --controller may switch later.
  if (!controller.fuzzy.IsValid(&sub)) return fail(error, sub);
  if (!controller.fel.IsValid(&sub)) return fail(error, sub);
  return true;
}

namespace {

// A reference sample and the feed-forward attitude that goes with it (for the FEL look-ahead).
struct RefSample {
  ReferencePoint ref;
  double phi_ff = 0.0, theta_ff = 0.0;
};

// The feed-forward attitude is only needed by controllers that look the reference ahead (FEL).
RefSample sample(const Trajectory& traj, double t, double g, bool with_feedforward) {
  RefSample s;
  s.ref = traj.at(t);
  if (with_feedforward) feedforward_attitude(s.ref, g, s.phi_ff, s.theta_ff);
  return s;
}

bool clip(double& v, double lo, double hi) {
  if (v < lo) { v = lo; return true; }
  if (v > hi) { v = hi; return true; }
  return false;
}

}  // namespace

RunResult simulate(const Scenario& sc, StepSink* sink) {
  std::string err;
  if (!sc.IsValid(&err)) throw std::invalid_argument(err);

  const double h = sc.control_period_s;
  const long N = sc.steps();
  const PlantParams& P = sc.plant;
  const Trajectory& traj = *sc.trajectory;

  // Per-run state: the controller (integrators, network), the random streams.
  std::unique_ptr<AttitudeController> ctrl;
  FelAttitude* fel = nullptr;
  switch (sc.controller.kind) {
    case ControllerKind::kPid: ctrl = std::make_unique<PidAttitude>(sc.controller.pid, h); break;
    case ControllerKind::kFuzzyPid: ctrl = std::make_unique<FuzzyPidAttitude>(sc.controller.fuzzy, h); break;
    case ControllerKind::kFel: {
      Rng init = Rng::for_stream(sc.seed, "fel_init");
      auto f = std::make_unique<FelAttitude>(sc.controller.fel, sc.controller.pid, h, init);
      if (sc.controller.fel_initial_weights) f->set_weights(*sc.controller.fel_initial_weights);
      fel = f.get();
      ctrl = std::move(f);
      break;
    }
  }
  Rng noise = Rng::for_stream(sc.seed, "measurement_noise");
  Rng vnoise = Rng::for_stream(sc.seed, "velocity_noise");

  const std::vector<std::string> extra_names = ctrl->extra_column_names();
  std::vector<double> extra(extra_names.size());
  if (sink) sink->begin(extra_names);

  RunResult res;
  MetricsAccumulator acc;
  StateVector s = sc.initial_state;
  StepRecord row;
  // References at t_k, t_{k+1}, t_{k+2} (eq. 29 looks two control steps ahead).
  const bool ff = sc.controller.kind == ControllerKind::kFel;
  RefSample ring[3] = {sample(traj, 0.0, P.g, ff), sample(traj, h, P.g, ff), sample(traj, 2.0 * h, P.g, ff)};
  const auto& L = sc.limits;
  const double pos_std = sc.noise.position_std_m, att_std = sc.noise.attitude_std_rad,
               vel_std = sc.noise.velocity_std_mps;
  const std::vector<DisturbanceTerm> none;
  const std::vector<DisturbanceTerm>& dist = sc.disturbances_enabled ? sc.disturbances : none;

  for (long k = 0; k < N; ++k) {
    const double t = static_cast<double>(k) * h;
    const RefSample& r0 = ring[0];

    // 1. measurement (true + noise). With noise on, the six draws happen in a fixed order every
    // step whatever the standard deviations, so setting one of them to 0 never shifts the others.
    std::array<double, 6> meas;
    for (int i = 0; i < 3; ++i) meas[i] = s[kX + i];
    for (int i = 0; i < 3; ++i) meas[3 + i] = s[kPhi + i];
    Eigen::Vector3d v_meas(s[kVx], s[kVy], s[kVz]);
    if (sc.noise.enabled) {
      for (int i = 0; i < 3; ++i) meas[i] += pos_std * noise.normal();
      for (int i = 0; i < 3; ++i) meas[3 + i] += att_std * noise.normal();
      if (vel_std > 0.0)  // its own stream: drawing it or not shifts nothing else
        for (int i = 0; i < 3; ++i) v_meas[i] += vel_std * vnoise.normal();
    }

    // 2. position controller, tilt limit, thrust saturation.
    const PositionCommand pc = backstepping(P.mass, P.g, sc.position_gains, r0.ref,
                                            Eigen::Vector3d(meas[0], meas[1], meas[2]), v_meas, meas[3], meas[4]);
    double phi_ref = pc.phi_ref, theta_ref = pc.theta_ref;
    const bool tilt1 = clip(phi_ref, -L.tilt_max_rad, L.tilt_max_rad);
    const bool tilt2 = clip(theta_ref, -L.tilt_max_rad, L.tilt_max_rad);
    res.saturation.tilt += (tilt1 || tilt2);

    // 3. attitude controller. The look-ahead of phi_ref and theta_ref (not known in advance: the
    // position loop computes them from measurements) is today's value shifted by the change of the
    // feed-forward attitude; for psi it is the trajectory's own psi_ref(t_k + j h).
    AttitudeInput ai;
    ai.t = t;
    ai.ref = {phi_ref, theta_ref, r0.ref.psi};
    ai.ref_ahead1 = {phi_ref + ring[1].phi_ff - r0.phi_ff, theta_ref + ring[1].theta_ff - r0.theta_ff, ring[1].ref.psi};
    ai.ref_ahead2 = {phi_ref + ring[2].phi_ff - r0.phi_ff, theta_ref + ring[2].theta_ff - r0.theta_ff, ring[2].ref.psi};
    ai.meas = {meas[3], meas[4], meas[5]};
    const AttitudeOutput ao = ctrl->update(ai);

    ControlInput cmd;
    cmd.thrust_N = pc.thrust_N;
    for (int a = 0; a < 3; ++a) cmd.torque_Nm[a] = ao.u_fb[a] + ao.u_nn[a];  // eq. (39)
    ControlInput u = cmd;
    res.saturation.thrust += clip(u.thrust_N, L.thrust_min_N, L.thrust_max_N);
    for (int a = 0; a < 3; ++a) res.saturation.torque[a] += clip(u.torque_Nm[a], -L.torque_max_Nm[a], L.torque_max_Nm[a]);

    PlantForcing f;
    f.mass_kg = P.mass * ((sc.weight_change.enabled && t >= sc.weight_change.time_s) ? sc.weight_change.factor : 1.0);
    // Sampled at the middle of the period: a window (a, b) of eq. (43)-(47) whose ends lie on the
    // control grid then acts over exactly [a, b).
    const DisturbanceValue dv = evaluate_disturbances(dist, t + 0.5 * h);
    f.d_z = dv.d_z;
    f.d_torque_Nm = dv.d_torque;

    // 4. log row k and accumulate the metrics (e = reference - true state).
    const std::array<double, kNumChannels> e = {r0.ref.pos.x() - s[kX], r0.ref.pos.y() - s[kY], r0.ref.pos.z() - s[kZ],
                                                phi_ref - s[kPhi], theta_ref - s[kTheta], r0.ref.psi - s[kPsi]};
    const std::array<double, kNumChannels> ua = {0.0, 0.0, u.thrust_N, u.torque_Nm[0], u.torque_Nm[1], u.torque_Nm[2]};
    acc.add(t, e, ua);
    if (sink) {
      row.t = t;
      row.state = s;
      row.ref = r0.ref;
      row.phi_ref = phi_ref;
      row.theta_ref = theta_ref;
      row.phi_ref_cmd = pc.phi_ref;
      row.theta_ref_cmd = pc.theta_ref;
      row.meas = meas;
      row.applied = u;
      row.commanded = cmd;
      row.attitude = ao;
      row.mass = f.mass_kg;
      row.disturbance = dv;
      ctrl->extra_values(extra);
      sink->record(row, extra);
    }
    res.rows = k + 1;

    // 5. integrate over [t_k, t_k + h).
    const bool finite_cmd = std::isfinite(u.thrust_N) && std::isfinite(u.torque_Nm[0]) &&
                            std::isfinite(u.torque_Nm[1]) && std::isfinite(u.torque_Nm[2]);
    if (!finite_cmd) {
      res.status = RunStatus::kDiverged;
      res.reason = "non-finite command at t=" + num(t) + " s";
      res.t_end = t;
      break;
    }
    integrate_period(P, u, f, h, sc.integration_substeps, s);
    ring[0] = ring[1];
    ring[1] = ring[2];
    ring[2] = sample(traj, static_cast<double>(k + 3) * h, P.g, ff);

    // 6. divergence check at t_{k+1}.
    const double t1 = static_cast<double>(k + 1) * h;
    res.t_end = t1;
    if (!s.allFinite()) {
      res.status = RunStatus::kDiverged;
      res.reason = "non-finite state at t=" + num(t1) + " s";
      break;
    }
    const double tilt = std::max(std::abs(s[kPhi]), std::abs(s[kTheta]));
    if (tilt > sc.divergence.max_tilt_rad) {
      res.status = RunStatus::kDiverged;
      res.reason = "tilt " + num(tilt) + " rad beyond divergence.max_tilt " + num(sc.divergence.max_tilt_rad) + " rad at t=" + num(t1) + " s";
      break;
    }
    const double perr = (ring[0].ref.pos - s.head<3>()).norm();
    if (perr > sc.divergence.max_position_error_m) {
      res.status = RunStatus::kDiverged;
      res.reason = "position error " + num(perr) + " m beyond divergence.max_position_error " +
                   num(sc.divergence.max_position_error_m) + " m at t=" + num(t1) + " s";
      break;
    }
  }
  res.metrics = acc.finish(h);
  res.final_state = s;
  if (fel) res.fel_final_weights = fel->weights();
  return res;
}

std::vector<RunResult> simulate_batch(std::span<const Scenario> scenarios, int threads) {
  // Validate first: an exception must not escape an OpenMP region.
  for (std::size_t i = 0; i < scenarios.size(); ++i) {
    std::string err;
    if (!scenarios[i].IsValid(&err)) throw std::invalid_argument("scenario " + std::to_string(i) + ": " + err);
  }
  std::vector<RunResult> out(scenarios.size());
  const long n = static_cast<long>(scenarios.size());
  // Each iteration writes only its own slot: the output does not depend on the schedule.
#pragma omp parallel for schedule(dynamic, 1) num_threads(threads > 0 ? threads : omp_get_max_threads())
  for (long i = 0; i < n; ++i) out[i] = simulate(scenarios[i]);
  return out;
}

}  // namespace quadtune

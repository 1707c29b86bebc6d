#include "sim/simulator.h"

#include <algorithm>
#include <cmath>
#include <sstream>
#include <stdexcept>

#include <omp.h>

#include "sim/keys.h"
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
}  // namespace

bool Scenario::IsValid(std::string* error) const {
  // Each key against its declared range (sim/keys.cpp), then what relates keys to each other.
  if (!keys_are_valid(*this, error)) return false;
  const double n_steps = duration_s / control_period_s;
  if (!(n_steps >= 0.5 && n_steps <= kMaxSteps))
    return fail(error, "experiment.duration / experiment.control_period must give between 1 and " +
                           number_text(kMaxSteps) + " control steps, found " + number_text(duration_s) +
                           " s / " + number_text(control_period_s) + " s = " + number_text(n_steps));
  if (!trajectory) return fail(error, "trajectory is missing");
  for (const auto& d : disturbances) {
    if (!std::isfinite(d.amplitude) || !std::isfinite(d.omega1) || !std::isfinite(d.omega2) ||
        !std::isfinite(d.phase))
      return fail(error, "disturbance amplitude, omega1, omega2 and phase must be finite");
    if (std::isnan(d.t_start) || std::isnan(d.t_end) || !(d.t_start < d.t_end))
      return fail(error, "disturbance window needs t_start < t_end, found " + number_text(d.t_start) +
                             " .. " + number_text(d.t_end));
  }
  if (!(limits.thrust_max_N > limits.thrust_min_N))
    return fail(error, "limits.thrust_max: expected > limits.thrust_min (" +
                           number_text(limits.thrust_min_N) + " N), found " +
                           number_text(limits.thrust_max_N) + " N");
  // The components' own checks (their relations, e.g. fuzzy kp_max > kp_min). Every controller's
  // options are checked whichever is selected: --controller may switch later.
  std::string sub;
  if (!position_gains.IsValid(&sub)) return fail(error, "position_controller." + sub);
  if (!validate(controller.pid, &sub)) return fail(error, "attitude.pid." + sub);
  if (!controller.fuzzy.IsValid(&sub)) return fail(error, "attitude." + sub);
  if (!controller.fel.IsValid(&sub)) return fail(error, "attitude." + sub);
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
  if (v < lo) {
    v = lo;
    return true;
  }
  if (v > hi) {
    v = hi;
    return true;
  }
  return false;
}

}  // namespace

namespace {

// The run's own attitude controller (integrators, network): never shared between runs.
std::unique_ptr<AttitudeController> make_controller(const Scenario& sc) {
  const double h = sc.control_period_s;
  switch (sc.controller.kind) {
    case ControllerKind::kPid:
      return std::make_unique<PidAttitude>(sc.controller.pid, h, sc.controller.derivative);
    case ControllerKind::kFuzzyPid:
      return std::make_unique<FuzzyPidAttitude>(sc.controller.fuzzy, h, sc.controller.derivative);
    case ControllerKind::kFel: {
      Rng init = Rng::for_stream(sc.seed, kStreamFelInit);
      // Normalised command units: u_max = the torque limit of each axis (sim/fel.h).
      auto f = std::make_unique<FelAttitude>(sc.controller.fel, sc.controller.pid, h, init,
                                             sc.limits.torque_max_Nm, sc.controller.derivative);
      if (sc.controller.fel_initial_weights) f->set_weights(*sc.controller.fel_initial_weights);
      return f;
    }
  }
  throw std::invalid_argument("unknown controller kind");
}

// Step 1: what the controller sees. With noise on, the six position/attitude draws happen in a
// fixed order every step whatever the standard deviations, so setting one of them to 0 never
// shifts the others; velocity noise has its own stream, so drawing it or not shifts nothing else.
// The gyro's rates have their own stream too ("rate_noise"), drawn only when rate_std > 0.
struct Measurement {
  std::array<double, 6> pose{};  // x y z phi theta psi
  Eigen::Vector3d velocity = Eigen::Vector3d::Zero();
  std::array<double, 3> rates{};  // p q r (rad/s), body frame
};
Measurement measure(const StateVector& s, const NoiseOptions& n, Rng& noise, Rng& vnoise, Rng& rnoise) {
  Measurement m;
  for (int i = 0; i < 3; ++i) m.pose[i] = s[kX + i];
  for (int i = 0; i < 3; ++i) m.pose[3 + i] = s[kPhi + i];
  m.velocity = {s[kVx], s[kVy], s[kVz]};
  for (int i = 0; i < 3; ++i) m.rates[i] = s[kP + i];
  if (!n.enabled) return m;
  for (int i = 0; i < 3; ++i) m.pose[i] += n.position_std_m * noise.normal();
  for (int i = 0; i < 3; ++i) m.pose[3 + i] += n.attitude_std_rad * noise.normal();
  if (n.velocity_std_mps > 0.0)
    for (int i = 0; i < 3; ++i) m.velocity[i] += n.velocity_std_mps * vnoise.normal();
  if (n.rate_std_radps > 0.0)
    for (int i = 0; i < 3; ++i) m.rates[i] += n.rate_std_radps * rnoise.normal();
  return m;
}

// Euler rates from body rates, eq. (3), at the measured angles phi, theta (what the vehicle knows).
Axes euler_rates(double phi, double theta, const std::array<double, 3>& pqr) {
  const double sphi = std::sin(phi), cphi = std::cos(phi), cth = std::cos(theta), tth = std::tan(theta);
  return {pqr[0] + sphi * tth * pqr[1] + cphi * tth * pqr[2], cphi * pqr[1] - sphi * pqr[2],
          (sphi * pqr[1] + cphi * pqr[2]) / cth};
}

// The actuator delay and first-order lag (sim/simulator.h), one per run.
class Actuators {
 public:
  explicit Actuators(const ActuatorDynamics& d, double h)
      : delay_(d.delay_steps), buf_(static_cast<std::size_t>(d.delay_steps) + 1) {
    for (int i = 0; i < 4; ++i)
      a_[i] = d.time_constant_s[i] > 0.0 ? -std::expm1(-h / d.time_constant_s[i]) : 1.0;
  }
  // u_act[k] from the saturated command of step k.
  ControlInput step(const ControlInput& sat) {
    if (k_ == 0) {  // u_act[-1] and the commands before t = 0: the first saturated command
      std::fill(buf_.begin(), buf_.end(), sat);
      act_ = sat;
    }
    buf_[static_cast<std::size_t>(k_ % static_cast<long>(buf_.size()))] = sat;
    ++k_;
    // The command of step k - delay sits in the slot after the newest (mod delay + 1).
    const ControlInput& target =
        delay_ == 0 ? sat : buf_[static_cast<std::size_t>(k_ % static_cast<long>(buf_.size()))];
    act_.thrust_N = lag(act_.thrust_N, target.thrust_N, a_[0]);
    for (int i = 0; i < 3; ++i) act_.torque_Nm[i] = lag(act_.torque_Nm[i], target.torque_Nm[i], a_[1 + i]);
    return act_;
  }

 private:
  // a = 1 is exactly the target (no lag: today's bits).
  static double lag(double prev, double target, double a) {
    return a == 1.0 ? target : prev + a * (target - prev);
  }
  int delay_;
  std::array<double, 4> a_{};
  std::vector<ControlInput> buf_;  // the last delay + 1 saturated commands, ring
  ControlInput act_{};
  long k_ = 0;
};

// |cos(theta)| below this is the singularity of eq. (3) (tan(theta) and 1/cos(theta)): within
// 1e-6 rad of +-pi/2. Only a start state or divergence.max_tilt within 1e-6 of pi/2 reaches it.
constexpr double kSingularCos = 1e-6;

// The components of a state that are not finite ("theta, q").
std::string non_finite_components(const StateVector& s) {
  std::string out;
  for (int i = 0; i < 12; ++i)
    if (!std::isfinite(s[i])) out += (out.empty() ? "" : ", ") + std::string(kStateNames[i]);
  return out;
}

// Why a state cannot be flown at all: not finite, or at the singularity of eq. (3); "" otherwise.
std::string unflyable(const StateVector& s, const std::string& at) {
  if (!s.allFinite()) return "non-finite state (" + non_finite_components(s) + ")" + at;
  const double c = std::cos(s[kTheta]);
  if (std::abs(c) < kSingularCos)
    return "singular attitude: theta " + number_text(s[kTheta]) + " rad, cos(theta) " + number_text(c) +
           " (eq. 3 divides by cos(theta))" + at;
  return "";
}

// Step 2's faults: eq. (22) or eq. (27)-(28) gave a non-finite value (an overflowing gain, a
// non-finite measurement); "" otherwise.
std::string position_fault(const PositionCommand& pc, double phi_meas, double theta_meas,
                           const std::string& at) {
  if (!std::isfinite(pc.thrust_N))
    return "non-finite thrust T = " + number_text(pc.thrust_N) +
           " from eq. (22) (cos(phi) cos(theta) = " + number_text(std::cos(phi_meas) * std::cos(theta_meas)) +
           ")" + at;
  if (!std::isfinite(pc.phi_ref) || !std::isfinite(pc.theta_ref))
    return "non-finite attitude reference phi_ref = " + number_text(pc.phi_ref) +
           ", theta_ref = " + number_text(pc.theta_ref) + " from eq. (27)-(28) (U_x = " + number_text(pc.Ux) +
           ", U_y = " + number_text(pc.Uy) + ")" + at;
  return "";
}

// Step 3's fault: a non-finite command (before saturation, which would hide an infinite one).
std::string command_fault(const ControlInput& cmd, const std::string& at) {
  static constexpr const char* names[3] = {"tau_phi", "tau_theta", "tau_psi"};
  for (int a = 0; a < 3; ++a)
    if (!std::isfinite(cmd.torque_Nm[a]))
      return "non-finite command " + std::string(names[a]) + " = " + number_text(cmd.torque_Nm[a]) + at;
  return "";
}

bool finite(const ReferencePoint& r) {
  return r.pos.allFinite() && r.vel.allFinite() && r.acc.allFinite() && std::isfinite(r.psi);
}

// Step 6: why the state at t1 ends the run, or "" when it does not.
// Called every control step: the checks are plain comparisons, and a message (with its number
// formatting) is built only for a run that ends here.
std::string divergence_reason(const StateVector& s, const ReferencePoint& ref, const DivergenceBounds& d,
                              double t1) {
  const auto at = [t1] { return " at t=" + number_text(t1) + " s"; };
  if (!s.allFinite()) return "non-finite state (" + non_finite_components(s) + ")" + at();
  const double tilt = std::max(std::abs(s[kPhi]), std::abs(s[kTheta]));
  if (tilt > d.max_tilt_rad)
    return "tilt " + number_text(tilt) + " rad beyond divergence.max_tilt " + number_text(d.max_tilt_rad) +
           " rad" + at();
  // |cos(theta)| >= cos(1.5) = 0.07 for |theta| <= 1.5: the cosine only where it can be singular.
  if (std::abs(s[kTheta]) > 1.5 && std::abs(std::cos(s[kTheta])) < kSingularCos) return unflyable(s, at());
  const double perr = (ref.pos - s.head<3>()).norm();
  if (perr > d.max_position_error_m)
    return "position error " + number_text(perr) + " m beyond divergence.max_position_error " +
           number_text(d.max_position_error_m) + " m" + at();
  const double yerr = std::abs(ref.psi - s[kPsi]);
  if (yerr > d.max_yaw_error_rad)
    return "yaw error " + number_text(yerr) + " rad beyond divergence.max_yaw_error " +
           number_text(d.max_yaw_error_rad) + " rad" + at();
  if (s[kZ] < d.min_altitude_m)
    return "altitude z = " + number_text(s[kZ]) + " m below divergence.min_altitude " +
           number_text(d.min_altitude_m) + " m (the ground)" + at();
  return "";
}

// The random streams of the measurements (sim/rng.h), one per kind so that none shifts another.
struct NoiseStreams {
  Rng pose, velocity, rate;
  explicit NoiseStreams(std::uint64_t seed)
      : pose(Rng::for_stream(seed, kStreamMeasurementNoise)),
        velocity(Rng::for_stream(seed, kStreamVelocityNoise)),
        rate(Rng::for_stream(seed, kStreamRateNoise)) {}
};

// What one control period computes before the plant moves: steps 1-3 of the loop in simulate().
struct PeriodValues {
  Measurement meas;
  PositionCommand pc;                     // eq. (22)-(28), before the tilt limit
  double phi_ref = 0.0, theta_ref = 0.0;  // after the tilt limit
  AttitudeOutput ao;                      // u_fb, u_nn
  ControlInput cmd;                       // commanded (eq. 39), before saturation
  ControlInput u;                         // u_act: what acts on the plant (saturated, delayed, lagged)
  std::array<bool, 4> clipped{};          // T, tau_phi, tau_theta, tau_psi clipped (counted in `sat`)
  bool tilt_clipped = false;              // phi_ref or theta_ref clipped by the tilt limit
  PlantForcing forcing;                   // mass and disturbances over [t, t + h)
  DisturbanceValue dv;
};

// Step 3's input. The look-ahead of phi_ref and theta_ref (not known in advance: the position
// loop computes them from measurements) is today's value shifted by the change of the
// feed-forward attitude; for psi it is the trajectory's own psi_ref(t_k + j h).
AttitudeInput attitude_input(double t, double phi_ref, double theta_ref, const RefSample (&ring)[3],
                             const Measurement& meas, DerivativeSource derivative) {
  const RefSample& now = ring[0];
  AttitudeInput ai;
  ai.t = t;
  ai.ref = {phi_ref, theta_ref, now.ref.psi};
  ai.ref_ahead1 = {phi_ref + ring[1].phi_ff - now.phi_ff, theta_ref + ring[1].theta_ff - now.theta_ff,
                   ring[1].ref.psi};
  ai.ref_ahead2 = {phi_ref + ring[2].phi_ff - now.phi_ff, theta_ref + ring[2].theta_ff - now.theta_ff,
                   ring[2].ref.psi};
  ai.meas = {meas.pose[3], meas.pose[4], meas.pose[5]};
  if (derivative == DerivativeSource::kGyro)
    ai.euler_rate_meas = euler_rates(meas.pose[3], meas.pose[4], meas.rates);
  return ai;
}

// Steps 1-3 at t_k: measurement, position controller (eq. 22-28) with the tilt limit, attitude
// controller, saturation (counted in `sat`) and the actuators; then the forcing of the period.
PeriodValues control_period(const Scenario& sc, double t, const StateVector& state,
                            const RefSample (&ring)[3], NoiseStreams& rng, AttitudeController& ctrl,
                            Actuators& actuators, const std::vector<DisturbanceTerm>& dist,
                            SaturationCounts& sat) {
  const PlantParams& plant = sc.plant;
  const ActuatorLimits& limits = sc.limits;
  const double h = sc.control_period_s;
  PeriodValues v;
  v.meas = measure(state, sc.noise, rng.pose, rng.velocity, rng.rate);      // 1.
  v.pc = backstepping(plant.mass, plant.g, sc.position_gains, ring[0].ref,  // 2.
                      Eigen::Vector3d(v.meas.pose[0], v.meas.pose[1], v.meas.pose[2]), v.meas.velocity,
                      v.meas.pose[3], v.meas.pose[4]);
  v.phi_ref = v.pc.phi_ref;
  v.theta_ref = v.pc.theta_ref;
  const bool tilt_phi = clip(v.phi_ref, -limits.tilt_max_rad, limits.tilt_max_rad);
  const bool tilt_theta = clip(v.theta_ref, -limits.tilt_max_rad, limits.tilt_max_rad);
  v.tilt_clipped = tilt_phi || tilt_theta;
  sat.tilt += v.tilt_clipped;

  v.ao = ctrl.update(
      attitude_input(t, v.phi_ref, v.theta_ref, ring, v.meas, sc.controller.derivative.source));  // 3.
  v.cmd.thrust_N = v.pc.thrust_N;
  for (int a = 0; a < 3; ++a) v.cmd.torque_Nm[a] = v.ao.u_fb[a] + v.ao.u_nn[a];  // eq. (39)
  ControlInput clipped = v.cmd;
  v.clipped[0] = clip(clipped.thrust_N, limits.thrust_min_N, limits.thrust_max_N);
  sat.thrust += v.clipped[0];
  for (int a = 0; a < 3; ++a) {
    v.clipped[1 + a] = clip(clipped.torque_Nm[a], -limits.torque_max_Nm[a], limits.torque_max_Nm[a]);
    sat.torque[a] += v.clipped[1 + a];
  }
  v.u = actuators.step(clipped);

  const bool changed = sc.weight_change.enabled && t >= sc.weight_change.time_s;
  v.forcing.mass_kg = plant.mass * sc.true_mass_factor * (changed ? sc.weight_change.factor : 1.0);
  // Sampled at the middle of the period: a window (a, b) of eq. (43)-(47) whose ends lie on the
  // control grid then acts over exactly [a, b).
  v.dv = evaluate_disturbances(dist, t + 0.5 * h);
  v.forcing.d_z = v.dv.d_z;
  v.forcing.d_torque_Nm = v.dv.d_torque;
  return v;
}

// Step 4's row for the sink: the true state at t_k, before the command acts.
void record_period(StepSink& sink, double t, const StateVector& state, const RefSample& now,
                   const PeriodValues& v, const AttitudeController& ctrl, StepRecord& row,
                   std::vector<double>& extra) {
  row.t = t;
  row.state = state;
  row.ref = now.ref;
  row.phi_ref = v.phi_ref;
  row.theta_ref = v.theta_ref;
  row.phi_ref_cmd = v.pc.phi_ref;
  row.theta_ref_cmd = v.pc.theta_ref;
  row.meas = v.meas.pose;
  row.rates_meas = v.meas.rates;
  row.applied = v.u;
  row.commanded = v.cmd;
  row.attitude = v.ao;
  row.mass = v.forcing.mass_kg;
  row.disturbance = v.dv;
  ctrl.extra_values(extra);
  sink.record(row, extra);
}

// Step 4's row for the requirement metrics (sim/requirements.h).
RequirementSample requirement_sample(double t, const std::array<double, kNumChannels>& e,
                                     const ReferencePoint& ref, const PeriodValues& v,
                                     const StateVector& state) {
  RequirementSample rs;
  rs.t = t;
  rs.e = e;
  rs.ref = {ref.pos.x(), ref.pos.y(), ref.pos.z(), v.phi_ref, v.theta_ref, ref.psi};
  rs.phi = state[kPhi];
  rs.theta = state[kTheta];
  rs.z = state[kZ];
  rs.clipped = v.clipped;
  rs.tilt_clipped = v.tilt_clipped;
  return rs;
}

// Step 5's check: why the command of the period cannot be flown (non-finite), or "".
std::string lost_command(const PeriodValues& v, double t) {
  const ControlInput& cmd = v.cmd;
  if (std::isfinite(v.pc.thrust_N) && std::isfinite(v.pc.phi_ref) && std::isfinite(v.pc.theta_ref) &&
      std::isfinite(cmd.torque_Nm[0]) && std::isfinite(cmd.torque_Nm[1]) && std::isfinite(cmd.torque_Nm[2]))
    return "";
  const std::string at = " at t=" + number_text(t) + " s";
  const std::string reason = position_fault(v.pc, v.meas.pose[3], v.meas.pose[4], at);
  return reason.empty() ? command_fault(cmd, at) : reason;
}

}  // namespace

RunResult simulate(const Scenario& sc, StepSink* sink) {
  std::string err;
  if (!sc.IsValid(&err)) throw std::invalid_argument(err);

  const double h = sc.control_period_s;
  const long n_steps = sc.steps();
  const PlantParams& plant = sc.plant;
  const Trajectory& traj = *sc.trajectory;

  // Per-run state: the controller, the random streams, the metric sums.
  const std::unique_ptr<AttitudeController> ctrl = make_controller(sc);
  NoiseStreams rng(sc.seed);
  Actuators actuators(sc.actuators, h);
  const std::vector<std::string> extra_names = ctrl->extra_column_names();
  std::vector<double> extra(extra_names.size());
  if (sink) sink->begin(extra_names);

  RunResult res;
  MetricsAccumulator acc;
  RequirementAccumulator req(traj.step_time());
  StateVector state = sc.initial_state;
  StepRecord row;
  // References at t_k, t_{k+1}, t_{k+2} (eq. 29 looks two control steps ahead).
  const bool lookahead = sc.controller.kind == ControllerKind::kFel;
  RefSample ring[3] = {sample(traj, 0.0, plant.g, lookahead), sample(traj, h, plant.g, lookahead),
                       sample(traj, 2.0 * h, plant.g, lookahead)};
  const std::vector<DisturbanceTerm> dist =
      sc.disturbances_enabled ? acting_disturbances(sc.disturbances, plant, sc.disturbance_angular_unit)
                              : std::vector<DisturbanceTerm>{};

  // Numerical faults end the run as diverged, with the reason and the time, like any divergence: a
  // start that cannot be flown, a non-finite reference, eq. (22)/(27)-(28) or the command overflowing.
  std::string fault = unflyable(state, " at t=0 s (the initial state)");
  const long n_fly = fault.empty() ? n_steps : 0;
  for (long k = 0; k < n_fly; ++k) {
    const double t = static_cast<double>(k) * h;
    const RefSample& now = ring[0];
    if (!finite(now.ref)) {
      fault = "non-finite reference at t=" + number_text(t) + " s";
      res.t_end = t;
      break;
    }
    const PeriodValues v =
        control_period(sc, t, state, ring, rng, *ctrl, actuators, dist, res.saturation);  // 1.-3.

    // 4. log row k and accumulate the metrics (e = reference - true state).
    const std::array<double, kNumChannels> e = {now.ref.pos.x() - state[kX], now.ref.pos.y() - state[kY],
                                                now.ref.pos.z() - state[kZ], v.phi_ref - state[kPhi],
                                                v.theta_ref - state[kTheta], now.ref.psi - state[kPsi]};
    const std::array<double, kNumChannels> effort = {
        0.0, 0.0, v.u.thrust_N, v.u.torque_Nm[0], v.u.torque_Nm[1], v.u.torque_Nm[2]};
    acc.add(t, e, effort);
    req.add(requirement_sample(t, e, now.ref, v, state));
    if (sink) record_period(*sink, t, state, now, v, *ctrl, row, extra);
    res.rows = k + 1;

    // 5. integrate over [t_k, t_k + h), unless the command itself is already lost.
    std::string reason = lost_command(v, t);
    if (!reason.empty()) {
      res.t_end = t;
    } else {
      integrate_period(plant, v.u, v.forcing, h, sc.integration_substeps, state);
      ring[0] = ring[1];
      ring[1] = ring[2];
      ring[2] = sample(traj, static_cast<double>(k + 3) * h, plant.g, lookahead);
      // 6. divergence check at t_{k+1}.
      res.t_end = static_cast<double>(k + 1) * h;
      reason = divergence_reason(state, ring[0].ref, sc.divergence, res.t_end);
    }
    if (!reason.empty()) {
      res.status = RunStatus::kDiverged;
      res.reason = std::move(reason);
      break;
    }
  }
  if (!fault.empty()) {
    res.status = RunStatus::kDiverged;
    res.reason = std::move(fault);
  }
  res.metrics = acc.finish(h);
  res.requirements = req.finish();
  // Policy: a diverged run has no metrics (its partial sums would reward flying less).
  if (res.status == RunStatus::kDiverged) {
    res.metrics = Metrics::undefined(res.metrics.rows);
    res.requirements = res.requirements.undefined();
  }
  res.final_state = state;
  if (auto* fel = dynamic_cast<const FelAttitude*>(ctrl.get())) res.fel_final_weights = fel->weights();
  return res;
}

std::vector<RunResult> simulate_batch(std::span<const Scenario> scenarios, int threads) {
  // Validate first: an exception must not escape an OpenMP region.
  for (std::size_t i = 0; i < scenarios.size(); ++i) {
    std::string err;
    if (!scenarios[i].IsValid(&err))
      throw std::invalid_argument("scenario " + std::to_string(i) + ": " + err);
  }
  std::vector<RunResult> out(scenarios.size());
  const long n = static_cast<long>(scenarios.size());
  // Each iteration writes only its own slot: the output does not depend on the schedule.
#pragma omp parallel for schedule(dynamic, 1) num_threads(threads > 0 ? threads : omp_get_max_threads())
  for (long i = 0; i < n; ++i) out[i] = simulate(scenarios[i]);
  return out;
}

}  // namespace quadtune

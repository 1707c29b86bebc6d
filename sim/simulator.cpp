#include "sim/simulator.h"

#include <algorithm>
#include <atomic>
#include <bit>
#include <deque>
#include <map>
#include <optional>
#include <cmath>
#include <sstream>
#include <stdexcept>

#include <omp.h>

#include "sim/keys.h"
#include "sim/plant_lanes.h"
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
// `pose_noise`: the period's six N(0, 1) draws of the position and attitude stream (noise_lanes).
Measurement measure(const StateVector& s, const NoiseOptions& n, const double (&pose_noise)[kNoisePerPeriod],
                    Rng& vnoise, Rng& rnoise) {
  Measurement m;
  for (int i = 0; i < 3; ++i) m.pose[i] = s[kX + i];
  for (int i = 0; i < 3; ++i) m.pose[3 + i] = s[kPhi + i];
  m.velocity = {s[kVx], s[kVy], s[kVz]};
  for (int i = 0; i < 3; ++i) m.rates[i] = s[kP + i];
  if (!n.enabled) return m;
  for (int i = 0; i < 3; ++i) m.pose[i] += n.position_std_m * pose_noise[i];
  for (int i = 0; i < 3; ++i) m.pose[3 + i] += n.attitude_std_rad * pose_noise[3 + i];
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
           " from eq. (22) (cos(phi) cos(theta) = " + number_text(tilt_cosine_t(phi_meas, theta_meas)) +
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

// The position stage's inputs at t_k (sim/plant_lanes.h): eq. (22)-(28) on the measurement, and
// the true roll and pitch for the requirement metrics' tilt.
void position_inputs(const Scenario& sc, const ReferencePoint& ref, const Measurement& meas, const StateVector& state,
                     PositionLane& p) {
  const PositionGains& k = sc.position_gains;
  PositionLawIn<double>& in = p.in;
  in.mass = sc.plant.mass;
  in.g = sc.plant.g;
  const double gains[6] = {k.k1, k.k2, k.k3, k.k4, k.k5, k.k6};
  for (int i = 0; i < 6; ++i) in.k[i] = gains[i];
  for (int i = 0; i < 3; ++i) {
    in.ref_pos[i] = ref.pos[i];
    in.ref_vel[i] = ref.vel[i];
    in.ref_acc[i] = ref.acc[i];
    in.pos[i] = meas.pose[i];
    in.vel[i] = meas.velocity[i];
  }
  in.ref_psi = ref.psi;
  in.phi = meas.pose[3];
  in.theta = meas.pose[4];
  p.true_phi = state[kPhi];
  p.true_theta = state[kTheta];
}

// Steps 2-3 at t_k after the position stage (`pos`, for the measurement `meas` of step 1): the tilt
// limit, the attitude controller, saturation (counted in `sat`) and the actuators; then the forcing
// of the period.
PeriodValues control_period(const Scenario& sc, double t, const RefSample (&ring)[3], const Measurement& meas,
                            const PositionLane& pos, AttitudeController& ctrl, Actuators& actuators,
                            const DisturbanceValue& dv, SaturationCounts& sat) {
  const PlantParams& plant = sc.plant;
  const ActuatorLimits& limits = sc.limits;
  PeriodValues v;
  v.meas = meas;                                                                        // 1.
  v.pc = {pos.out.thrust, pos.out.ux, pos.out.uy, pos.out.phi_ref, pos.out.theta_ref};  // 2.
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
  v.dv = dv;  // the disturbances at t + h/2 (Flight::disturbance)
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
                                     const StateVector& state, double cos_tilt) {
  RequirementSample rs;
  rs.t = t;
  rs.e = e;
  rs.ref = {ref.pos.x(), ref.pos.y(), ref.pos.z(), v.phi_ref, v.theta_ref, ref.psi};
  rs.cos_tilt = cos_tilt;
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

namespace {

// The samples of a batch's flights that are functions of t_j = j h alone, computed once per
// batch and shared read-only: the reference (with FEL's feed-forward attitude) per trajectory, and
// the disturbances per set of acting terms. The flights of a campaign or a tuning evaluation
// mostly fly one trajectory under one set of disturbances. An entry is the very value the flight
// would compute, so the bits do not change. Built before the parallel region; the flights are
// grouped through ordered maps on their keys' bits, so a batch of n distinct keys (a drawn inertia
// changes the acting terms of every run) costs n log n, not n^2.
class SharedSamples {
 public:
  // What one flight reads (null: it computes its own, as a flight alone on its key does).
  struct Of {
    const std::vector<RefSample>* reference = nullptr;
    const std::vector<DisturbanceValue>* disturbance = nullptr;
  };

  explicit SharedSamples(std::span<const Scenario> scenarios) : of_(scenarios.size()) {
    std::map<std::vector<std::uint64_t>, Group> refs, dists;
    std::vector<std::vector<DisturbanceTerm>> terms(scenarios.size());
    for (std::size_t i = 0; i < scenarios.size(); ++i) {
      const Scenario& s = scenarios[i];
      const double h = s.control_period_s;
      // t_0 .. t_{N+2}: the ring's last look-ahead.
      join(refs[{reinterpret_cast<std::uintptr_t>(s.trajectory.get()), bits(h), bits(s.plant.g), lookahead(s)}], i,
           s.steps() + 3);
      if (!s.disturbances_enabled || s.disturbances.empty()) continue;
      terms[i] = acting_disturbances(s.disturbances, s.plant, s.disturbance_angular_unit);
      std::vector<std::uint64_t> key = {bits(h)};
      for (const DisturbanceTerm& d : terms[i])  // the fields evaluate_disturbances reads
        key.insert(key.end(), {static_cast<std::uint64_t>(d.channel), static_cast<std::uint64_t>(d.shape),
                               bits(d.amplitude), bits(d.omega1), bits(d.omega2), bits(d.phase), bits(d.t_start),
                               bits(d.t_end)});
      join(dists[std::move(key)], i, s.steps());
    }
    for (const auto& [key, g] : refs) {
      if (g.users.size() < 2) continue;  // one flight computes its own, at the same cost
      const Scenario& s = scenarios[g.users.front()];
      std::vector<RefSample>& table = refs_.emplace_back();
      for (long j = 0; j < g.length; ++j)
        table.push_back(sample(*s.trajectory, static_cast<double>(j) * s.control_period_s, s.plant.g, lookahead(s)));
      for (const std::size_t i : g.users) of_[i].reference = &table;
    }
    for (const auto& [key, g] : dists) {
      if (g.users.size() < 2) continue;
      const double h = scenarios[g.users.front()].control_period_s;
      std::vector<DisturbanceValue>& table = dists_.emplace_back();
      for (long j = 0; j < g.length; ++j)
        table.push_back(evaluate_disturbances(terms[g.users.front()], static_cast<double>(j) * h + 0.5 * h));
      for (const std::size_t i : g.users) of_[i].disturbance = &table;
    }
  }
  const Of& of(std::size_t i) const { return of_[i]; }

  // Whether a flight of `s` computes FEL's feed-forward attitude with its reference.
  static bool lookahead(const Scenario& s) { return s.controller.kind == ControllerKind::kFel; }

 private:
  // The flights on one key and the samples the longest of them needs.
  struct Group {
    std::vector<std::size_t> users;
    long length = 0;
  };
  static void join(Group& g, std::size_t i, long length) {
    g.users.push_back(i);
    g.length = std::max(g.length, length);
  }
  static std::uint64_t bits(double v) { return std::bit_cast<std::uint64_t>(v); }

  std::deque<std::vector<RefSample>> refs_;  // a deque: the flights hold pointers into it
  std::deque<std::vector<DisturbanceValue>> dists_;
  std::vector<Of> of_;
};

// One flight of the loop, period by period: control() does steps 1-5 up to the plant and hands
// over the period's coefficients; the caller advances state() over the period (integrate_lanes,
// W flights at a time); advance() does step 6. simulate() and fly_lanes() drive it.
class Flight {
 public:
  // `sc` must be valid (Scenario::IsValid) and outlive the flight, as must `shared`: its reference
  // and disturbance samples on the control grid when the batch computed them (SharedSamples).
  Flight(const Scenario& sc, StepSink* sink, const SharedSamples::Of& shared = {})
      : sc_(sc),
        sink_(sink),
        shared_(shared),
        h_(sc.control_period_s),
        traj_(*sc.trajectory),
        ctrl_(make_controller(sc)),
        rng_(sc.seed),
        actuators_(sc.actuators, h_),
        req_(traj_.step_time()),
        state_(sc.initial_state),
        // References at t_k, t_{k+1}, t_{k+2} (eq. 29 looks two control steps ahead).
        lookahead_(SharedSamples::lookahead(sc)),
        ring_{reference(0), reference(1), reference(2)},
        dist_(sc.disturbances_enabled
                  ? acting_disturbances(sc.disturbances, sc.plant, sc.disturbance_angular_unit)
                  : std::vector<DisturbanceTerm>{}) {
    const std::vector<std::string> extra_names = ctrl_->extra_column_names();
    extra_.resize(extra_names.size());
    if (sink_) sink_->begin(extra_names);
    // Numerical faults end the run as diverged, with the reason and the time, like any divergence:
    // a start that cannot be flown, a non-finite reference, eq. (22)/(27)-(28) or the command
    // overflowing.
    fault_ = unflyable(state_, " at t=0 s (the initial state)");
    n_fly_ = fault_.empty() ? sc.steps() : 0;
  }

  // Whether another period is to be flown.
  bool flying() const { return !ended_ && k_ < n_fly_; }
  int substeps() const { return sc_.integration_substeps; }

  // Steps 1-5 of period k up to the plant. True when the plant is to move over [t_k, t_k + h),
  // with `c` its coefficients and state() the state to advance; false when the period ends the run.
  bool control(PeriodCoefficientsT<double>& c) {
    PositionLane p;
    if (!begin_control(nullptr, p)) return false;
    position_lanes(1, std::span<PositionLane>(&p, 1));
    return end_control(p, c);
  }

  // control() in stages, for lanes. The period's noise draws (noise_lanes) when the flight has noise;
  // step 1 and the position stage's inputs (false when the period ends the run), with the draws of
  // `noise` (nullptr: drawn here); then, once position_lanes() has computed `p`, steps 2-5.
  bool noisy() const { return sc_.noise.enabled; }
  NoiseLane noise_lane() { return {&rng_.pose, {}}; }
  bool begin_control(const NoiseLane* noise, PositionLane& p) {
    const RefSample& now = ring_[0];
    if (!finite(now.ref)) {
      const double t = static_cast<double>(k_) * h_;
      fault_ = "non-finite reference at t=" + number_text(t) + " s";
      res_.t_end = t;
      ended_ = true;
      return false;
    }
    NoiseLane own;
    if (noisy() && !noise) {
      own = noise_lane();
      noise_lanes(1, std::span<NoiseLane>(&own, 1));
      noise = &own;
    }
    static constexpr double kQuiet[kNoisePerPeriod] = {};
    meas_ = measure(state_, sc_.noise, noise ? noise->z : kQuiet, rng_.velocity, rng_.rate);  // 1.
    position_inputs(sc_, now.ref, meas_, state_, p);
    return true;
  }
  bool end_control(const PositionLane& p, PeriodCoefficientsT<double>& c) {
    const double t = static_cast<double>(k_) * h_;
    const RefSample& now = ring_[0];
    const PeriodValues v = control_period(sc_, t, ring_, meas_, p, *ctrl_, actuators_, disturbance(k_),
                                          res_.saturation);  // 2.-3.

    // 4. log row k and accumulate the metrics (e = reference - true state).
    const std::array<double, kNumChannels> e = {now.ref.pos.x() - state_[kX], now.ref.pos.y() - state_[kY],
                                                now.ref.pos.z() - state_[kZ], v.phi_ref - state_[kPhi],
                                                v.theta_ref - state_[kTheta], now.ref.psi - state_[kPsi]};
    const std::array<double, kNumChannels> effort = {
        0.0, 0.0, v.u.thrust_N, v.u.torque_Nm[0], v.u.torque_Nm[1], v.u.torque_Nm[2]};
    acc_.add(t, e, effort);
    req_.add(requirement_sample(t, e, now.ref, v, state_, p.cos_tilt));
    if (sink_) record_period(*sink_, t, state_, now, v, *ctrl_, row_, extra_);
    res_.rows = k_ + 1;

    // 5. the plant moves over [t_k, t_k + h), unless the command itself is already lost.
    std::string reason = lost_command(v, t);
    if (!reason.empty()) {
      res_.t_end = t;
      end(std::move(reason));
      return false;
    }
    c = PeriodCoefficientsT<double>(to_scalar_params(sc_.plant), v.u, to_scalar_forcing(v.forcing));
    return true;
  }

  StateVector& state() { return state_; }
  double period_s() const { return h_; }

  // Step 6, once state() has been advanced over period k: the divergence check at t_{k+1}.
  void advance() {
    ring_[0] = ring_[1];
    ring_[1] = ring_[2];
    ring_[2] = reference(k_ + 3);
    res_.t_end = static_cast<double>(k_ + 1) * h_;
    std::string reason = divergence_reason(state_, ring_[0].ref, sc_.divergence, res_.t_end);
    if (!reason.empty()) end(std::move(reason));
    ++k_;
  }

  // The result, once flying() is false.
  RunResult finish() {
    RunResult res = std::move(res_);
    if (!fault_.empty()) {
      res.status = RunStatus::kDiverged;
      res.reason = std::move(fault_);
    }
    res.metrics = acc_.finish(h_);
    res.requirements = req_.finish();
    // Policy: a diverged run has no metrics (its partial sums would reward flying less).
    if (res.status == RunStatus::kDiverged) {
      res.metrics = Metrics::undefined(res.metrics.rows);
      res.requirements = res.requirements.undefined();
    }
    res.final_state = state_;
    if (auto* fel = dynamic_cast<const FelAttitude*>(ctrl_.get())) res.fel_final_weights = fel->weights();
    return res;
  }

 private:
  // The reference at t_j = j h: the batch's table, or computed (the same function of j either way).
  RefSample reference(long j) const {
    if (shared_.reference && j < static_cast<long>(shared_.reference->size()))
      return (*shared_.reference)[static_cast<std::size_t>(j)];
    return sample(traj_, static_cast<double>(j) * h_, sc_.plant.g, lookahead_);
  }
  // The disturbances over period j, sampled at its middle, t_j + h/2: a window (a, b) of eq.
  // (43)-(47) whose ends lie on the control grid then acts over exactly [a, b).
  DisturbanceValue disturbance(long j) const {
    if (shared_.disturbance && j < static_cast<long>(shared_.disturbance->size()))
      return (*shared_.disturbance)[static_cast<std::size_t>(j)];
    return evaluate_disturbances(dist_, static_cast<double>(j) * h_ + 0.5 * h_);
  }

  void end(std::string reason) {
    res_.status = RunStatus::kDiverged;
    res_.reason = std::move(reason);
    ended_ = true;
  }

  const Scenario& sc_;
  StepSink* sink_;
  SharedSamples::Of shared_;
  double h_;
  const Trajectory& traj_;
  // Per-run state: the controller, the random streams, the actuators, the metric sums.
  std::unique_ptr<AttitudeController> ctrl_;
  NoiseStreams rng_;
  Actuators actuators_;
  MetricsAccumulator acc_;
  RequirementAccumulator req_;
  StateVector state_;
  bool lookahead_;
  RefSample ring_[3];
  Measurement meas_;  // step 1's, between begin_control() and end_control()
  std::vector<DisturbanceTerm> dist_;
  std::vector<double> extra_;
  StepRecord row_;
  RunResult res_;
  std::string fault_;
  long n_fly_ = 0;
  long k_ = 0;
  bool ended_ = false;
};

// Flies scenarios[i] into out[i] for every i taken from `next`, `width` flights in lockstep: each
// period, every lane's controller runs (scalar), then the lanes' plants move together
// (integrate_lanes). A lane whose flight ends takes the next scenario at once, so the lanes stay
// full until the queue is empty. Flights never interact, so out[i] does not depend on the lane, the
// batch-mates, the width or the order in which threads take scenarios.
void fly_lanes(std::span<const Scenario> scenarios, const SharedSamples& shared, std::span<RunResult> out,
               int width, std::atomic<long>& next, std::atomic<long>* flights_done) {
  const long n = static_cast<long>(scenarios.size());
  std::vector<std::optional<Flight>> lane(static_cast<std::size_t>(width));
  std::vector<long> index(static_cast<std::size_t>(width), -1);
  std::vector<PeriodCoefficientsT<double>> coeff(static_cast<std::size_t>(width));
  std::vector<LanePeriod> periods;
  std::vector<PositionLane> position(static_cast<std::size_t>(width));
  std::vector<NoiseLane> noise(static_cast<std::size_t>(width));
  std::vector<const NoiseLane*> noise_of(static_cast<std::size_t>(width));
  std::vector<std::size_t> staged, moving, group, rest;  // lanes staged for the position stage; moving
  periods.reserve(static_cast<std::size_t>(width));
  const auto done = [&](std::size_t l) {
    out[static_cast<std::size_t>(index[l])] = lane[l]->finish();
    lane[l].reset();
    if (flights_done) flights_done->fetch_add(1, std::memory_order_relaxed);
  };
  // Puts the next scenario that has a period to fly into lane l; leaves it empty at the queue's end.
  const auto refill = [&](std::size_t l) {
    for (long i = next.fetch_add(1, std::memory_order_relaxed); i < n;
         i = next.fetch_add(1, std::memory_order_relaxed)) {
      index[l] = i;
      lane[l].emplace(scenarios[static_cast<std::size_t>(i)], nullptr, shared.of(static_cast<std::size_t>(i)));
      if (lane[l]->flying()) return;
      done(l);
    }
  };
  for (std::size_t l = 0; l < lane.size(); ++l) refill(l);
  // A lane whose flight ends takes the next scenario, which controls its period alone (width 1:
  // the same bits) when the batch's position stage has already run.
  const auto control_alone = [&](std::size_t l) {
    while (lane[l] && !lane[l]->control(coeff[l])) {
      done(l);
      refill(l);
    }
    if (lane[l]) moving.push_back(l);
  };
  for (;;) {
    moving.clear();
    staged.clear();
    // The noise of every flight that has it, in lanes; then step 1 and the position stage.
    std::size_t noisy = 0;
    for (std::size_t l = 0; l < lane.size(); ++l) {
      noise_of[l] = nullptr;
      if (lane[l] && lane[l]->noisy()) noise[noisy++] = lane[l]->noise_lane();
    }
    noise_lanes(width, std::span<NoiseLane>(noise.data(), noisy));
    for (std::size_t l = 0, i = 0; l < lane.size(); ++l)
      if (lane[l] && lane[l]->noisy()) noise_of[l] = &noise[i++];
    for (std::size_t l = 0; l < lane.size(); ++l) {
      // A flight refilled here draws its own noise (begin_control with nullptr).
      for (const NoiseLane* z = noise_of[l]; lane[l] && !lane[l]->begin_control(z, position[staged.size()]); z = nullptr) {
        done(l);
        refill(l);
      }
      if (lane[l]) staged.push_back(l);
    }
    position_lanes(width, std::span<PositionLane>(position.data(), staged.size()));
    for (std::size_t i = 0; i < staged.size(); ++i) {
      const std::size_t l = staged[i];
      if (lane[l]->end_control(position[i], coeff[l])) {
        moving.push_back(l);
        continue;
      }
      done(l);
      refill(l);
      control_alone(l);
    }
    if (moving.empty()) return;
    // The lanes move together when their substeps agree (the usual case); otherwise a group per count.
    while (!moving.empty()) {
      const int substeps = lane[moving.front()]->substeps();
      group.clear();
      rest.clear();
      for (const std::size_t l : moving) (lane[l]->substeps() == substeps ? group : rest).push_back(l);
      periods.clear();
      for (const std::size_t l : group) periods.push_back({&coeff[l], lane[l]->period_s(), lane[l]->state().data()});
      integrate_lanes(width, substeps, periods);
      for (const std::size_t l : group) {
        lane[l]->advance();
        if (!lane[l]->flying()) {
          done(l);
          refill(l);
        }
      }
      moving.swap(rest);
    }
  }
}

// BatchOptions::lanes: 0 = the machine's widest.
int lane_width(int lanes) {
  if (lanes == 0) return machine_lanes();
  require_lanes(lanes);
  return lanes;
}

}  // namespace

RunResult simulate(const Scenario& sc, StepSink* sink) {
  std::string err;
  if (!sc.IsValid(&err)) throw std::invalid_argument(err);
  // One flight: lanes of width 1, the same loop as a batch.
  Flight flight(sc, sink);
  PeriodCoefficientsT<double> c;
  while (flight.flying() && flight.control(c)) {
    const LanePeriod period{&c, flight.period_s(), flight.state().data()};
    integrate_lanes(1, flight.substeps(), std::span<const LanePeriod>(&period, 1));
    flight.advance();
  }
  return flight.finish();
}

std::vector<RunResult> simulate_batch(std::span<const Scenario> scenarios, int threads, const BatchOptions& options) {
  // Validate first: an exception must not escape an OpenMP region.
  const int width = lane_width(options.lanes);
  for (std::size_t i = 0; i < scenarios.size(); ++i) {
    std::string err;
    if (!scenarios[i].IsValid(&err))
      throw std::invalid_argument("scenario " + std::to_string(i) + ": " + err);
  }
  std::vector<RunResult> out(scenarios.size());
  const SharedSamples shared(scenarios);
  std::atomic<long> next{0};
  // Each thread keeps `width` lanes full from the shared queue; each flight writes only its own
  // slot, so the output does not depend on the schedule.
#pragma omp parallel num_threads(threads > 0 ? threads : omp_get_max_threads())
  fly_lanes(scenarios, shared, out, width, next, options.flights_done);
  return out;
}

}  // namespace quadtune

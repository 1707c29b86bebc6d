// One control period of a flight, steps 1-6 of the loop (sim/simulator.h states it): the pieces
// that sim/simulator.cpp's Flight runs between two moves of its plant -- the measurement, the
// position stage's inputs, the attitude controller with saturation and the actuators, the logged
// row, the requirement metrics' sample, the faults and the divergence check. Internal to sim/: defined here, inline, so that the flight loop inlines them.
#pragma once

#include <algorithm>
#include <array>
#include <cmath>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

#include "sim/keys.h"
#include "sim/plant_lanes.h"
#include "sim/requirements.h"
#include "sim/rng.h"
#include "sim/simulator.h"

namespace quadtune::period {

// A reference sample and the feed-forward attitude that goes with it (for the FEL look-ahead).
struct RefSample {
  ReferencePoint ref;
  double phi_ff = 0.0, theta_ff = 0.0;
};

// Step 1: what the controller sees. With noise on, the six position/attitude draws happen in a
// fixed order every step whatever the standard deviations, so setting one of them to 0 never
// shifts the others; velocity noise has its own stream, so drawing it or not shifts nothing else.
// The gyro's rates have their own stream too ("rate_noise"), drawn only when rate_std > 0.
struct Measurement {
  std::array<double, 6> pose{};  // x y z phi theta psi
  Eigen::Vector3d velocity = Eigen::Vector3d::Zero();
  std::array<double, 3> rates{};  // p q r (rad/s), body frame
};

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

// The feed-forward attitude is only needed by controllers that look the reference ahead (FEL).
inline RefSample sample(const Trajectory& traj, double t, double g, bool with_feedforward) {
  RefSample s;
  s.ref = traj.at(t);
  if (with_feedforward) feedforward_attitude(s.ref, g, s.phi_ff, s.theta_ff);
  return s;
}

inline bool clip(double& v, double lo, double hi) {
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

// The run's own attitude controller (integrators, network): never shared between runs.
inline std::unique_ptr<AttitudeController> make_controller(const Scenario& sc) {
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

// `pose_noise`: the period's six N(0, 1) draws of the position and attitude stream (noise_lanes).
inline Measurement measure(const StateVector& s, const NoiseOptions& n, const double (&pose_noise)[kNoisePerPeriod],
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
inline Axes euler_rates(double phi, double theta, const std::array<double, 3>& pqr) {
  const double sphi = std::sin(phi), cphi = std::cos(phi), cth = std::cos(theta), tth = std::tan(theta);
  return {pqr[0] + sphi * tth * pqr[1] + cphi * tth * pqr[2], cphi * pqr[1] - sphi * pqr[2],
          (sphi * pqr[1] + cphi * pqr[2]) / cth};
}

// |cos(theta)| below this is the singularity of eq. (3) (tan(theta) and 1/cos(theta)): within
// 1e-6 rad of +-pi/2. Only a start state or divergence.max_tilt within 1e-6 of pi/2 reaches it.
constexpr double kSingularCos = 1e-6;

// The components of a state that are not finite ("theta, q").
inline std::string non_finite_components(const StateVector& s) {
  std::string out;
  for (int i = 0; i < 12; ++i)
    if (!std::isfinite(s[i])) out += (out.empty() ? "" : ", ") + std::string(kStateNames[i]);
  return out;
}

// Why a state cannot be flown at all: not finite, or at the singularity of eq. (3); "" otherwise.
inline std::string unflyable(const StateVector& s, const std::string& at) {
  if (!s.allFinite()) return "non-finite state (" + non_finite_components(s) + ")" + at;
  const double c = std::cos(s[kTheta]);
  if (std::abs(c) < kSingularCos)
    return "singular attitude: theta " + number_text(s[kTheta]) + " rad, cos(theta) " + number_text(c) +
           " (eq. 3 divides by cos(theta))" + at;
  return "";
}

// Step 2's faults: eq. (22) or eq. (27)-(28) gave a non-finite value (an overflowing gain, a
// non-finite measurement); "" otherwise.
inline std::string position_fault(const PositionCommand& pc, double phi_meas, double theta_meas,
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
inline std::string command_fault(const ControlInput& cmd, const std::string& at) {
  static constexpr const char* names[3] = {"tau_phi", "tau_theta", "tau_psi"};
  for (int a = 0; a < 3; ++a)
    if (!std::isfinite(cmd.torque_Nm[a]))
      return "non-finite command " + std::string(names[a]) + " = " + number_text(cmd.torque_Nm[a]) + at;
  return "";
}

inline bool finite(const ReferencePoint& r) {
  return r.pos.allFinite() && r.vel.allFinite() && r.acc.allFinite() && std::isfinite(r.psi);
}

// Step 6: why the state at t1 ends the run, or "" when it does not.
// Called every control step: the checks are plain comparisons, and a message (with its number
// formatting) is built only for a run that ends here.
inline std::string divergence_reason(const StateVector& s, const ReferencePoint& ref, const DivergenceBounds& d,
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

// Step 3's input. The look-ahead of phi_ref and theta_ref (not known in advance: the position
// loop computes them from measurements) is today's value shifted by the change of the
// feed-forward attitude; for psi it is the trajectory's own psi_ref(t_k + j h).
inline AttitudeInput attitude_input(double t, double phi_ref, double theta_ref, const RefSample (&ring)[3],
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
inline void position_inputs(const Scenario& sc, const ReferencePoint& ref, const Measurement& meas, const StateVector& state,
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
inline PeriodValues control_period(const Scenario& sc, double t, const RefSample (&ring)[3], const Measurement& meas,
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
inline void record_period(StepSink& sink, double t, const StateVector& state, const RefSample& now,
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
inline RequirementSample requirement_sample(double t, const std::array<double, kNumChannels>& e,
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
inline std::string lost_command(const PeriodValues& v, double t) {
  const ControlInput& cmd = v.cmd;
  if (std::isfinite(v.pc.thrust_N) && std::isfinite(v.pc.phi_ref) && std::isfinite(v.pc.theta_ref) &&
      std::isfinite(cmd.torque_Nm[0]) && std::isfinite(cmd.torque_Nm[1]) && std::isfinite(cmd.torque_Nm[2]))
    return "";
  const std::string at = " at t=" + number_text(t) + " s";
  const std::string reason = position_fault(v.pc, v.meas.pose[3], v.meas.pose[4], at);
  return reason.empty() ? command_fault(cmd, at) : reason;
}

}  // namespace quadtune::period

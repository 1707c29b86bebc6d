// One control period of a flight, steps 1-6 of the loop (sim/simulator.h states it): the pieces
// that sim/simulator.cpp's Flight runs between two moves of its plant -- the measurement, the
// position stage's inputs, the attitude controller with saturation and the actuators, the logged
// row, the requirement metrics' sample, the faults and the divergence check. Internal to sim/.
#pragma once

#include <array>
#include <memory>
#include <string>
#include <vector>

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

// The feed-forward attitude is only needed by controllers that look the reference ahead (FEL).
RefSample sample(const Trajectory& traj, double t, double g, bool with_feedforward);

// Clips v into [lo, hi]; true if it was outside.
bool clip(double& v, double lo, double hi);

// The run's own attitude controller (integrators, network): never shared between runs.
std::unique_ptr<AttitudeController> make_controller(const Scenario& sc);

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
                    Rng& vnoise, Rng& rnoise);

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

// Why a state cannot be flown at all: not finite, or at the singularity of eq. (3); "" otherwise.
std::string unflyable(const StateVector& s, const std::string& at);

bool finite(const ReferencePoint& r);

// Step 6: why the state at t1 ends the run, or "" when it does not.
std::string divergence_reason(const StateVector& s, const ReferencePoint& ref, const DivergenceBounds& d,
                              double t1);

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

// The position stage's inputs at t_k (sim/plant_lanes.h): eq. (22)-(28) on the measurement, and
// the true roll and pitch for the requirement metrics' tilt.
void position_inputs(const Scenario& sc, const ReferencePoint& ref, const Measurement& meas, const StateVector& state,
                     PositionLane& p);

// Steps 2-3 at t_k after the position stage (`pos`, for the measurement `meas` of step 1): the tilt
// limit, the attitude controller, saturation (counted in `sat`) and the actuators; then the forcing
// of the period.
PeriodValues control_period(const Scenario& sc, double t, const RefSample (&ring)[3], const Measurement& meas,
                            const PositionLane& pos, AttitudeController& ctrl, Actuators& actuators,
                            const DisturbanceValue& dv, SaturationCounts& sat);

// Step 4's row for the sink: the true state at t_k, before the command acts.
void record_period(StepSink& sink, double t, const StateVector& state, const RefSample& now,
                   const PeriodValues& v, const AttitudeController& ctrl, StepRecord& row,
                   std::vector<double>& extra);

// Step 4's row for the requirement metrics (sim/requirements.h).
RequirementSample requirement_sample(double t, const std::array<double, kNumChannels>& e,
                                     const ReferencePoint& ref, const PeriodValues& v,
                                     const StateVector& state, double cos_tilt);

// Step 5's check: why the command of the period cannot be flown (non-finite), or "".
std::string lost_command(const PeriodValues& v, double t);

}  // namespace quadtune::period

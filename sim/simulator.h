// The closed loop of the paper (Fig. 1): trajectory -> backstepping position controller (eq. 22-28)
// -> attitude controller (PID eq. 38, fuzzy PID, or FEL eq. 29-39) -> saturation -> plant (eq. 1-4)
// under disturbances (eq. 43-47), a sudden weight change and measurement noise.
//
// One loop flies every flight: simulate() is that loop with one lane, simulate_batch() the same
// loop with W flights in lockstep per thread, their plants in SIMD lanes (step 5, sim/plant_lanes.h;
// the controllers run per flight). The `simulate` command, the tuner and the Monte Carlo campaign
// all fly through them. They touch no file: a scenario goes in, metrics and an exit status come
// out, and an optional StepSink sees every row. Each flight owns its controller, its noise stream
// and its network, so flights may run concurrently, in any lane, and give the same bytes.
//
// Step k (t_k = k h), in order:
//   1. measure: position and attitude + Gaussian noise (stream "measurement_noise", six draws per
//      step), velocity + optional noise (stream "velocity_noise"), body rates p, q, r + optional
//      gyro noise (stream "rate_noise"), turned into Euler rates by eq. (3) at the measured angles;
//   2. position controller on the reference at t_k -> T, phi_ref, theta_ref; tilt limit on phi_ref,
//      theta_ref; thrust saturation;
//   3. attitude controller -> u_fb + u_nn; torque saturation; actuator delay and lag (below);
//   4. log row k (true state at t_k, before the command acts), accumulate metrics (tracking,
//      sim/metrics.h, and requirements, sim/requirements.h);
//   5. integrate over [t_k, t_k + h) with the actuated input u_act, the true mass and the
//      disturbances held (disturbances sampled at t_k + h/2);
//   6. divergence check on the state at t_{k+1}.
//
// Actuators (assumed model: the paper has none): per input i in [T, tau_phi, tau_theta, tau_psi],
// with d = actuators.delay_steps and time constant c_i = actuators.time_constant[i],
//   a_i = 1 - exp(-h / c_i)  (a_i = 1 for c_i = 0),
//   u_act[k] = u_act[k-1] + a_i (sat(u_cmd[k - d]) - u_act[k-1]),
// the exact discretisation of a first-order lag driven by a command held over the period, sampled
// at the control rate and held over [t_k, t_k + h). u_act[-1] and the commands before t = 0 equal
// the first saturated command (no start-up transient). With c_i = 0 and d = 0, u_act = sat(u_cmd).
#pragma once

#include <array>
#include <atomic>
#include <cstdint>
#include <limits>
#include <memory>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "sim/backstepping.h"
#include "sim/disturbance.h"
#include "sim/fel.h"
#include "sim/fuzzy_pid.h"
#include "sim/metrics.h"
#include "sim/mixer.h"
#include "sim/pid.h"
#include "sim/plant.h"
#include "sim/requirements.h"
#include "sim/trajectory.h"

namespace quadtune {

enum class ControllerKind { kPid, kFuzzyPid, kFel };
std::string_view to_string(ControllerKind k);
// Parses "pid" | "fuzzy_pid" | "fel"; nullopt otherwise.
std::optional<ControllerKind> controller_kind_from_string(std::string_view s);
// Every controller kind, in the order docs and messages list them. With to_string, the one list
// of controller names: readers, CLI choices, help and messages use these, never a typed copy.
inline constexpr std::array<ControllerKind, 3> kControllerKinds = {
    ControllerKind::kPid, ControllerKind::kFuzzyPid, ControllerKind::kFel};
// {"pid", "fuzzy_pid", "fel"}
inline std::vector<std::string> controller_names() {
  std::vector<std::string> out;
  for (ControllerKind k : kControllerKinds) out.emplace_back(to_string(k));
  return out;
}
// The names joined: "pid, fuzzy_pid, fel"; with last_sep " or ": "pid, fuzzy_pid or fel".
inline std::string controller_names_text(std::string_view sep = ", ", std::string_view last_sep = ", ") {
  std::string out;
  for (std::size_t i = 0; i < kControllerKinds.size(); ++i)
    out += std::string(i == 0                             ? ""
                       : i + 1 == kControllerKinds.size() ? last_sep
                                                          : sep) +
           std::string(to_string(kControllerKinds[i]));
  return out;
}

struct ControllerConfig {
  ControllerKind kind = ControllerKind::kPid;
  AttitudePidGains pid{};          // fixed PID gains; also the feedback part of FEL (eq. 38-39)
  FuzzyPidOptions fuzzy{};         // fuzzy gain scheduling (kind == kFuzzyPid)
  FelOptions fel{};                // network hyperparameters (kind == kFel)
  DerivativeOptions derivative{};  // de/dt of the D term for PID, fuzzy PID and FEL's PID (sim/pid.h)
  // Warm start for FEL: weights to use instead of the random initialisation of eq. (30).
  std::optional<std::array<FelWeights, 3>> fel_initial_weights;
};

struct ActuatorLimits {
  double thrust_min_N = 0.0;                 // T >= thrust_min (N)
  double thrust_max_N = 6.733;               // T <= thrust_max (N)
  Axes torque_max_Nm = {0.30, 0.30, 0.101};  // |tau| <= torque_max per axis (N m)
  double tilt_max_rad = 0.35;                // |phi_ref|, |theta_ref| <= tilt_max (rad)
};

// First-order lag and transport delay between the saturated command and the plant (see the top).
struct ActuatorDynamics {
  // Time constants of T, tau_phi, tau_theta, tau_psi (s, >= 0); 0 = no lag.
  std::array<double, 4> time_constant_s = {0.0, 0.0, 0.0, 0.0};
  int delay_steps = 0;  // transport delay (control periods, >= 0)
};

struct DivergenceBounds {
  double max_tilt_rad = 1.2;           // |phi| or |theta| beyond this ends the run (rad)
  double max_position_error_m = 10.0;  // |p_ref - p| beyond this ends the run (m)
  // |psi_ref - psi| beyond this ends the run (rad). With the other two it bounds every tracking
  // error of a completed flight, so the tuner's divergence penalty can exceed any of them.
  double max_yaw_error_rad = 3.141592653589793;
  // z below this ends the run (m; the ground). -inf = off (the default, so files that do not set
  // it keep their results); shipped experiments set 0.
  double min_altitude_m = -std::numeric_limits<double>::infinity();
};

struct NoiseOptions {
  bool enabled = true;
  double position_std_m = 0.1;    // std of x, y, z measurement noise (paper: variance 0.01)
  double attitude_std_rad = 0.1;  // std of phi, theta, psi measurement noise (paper: variance 0.01)
  double velocity_std_mps = 0.0;  // std of vx, vy, vz measurement noise (paper silent)
  double rate_std_radps = 0.0;    // std of the gyro's p, q, r noise (rad/s; paper silent; own stream)
};

struct WeightChange {
  bool enabled = true;
  double time_s = 45.0;  // the true mass becomes factor * nominal from t_k >= time on
  double factor = 1.1;
};

struct Scenario {
  static constexpr double kMaxSteps = 1e8;  // bound on round(duration / control_period)
  std::string name = "experiment";          // names output folders; letters, digits, '-', '_', '.' (no "..")
  std::string description;
  PlantParams plant{};  // nominal plant; the controller always uses plant.mass
  RotorParams rotors{};  // the mixer of logged rotor commands (identify only; the simulator applies T, tau)
  // True mass / nominal mass from t = 0 (a model error: a campaign's mass draw sets it); the
  // weight change multiplies on top of it.
  double true_mass_factor = 1.0;
  double control_period_s = 0.01;  // h
  double duration_s = 60.0;        // N = round(duration / h) control steps
  int integration_substeps =
      4;  // RK4 steps per control period (tests/test_convergence.cpp: 1.5e-7 m vs 16x finer)
  // Where the flight starts. With initial_at_reference the loader sets position, velocity and yaw
  // from the trajectory at t = 0 (attitude roll/pitch and rates from the file or 0).
  bool initial_at_reference = true;
  StateVector initial_state = StateVector::Zero();
  TrajectorySpec trajectory_spec{};  // the trajectory as data (manifests, the key registry)
  // What the simulator flies: make_trajectory(trajectory_spec) when loaded from a file; tests may
  // set any Trajectory here directly.
  std::shared_ptr<const Trajectory> trajectory;
  bool disturbances_enabled = true;
  std::vector<DisturbanceTerm> disturbances;
  // How angle terms written in rad/s^2 (eq. 45-47) act: as I x value (acceleration) or as the
  // value in N m (torque). See acting_disturbances (sim/disturbance.h).
  AngularDisturbanceUnit disturbance_angular_unit = AngularDisturbanceUnit::kAcceleration;
  NoiseOptions noise{};
  WeightChange weight_change{};
  ActuatorLimits limits{};
  ActuatorDynamics actuators{};
  DivergenceBounds divergence{};
  PositionGains position_gains{};
  ControllerConfig controller{};
  std::uint64_t seed = 1;

  long steps() const;
  // Checks every field; the message names the field, the value and what is allowed.
  bool IsValid(std::string* error) const;
};

// Everything row k of a time series holds (docs/outputs.md); the simulator fills one per step.
struct StepRecord {
  double t = 0.0;
  StateVector state = StateVector::Zero();  // true state at t_k
  ReferencePoint ref{};
  double phi_ref = 0.0, theta_ref = 0.0;          // after the tilt limit (what the attitude loop tracks)
  double phi_ref_cmd = 0.0, theta_ref_cmd = 0.0;  // eq. (27)-(28) before the tilt limit
  std::array<double, 6> meas{};                   // x y z phi theta psi as measured
  std::array<double, 3> rates_meas{};             // p q r as measured by the gyro (rad/s)
  ControlInput applied{};          // what acts on the plant: u_act (after saturation, delay, lag)
  ControlInput commanded{};        // before saturation
  AttitudeOutput attitude{};       // u_fb, u_nn
  double mass = 0.0;               // true mass over [t_k, t_k + h)
  DisturbanceValue disturbance{};  // over [t_k, t_k + h)
};

class StepSink {
 public:
  virtual ~StepSink() = default;
  // Called once before the first row with the controller's extra column names.
  virtual void begin(std::span<const std::string> /*extra_columns*/) {}
  virtual void record(const StepRecord& row, std::span<const double> extra) = 0;
};

enum class RunStatus { kOk, kDiverged };
std::string_view to_string(RunStatus s);

struct SaturationCounts {
  long thrust = 0;               // steps with T clipped
  std::array<long, 3> torque{};  // steps with each torque clipped
  long tilt = 0;                 // steps with phi_ref or theta_ref clipped
};

struct RunResult {
  RunStatus status = RunStatus::kOk;
  std::string reason;  // why a diverged run ended; empty when ok
  long rows = 0;       // rows logged (N when ok)
  double t_end = 0.0;  // time the run ended (s)
  Metrics metrics{};   // over the rows logged
  // Peak error, saturation, tilt, altitude, step response (sim/requirements.h), over the rows
  // logged; every value NaN for a diverged run, like `metrics`.
  RequirementMetrics requirements{};
  SaturationCounts saturation{};
  StateVector final_state = StateVector::Zero();
  std::optional<std::array<FelWeights, 3>> fel_final_weights;  // FEL only
};

// Runs one scenario. Never throws for a diverged flight: that is a status. Throws
// std::invalid_argument for an invalid scenario (see Scenario::IsValid).
RunResult simulate(const Scenario& scenario, StepSink* sink = nullptr);

// How simulate_batch flies.
struct BatchOptions {
  // Flights in lockstep per thread, their plants in SIMD lanes (sim/plant_lanes.h): 0 = the
  // machine's widest (machine_lanes()), or 1, 2, 4, 8 where supported. The results do not depend on it.
  int lanes = 0;
  std::atomic<long>* flights_done = nullptr;  // counts finished flights (progress), if set
};

// Runs many scenarios with OpenMP threads, each keeping `options.lanes` flights in lockstep;
// result i belongs to scenario i, bit for bit the same whatever the thread count and lanes.
// Throws std::invalid_argument (before flying) for an invalid scenario or an unsupported width.
std::vector<RunResult> simulate_batch(std::span<const Scenario> scenarios, int threads,
                                      const BatchOptions& options = {});

}  // namespace quadtune

// Plant identification from a logged flight: fits the parameters of the plant of paper eq. (1)-(4)
// (mass, inertias) and constant disturbances (the d_z, d_phi, d_theta, d_psi of eq. 43-47 held
// constant) to a log of states and applied inputs, by multiple shooting with Ceres.
//
// Model. The log's inputs u_k are held over [t_k, t_k + h) (zero-order hold, as the simulator
// applies them) and the state is propagated by the simulator's own integrator, integrate_period_t
// of sim/plant.h (RK4, the log's substeps), differentiated by automatic differentiation (Jets):
// the code that is fitted is the code that flew.
//
// Multiple shooting. The log is cut into segments of `segment_steps` control periods (the last
// segment takes the remainder), each piece of it (FlightLog::piece_starts: the log's gaps) on its
// own; a piece shorter than one segment is left out (num_rows_unused), and no continuity defect
// crosses a gap. Each segment is propagated on its own from its initial state:
//   columns = true:     the initial state is the logged state at the segment's first row; residuals
//                       on all 12 components at the segment's other rows (each row but row 0 is
//                       used once: a segment ends on the row the next one starts from);
//   columns = measured: only positions and Euler angles are observed (x_meas..psi_meas of
//                       timeseries.csv; a NaN among them is a component not observed at that row,
//                       which gives no residual); the initial state of each segment is free (12 extra
//                       parameters, started from a quadratic fit to the segment's positions and
//                       angles) and residuals are on the 6 observed components at every row of
//                       the segment, the first included (each row is used once). Consecutive
//                       segments are tied by continuity defects (predicted state at the next
//                       segment's first row - that segment's initial state) / continuity_scale,
//                       12 residuals per junction (classic multiple shooting, Bock 1984).
// A residual is (predicted - logged) / scale: in true mode `true_state_scale` for every component,
// in measured mode the measurement-noise standard deviations, so that at the truth the squared
// residuals are chi-square with one degree of freedom each.
//
// Why continuity in measured mode: in closed loop the inputs respond to the measurement noise
// (the controller differentiates it), so a segment's predicted response depends on noise that the
// segment's own free initial state is also fitted to. With independent segments that correlation
// biases the inertias by O(12 / segment_steps) of themselves -- several standard errors at 50
// steps (measured: Ix, Iz 40-75 % low on a 20 s conical flight). With the defects the 12 n_seg
// initial states act as 12 in total and the bias goes (tests/test_identify.cpp, 20 seeds). The
// solve runs in two stages: defects scaled like the measurement noise first (loose tolerances),
// then at continuity_scale, warm-started.
//
// Parameters. Ceres works on theta = value / scale: mass, inertias and (on a log of rotor
// commands) k_T, k_D, l relative to their starting values, d_z in 1 m/s^2, the torques in 1e-3 N m
// (the size of eq. 43-47's terms), so that every column of J is of order one. Mass, inertias and
// the mixer's coefficients are bounded below by 1e-6 of their start; a
// trial step whose prediction is not finite counts as a failed step.
//
// Uncertainty. The covariance of the fitted parameters is the inverse of J'J at the estimate with
// the initial states profiled out (the Schur complement of their block, i.e. the fitted
// parameters' block of the full inverse; computed by a sequential QR over the segments),
// evaluated by ceres::Covariance (DENSE_SVD) and scaled by the residual variance
// sigma^2 = SSR / (m - p) (m residuals including the defects, p free parameters including the
// initial states) when `scale_covariance` is set (the default; tests/test_identify.cpp checks over
// 20 noise seeds that the standardised errors then have unit spread). A parameter the log does not
// determine (J, in the scaled parameters, has a singular value below
// sqrt(min_reciprocal_condition_number) times the largest, and the parameter's unit vector lies at
// least half in that null space) is reported as not identifiable, with an infinite standard error,
// instead of failing; the others' covariance is then computed with it held at its estimate.
//
// Threads. Ceres' own threaded evaluation (Solver::Options::num_threads > 1) was measured not to be
// bitwise reproducible (it sums the cost per thread in the order threads finish: estimates differed
// by ~1e-14 relative between 1 and 2 threads). So the segments are evaluated here, by an
// ceres::EvaluationCallback that runs them with OpenMP (static schedule, each segment writing its
// own slots), and Ceres runs single-threaded on the cached values: the same bits for any thread count.
//
// Throws std::invalid_argument for invalid options or an invalid log (the message names the
// option or the row). Never touches a file.
#pragma once

#include <array>
#include <atomic>
#include <functional>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include <Eigen/Core>

#include "sim/flight_log.h"
#include "sim/plant.h"

namespace quadtune {

// The fittable quantities, in physical units, in the order of kIdentifyParameterNames.
struct ModelParameters {
  PlantParams plant{};  // mass (kg), Ix, Iy, Iz (kg m^2); g is never fitted
  double d_z = 0.0;     // constant acceleration added to dv_z/dt (m/s^2)
  Axes d_torque_Nm{};   // constant torques added to tau_phi, tau_theta, tau_psi (N m)
  // k_T, k_D, l of the mixer (sim/mixer.h): fitted only on a log whose inputs came through it
  // (FlightLog::mixer, which holds the coefficients the inputs were mixed with); then these are the
  // starting values, and the model's inputs are the logged ones times k_T / k_T,log (T),
  // k_T l / (k_T l)_log (tau_phi, tau_theta) and k_D / k_D,log (tau_psi): exact, since the mixer
  // is linear in each at fixed rotor speeds. The layout and command curve are never fitted.
  RotorParams rotors{};
};

// Names of the fittable parameters (as in experiment files and PlantForcing). The last three need
// a log of rotor commands (FlightLog::mixer).
// Identifiability: from states alone only k_T / m (eq. 2), k_T l / I_x, k_T l / I_y (eq. 4) and
// k_D / I_z are seen, so fit the thrust coefficient with the mass held (weighed) and the drag
// coefficient or I_z, not both; a fit of both reports the pair as not identifiable.
inline constexpr std::array<std::string_view, 11> kIdentifyParameterNames = {
    "plant.mass", "plant.Ix", "plant.Iy", "plant.Iz", "d_z", "d_phi", "d_theta", "d_psi",
    "plant.thrust_coefficient", "plant.drag_coefficient", "plant.arm_length"};

struct IdentifyOptions {
  // Parameters to fit, by name (kIdentifyParameterNames), no duplicates, at least one. The others
  // stay at their starting values.
  std::vector<std::string> fit = {"plant.mass", "plant.Ix", "plant.Iy", "plant.Iz"};
  // Control periods per shooting segment, >= 1 (measured mode: >= 3, so that a segment's 6 L
  // observations can fix its 12 initial states). Short segments keep the fit convex-like and
  // cheap; long ones waste fewer rows (measured mode: 12 free states per segment).
  int segment_steps = 50;
  LogColumns columns = LogColumns::kTrue;  // what the log's rows hold
  int threads = 1;                         // Ceres residual evaluation threads, >= 1
  // Residual scale of every component in true mode (its unit: m, m/s, rad, rad/s), > 0. Small so
  // that the problem is well conditioned; the covariance scaling removes its effect on the errors.
  double true_state_scale = 1e-3;
  double position_noise_std_m =
      0.1;  // measured mode: scale of x, y, z residuals (m), > 0 (paper: variance 0.01)
  double attitude_noise_std_rad =
      0.1;  // measured mode: scale of phi, theta, psi residuals (rad), > 0 (paper: variance 0.01)
  // measured mode: scale of the continuity defects between segments (m, m/s, rad, rad/s), >= 0.
  // Small against the noise so that the segments join (1e-3 of the paper's 0.1 noise); 0 leaves
  // the segments independent (biased in closed loop, see above).
  double continuity_scale = 1e-4;
  bool scale_covariance = true;  // multiply the covariance by sigma^2 = SSR / (m - p)
  // Rank test: a singular value of the column-normalised Jacobian below
  // sqrt(min_reciprocal_condition_number) times the largest is a null direction. In (0, 1).
  double min_reciprocal_condition_number = 1e-14;
  // Ceres Levenberg-Marquardt stopping rules (ceres::Solver::Options of the same names).
  int max_num_iterations = 100;        // >= 1
  double function_tolerance = 1e-12;   // |d cost| / cost, >= 0
  double gradient_tolerance = 1e-14;   // max |projected gradient|, >= 0
  double parameter_tolerance = 1e-12;  // |dx| / (|x| + tol), >= 0
  // When set and true, Ceres stops after its current iteration (a ceres::IterationCallback) and
  // identify returns at once with `interrupted` (SIGINT and SIGTERM of `quadtune identify`).
  const std::atomic<bool>* stop = nullptr;
  // When set, called after every Ceres iteration (of every stage of the solve, counted from 1 over
  // the whole solve) with the cost then, on the solving thread: for a progress display.
  std::function<void(long iteration, double cost)> on_iteration;

  // Checks every field; the message names the option, the value and what is allowed.
  bool IsValid(std::string* error) const;
};

struct ParameterEstimate {
  std::string name;    // one of kIdentifyParameterNames
  double start = 0.0;  // starting value (physical unit)
  double estimate = 0.0;
  double std_error = 0.0;              // +inf when not identifiable; NaN when the covariance failed
  double ci_low = 0.0, ci_high = 0.0;  // estimate -+ 1.96 std_error (95 %, normal approximation)
  bool identifiable = true;
};

struct IdentifyResult {
  std::vector<ParameterEstimate> parameters;  // in the order of IdentifyOptions::fit
  ModelParameters estimate;                   // every parameter: fitted ones estimated, others at start
  Eigen::MatrixXd correlation;  // parameters x parameters; rows/columns of non-identifiable ones NaN
  // RMS of predicted - logged per state component (its unit), NaN for unobserved components.
  std::array<double, 12> residual_rms{};
  // The fitted model's state at every row of the log, propagated from each segment's start (the
  // logged state in true mode, the fitted initial state in measured mode; a segment's rows from
  // its start to its last residual), all 12 components; NaN in rows of no segment.
  std::vector<StateVector> predicted;
  long num_residuals = 0;        // m (observations plus continuity defects)
  long num_free_parameters = 0;  // p: fitted parameters plus 12 per segment in measured mode
  long num_segments = 0;
  long num_rows_unused = 0;  // rows of pieces shorter than one segment, left out
  double final_cost = 0.0;         // SSR / 2 of the scaled residuals
  double residual_variance = 0.0;  // sigma^2 = SSR / (m - p)
  bool converged = false;          // Ceres ended with CONVERGENCE
  bool covariance_ok = false;      // ceres::Covariance::Compute succeeded
  std::string covariance_message;  // why not, or which parameters were not identifiable
  // ceres::Solver::Summary of each stage, one line each / in full, each headed by its stage:
  // "true states"; measured with continuity "continuity <noise std>" then "continuity
  // <continuity_scale>"; measured without "independent segments".
  std::string brief_report, full_report;
  int iterations = 0;           // over all stages
  std::string termination;      // of the last stage, ceres::TerminationType as text: CONVERGENCE, ...
  double solver_seconds = 0.0;  // Ceres total time over all stages (wall)
  // IdentifyOptions::stop was raised: the solve was abandoned; nothing after it (statistics,
  // covariance, estimates) was computed, so no field but this one is meaningful.
  bool interrupted = false;
};

// Fits the parameters named in options.fit to the log, starting from (and holding the others at)
// `start`. Throws std::invalid_argument for invalid options or log.
IdentifyResult identify(const FlightLog& log, const ModelParameters& start, const IdentifyOptions& options);

}  // namespace quadtune

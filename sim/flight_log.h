// A logged flight as the identification fits it (tuning/identify.h) and the flight-log reader
// fills it (experiments/io/flight_log.h): plain data, no I/O.
#pragma once

#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "sim/mixer.h"
#include "sim/plant.h"

namespace quadtune {

// Which state the rows of a log hold.
enum class LogColumns {
  kTrue,      // the true state, all 12 components (t, x .. r of timeseries.csv)
  kMeasured,  // measured positions and angles only (x_meas .. psi_meas); velocities and rates unobserved
};
inline std::string_view to_string(LogColumns c) { return c == LogColumns::kTrue ? "true" : "measured"; }
// Parses "true" | "measured"; nullopt otherwise.
inline std::optional<LogColumns> log_columns_from_string(std::string_view s) {
  if (s == "true") return LogColumns::kTrue;
  if (s == "measured") return LogColumns::kMeasured;
  return std::nullopt;
}

// A logged flight: row k holds the state at t_k and the input applied over [t_k, t_k + h).
struct FlightLog {
  double control_period_s = 0.01;  // h (s)
  int integration_substeps = 4;    // RK4 steps per control period used to predict the states
  std::vector<double> t;           // t_k (s), stepping by h
  // x y z vx vy vz phi theta psi p q r at t_k (m, m/s, rad, rad/s). In measured mode only
  // x y z phi theta psi are read (the others may be NaN), and NaN among them marks a component
  // not observed at that row (a topic slower than the grid, sim/log_resample.h).
  std::vector<StateVector> state;
  std::vector<ControlInput> input;  // T, tau_phi, tau_theta, tau_psi applied over [t_k, t_k + h)
  // Rows where a new piece starts after a gap in the log (row 0 is not listed; increasing): t steps
  // by h within a piece and by more than h from one piece to the next. Empty: one piece.
  std::vector<std::size_t> piece_starts;
  // Set when `input` came from rotor commands through the mixer (sim/mixer.h) with these
  // coefficients: identify can then fit k_T, k_D and l (the inputs are linear in them).
  std::optional<RotorParams> mixer;

  std::size_t rows() const { return t.size(); }
  // Sizes agree, h > 0, substeps in [1, 100000], t finite and stepping by h (within 1e-9 h plus
  // rounding of t) except from a piece to the next (a step of more than h), piece_starts
  // increasing inside (0, rows), inputs finite, the components `columns` observes finite (true)
  // or finite or NaN (measured: NaN = not observed at that row; +-inf refused).
  bool IsValid(LogColumns columns, std::string* error) const;
};

}  // namespace quadtune

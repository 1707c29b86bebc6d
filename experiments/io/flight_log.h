// Flight logs from files: a `timeseries.csv` written by `quadtune simulate` (docs/outputs.md)
// into the FlightLog that tuning/identify.h fits a plant to.
//
// Columns read, by header name (any order; every other column is ignored):
//   t, and T, tau_phi, tau_theta, tau_psi (the inputs applied over [t_k, t_k + h));
//   columns = true:     x y z vx vy vz phi theta psi p q r (the true state);
//   columns = measured: x_meas y_meas z_meas phi_meas theta_meas psi_meas only -- what a real
//                       flight's sensors give; velocities and body rates are not observed and are
//                       stored as NaN (identify() estimates them per segment).
// Read through the CSV reader (experiments/io/csv.h), which states the format. Accepted: a UTF-8
// byte-order mark, CRLF or LF line endings, spaces or tabs around a cell, trailing empty lines.
// Rejected, with ConfigError "file:line: column: found X, expected Y" (line 1 is the header): a
// missing or repeated column, a row with another number of cells than the header, an empty,
// non-numeric ("expected a number") or non-finite ("expected a finite number") cell in a column
// read, t not increasing or not
// stepping by the control period (|t_k - t_{k-1} - h| <= 1e-9 h plus 4 ulp of t), fewer rows than
// `min_rows`, a path that is not a regular file.
#pragma once

#include <filesystem>
#include <string>

#include "sim/flight_log.h"

namespace quadtune {

struct FlightLogReadOptions {
  LogColumns columns = LogColumns::kTrue;  // which state columns to read
  double control_period_s = 0.01;          // the experiment's h (s): the log's t must step by it, > 0
  int integration_substeps = 4;            // copied into the FlightLog (the experiment's), in [1, 100000]
  // Fewer data rows are an error; identify() needs segment_steps + 1 (one segment). >= 2.
  long min_rows = 2;
  bool IsValid(std::string* error) const;
};

// Reads `file`. Throws ConfigError (experiments/io/config.h) naming the file, the line, the column,
// what was found and what was expected; std::invalid_argument for invalid options.
FlightLog read_flight_log_csv(const std::filesystem::path& file, const FlightLogReadOptions& options);

}  // namespace quadtune

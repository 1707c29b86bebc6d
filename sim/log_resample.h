// Time as it comes: samples of several topics (one per CSV file of an export), each on its own
// clock -- irregular steps, several rates -- put on the control-period grid that identify fits on
// (tuning/identify.h). Plain data, no I/O; the log-map reader (experiments/io/log_map.h) fills it.
//
// The rule (the paper is silent; README "Logs from other tools"):
//   grid      t_k = t_0 + k h, t_0 = the latest first sample over all channels, up to the earliest
//             last sample;
//   states    (kInterpolate) linear interpolation between the two samples around t_k (a sample at
//             t_k exactly is taken as it is), when one of them lies within h/2 of t_k; otherwise
//             (a topic slower than the grid, between its samples) the row leaves the channel
//             unobserved (NaN): interpolated values would carry the same noise twice, and the
//             fit's standard errors, which take every row's noise as independent, would be too
//             small (measured with interpolated rows: mass errors up to 5.8 standard errors over
//             six seeds of a 6 s flight with a 50 Hz position on a 100 Hz grid);
//   inputs    (kHold) zero-order hold: the latest sample at or before t_k + h/2. The half period
//             absorbs a logger's clock jitter (a command logged 0.2 ms after the period began
//             still belongs to that period), and it is what the simulator's own log means: row k's
//             input acts over [t_k, t_k + h);
//   gaps      two consecutive samples of a channel farther apart than max_gap_s leave every grid
//             time strictly between them (by more than 1e-9 h, the rounding of t_0 + k h) out; the grid is cut there into pieces
//             (FlightLog::piece_starts), which identify fits separately instead of failing.
// Throws std::invalid_argument for invalid options or channels (the message names the channel).
#pragma once

#include <cstddef>
#include <string>
#include <vector>

namespace quadtune {

enum class ResampleRule {
  kInterpolate,  // a state: linear interpolation
  kHold,         // an input: zero-order hold of the latest sample at or before t_k + h/2
};

struct LogChannel {
  std::string name;        // for messages: "position.csv: x_meas"
  std::vector<double> t;   // sample times (s), finite and strictly increasing, at least 1
  std::vector<double> v;   // sample values, as many as t, finite
  ResampleRule rule = ResampleRule::kInterpolate;
};

struct ResampleOptions {
  double control_period_s = 0.01;  // h (s), > 0
  // Largest step between two samples of a channel that is not a gap (s), >= h. Default 0.05 s:
  // 5 periods at 100 Hz, over which linear interpolation of a position moving at 2 m/s^2 errs by
  // at most 0.6 mm (a^2 dt^2 / 8), below any position sensor's noise.
  double max_gap_s = 0.05;
  bool IsValid(std::string* error) const;
};

struct ResampledLog {
  std::vector<double> t;                    // the grid times kept (s)
  std::vector<std::vector<double>> values;  // per channel (in the order given), one per time
  std::vector<std::size_t> piece_starts;    // rows that start a piece after a gap (row 0 not listed)
  std::size_t grid_points_dropped = 0;      // grid times inside gaps
};

// The channels on the grid, by the rule above. Throws std::invalid_argument when the options or a
// channel are invalid, or the channels share no time span of at least one period.
ResampledLog resample_log(const std::vector<LogChannel>& channels, const ResampleOptions& options);

}  // namespace quadtune

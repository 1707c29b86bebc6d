// Logs as they come: a log map (`[log]` in a map file given by `quadtune identify --map`, or in the
// experiment file) says which columns of one or more CSV files (one per topic of an export, joined
// on time) are time, states and inputs, and in which units; the files are read through the CSV
// reader (experiments/io/csv.h) and put on the control-period grid by sim/log_resample.h.
//
// The [log] keys (README "Logs from other tools"; docs/examples/log-map.toml):
//   time           the time column, the same name in every file (default "t")
//   time_unit      "s" | "ms" | "us" (default "s")
//   position_unit  "m" | "mm": x, y, z and (per second) vx, vy, vz (default "m")
//   angle_unit     "rad" | "deg": phi, theta, psi and (per second) p, q, r (default "rad")
//   frame          "flu" (the paper's: z up, body x forward, y left) | "frd" (PX4, ROS NED: north-
//                  east-down world, forward-right-down body; y, z, theta, psi, vy, vz, q, r,
//                  tau_theta, tau_psi change sign) (default "flu")
//   x y z phi theta psi         column names of the observed pose (all six, or a quaternion for
//                               the angles); with vx vy vz p q r as well the log holds the whole
//                               state and is fitted as `--columns true`, else as measured
//   quaternion     [w, x, y, z] column names of the attitude quaternion (body to world, Hamilton),
//                  instead of phi, theta, psi; turned into the ZYX Euler angles of eq. (3)
//   T tau_phi tau_theta tau_psi column names of the inputs (N, N m) -- or:
//   rotors         [r1, r2, r3, r4] column names of the rotor commands, in the mixer's order
//                  (sim/mixer.h), mixed with the experiment's plant.rotor_layout, arm_length,
//                  thrust and drag coefficients (and command_to_speed)
//   rotor_unit     "rad/s" | "rpm" | "command" (normalised 0..1, through plant.command_to_speed)
//   max_gap        seconds between two samples of a column beyond which the log is cut into
//                  pieces (default 0.05 s, sim/log_resample.h)
// Angles are unwrapped (a jump of more than pi between samples is taken as a wrap) before they
// are resampled. Errors are ConfigError "file:line: key: found X, expected Y" naming the map file
// and key, or the CSV file, line and column (with its map key); nothing is read half.
#pragma once

#include <array>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include <toml++/toml.h>

#include "sim/flight_log.h"
#include "sim/mixer.h"

namespace quadtune {

enum class RotorUnit { kRadPerS, kRpm, kCommand };

struct LogMap {
  std::string source;        // the map file (messages: "map.toml:4: log.x")
  std::string time = "t";    // the time column
  double time_unit_s = 1.0;  // seconds per unit of the time column
  double position_unit_m = 1.0;
  double angle_unit_rad = 1.0;
  bool frd = false;
  std::array<std::string, 12> state;      // column per state component ("" unmapped)
  std::array<std::string, 4> quaternion;  // w x y z ("" unmapped)
  std::array<std::string, 4> inputs;      // T, tau_phi, tau_theta, tau_psi ("" unmapped)
  std::array<std::string, 4> rotors;      // rotor 1..4 ("" unmapped)
  RotorUnit rotor_unit = RotorUnit::kRadPerS;
  double max_gap_s = 0.05;

  // What the mapped state columns observe: all 12 -> true, the 6 of the pose -> measured.
  LogColumns columns() const;
  bool rotor_inputs() const { return !rotors[0].empty(); }
};

// The [log] table `log` of `file` (a map file or an experiment), checked: every key known, units
// and frames among the allowed, the pose and one kind of input mapped. Throws ConfigError.
LogMap read_log_map(const toml::table& log, const std::string& file);
// The map of a file given by --map: its [log] table. Throws ConfigError.
LogMap read_log_map_file(const std::filesystem::path& file);
// The map of quadtune's own timeseries.csv (docs/outputs.md): t in s, the true state x..r or the
// measured x_meas..psi_meas, T and tau_*.
LogMap timeseries_log_map(LogColumns columns);

struct MappedLogOptions {
  double control_period_s = 0.01;  // the experiment's h (s)
  int integration_substeps = 4;    // copied into the FlightLog
  RotorParams rotors{};            // the mixer for rotor commands (the experiment's plant.* keys)
  long min_rows = 2;               // no piece (between gaps) of this many rows is an error
};

// Reads `files` by `map` and resamples them onto the grid t_0 + k h (sim/log_resample.h). Throws
// ConfigError naming the file, the line and the column (with its map key).
FlightLog read_mapped_log(const std::vector<std::filesystem::path>& files, const LogMap& map,
                          const MappedLogOptions& options);

// The header cells of a CSV file, for messages and for choosing the columns. Throws ConfigError.
std::vector<std::string> csv_header(const std::filesystem::path& file);

// What `quadtune identify` reads, and how it decides:
//   a map from --map, else the [log] table of the experiment file, else the timeseries.csv names
//   (one file; its t must then step by the control period exactly, experiments/io/flight_log.h);
//   columns "auto": true when the map (or the file's header) has the whole state, else measured,
//   with a note saying so; "true" or "measured" as asked ("true" on a log of the pose alone is an
//   error naming the missing columns).
struct IdentifyLogRequest {
  std::vector<std::filesystem::path> files;
  std::filesystem::path map_file;        // --map, or empty
  const toml::table* experiment_log = nullptr;  // the experiment's [log] table, or null
  std::string experiment_file;           // for messages about it
  std::string columns = "auto";          // auto | true | measured
  MappedLogOptions options;
};
struct IdentifyLog {
  FlightLog log;
  LogColumns columns = LogColumns::kTrue;
  std::string map;   // where the map came from: the map file, "<experiment> [log]" or "" (none)
  std::string note;  // a line for stderr when the columns were chosen automatically, else ""
};
// Throws ConfigError naming the file, line, column and map key.
IdentifyLog read_identify_log(const IdentifyLogRequest& request);

}  // namespace quadtune

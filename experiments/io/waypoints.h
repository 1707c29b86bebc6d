// Waypoint files: a CSV (experiments/io/csv.h states the format) with a header naming t, x, y, z,
// psi (s, m, m, m, rad; any order, other columns ignored), then one row per waypoint. Rejected,
// with ConfigError "file:line: column: found X, expected Y": what the CSV reader refuses, a cell
// that is not a finite decimal number, times that do not increase strictly, consecutive waypoints
// whose difference overflows, fewer than 2 waypoints.
#pragma once

#include <filesystem>
#include <string>
#include <string_view>
#include <vector>

#include "experiments/io/config_error.h"
#include "sim/trajectory.h"

namespace quadtune {

// Waypoints and the line of the file each came from.
struct WaypointRows {
  std::vector<Waypoint> points;
  std::vector<long> lines;
};

// The waypoints of `text`, the bytes of the CSV `file` (the name messages show).
WaypointRows parse_waypoint_rows(std::string_view text, const std::string& file);

// Reads a waypoint CSV file (a regular file within the CSV size limit).
std::vector<Waypoint> read_waypoints_csv(const std::filesystem::path& file);

}  // namespace quadtune

// The paper's figures regenerated from quadtune's own data (gnuplot scripts over timeseries.csv
// and summary.csv): per trajectory, the 3D path with the reference (paper Fig. 2, 10), positions
// (3, 11), position errors (4, 12), Euler angles with references (5, 13), attitude errors (6, 14),
// control signals (7, 15), metric bars with intervals (8, 16) and the cumulative IAC (9, 17). One
// colour per controller across every figure; axes carry units.
#pragma once

#include <filesystem>
#include <string>
#include <vector>

namespace quadtune {

// The colour of a controller in every quadtune figure.
std::string controller_colour(const std::string& controller);

struct FigureSeries {
  std::string controller;  // pid, fuzzy_pid, fel
  std::string timeseries;  // path of its timeseries.csv, relative to the figure folder
};

// Draws the eight figures of one trajectory into `dir` as <prefix>_path3d.png, _positions.png,
// _position_errors.png, _angles.png, _attitude_errors.png, _controls.png, _metrics.png and
// _cumulative_iac.png. `summary` is a summary.csv (relative to dir) for the metric bars.
// `h` is the control period (s). Returns the names written; `errors` collects what failed.
std::vector<std::string> draw_trajectory_figures(const std::filesystem::path& dir, const std::string& prefix,
                                                 const std::string& title,
                                                 const std::vector<FigureSeries>& series,
                                                 const std::string& summary, double h,
                                                 std::vector<std::string>& errors);

}  // namespace quadtune

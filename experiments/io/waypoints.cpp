#include "experiments/io/waypoints.h"

#include <cmath>

#include "experiments/io/csv.h"
#include "experiments/io/input_file.h"
#include "sim/keys.h"

namespace quadtune {

WaypointRows parse_waypoint_rows(std::string_view text, const std::string& f) {
  static constexpr const char* kCols[5] = {"t", "x", "y", "z", "psi"};
  CsvReader in(text, f, {kCols, kCols + 5}, "a header naming t, x, y, z, psi (s, m, m, m, rad)");
  WaypointRows out;
  while (in.next_row()) {
    double v[5];
    for (std::size_t c = 0; c < 5; ++c) v[c] = in.number(c);
    Waypoint w{v[0], {v[1], v[2], v[3]}, v[4]};
    if (!out.points.empty()) {
      const Waypoint& p = out.points.back();
      if (!(w.t > p.t))
        throw ConfigError(in.at() + "t: found t = " + number_text(w.t) + " after t = " + number_text(p.t) +
                          ", expected times that increase strictly");
      // What the trajectory derives from two consecutive waypoints must be finite too.
      if (!std::isfinite(w.t - p.t))
        throw ConfigError(in.at() + "t: found " + number_text(w.t) + " after " + number_text(p.t) +
                          ", expected a finite leg duration");
      for (int c = 0; c < 4; ++c) {
        const double a = c < 3 ? p.pos[c] : p.psi, b = c < 3 ? w.pos[c] : w.psi;
        if (!std::isfinite(b - a))
          throw ConfigError(in.at() + kCols[c + 1] + ": found " + number_text(b) + " after " +
                            number_text(a) + ", expected a finite difference to the previous waypoint");
      }
    }
    out.points.push_back(w);
    out.lines.push_back(in.line());
  }
  if (out.points.size() < 2)
    throw ConfigError(f + ":" + std::to_string(in.last_line()) + ": found " +
                      std::to_string(out.points.size()) + " waypoints, expected at least 2");
  return out;
}

std::vector<Waypoint> read_waypoints_csv(const std::filesystem::path& file) {
  return parse_waypoint_rows(read_csv_file(file, "a waypoint CSV"), file.string()).points;
}

}  // namespace quadtune

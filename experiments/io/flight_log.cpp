#include "experiments/io/flight_log.h"

#include <charconv>
#include <cmath>
#include <fstream>
#include <limits>
#include <sstream>
#include <stdexcept>
#include <string_view>
#include <vector>

#include "experiments/io/config.h"

namespace quadtune {

namespace {

// The shortest text that reads back as v (what timeseries.csv holds).
std::string num(double v) {
  char buf[32];
  const auto r = std::to_chars(buf, buf + sizeof buf, v);
  return std::string(buf, r.ptr);
}

std::string_view trim(std::string_view s) {
  while (!s.empty() && (s.front() == ' ' || s.front() == '\t')) s.remove_prefix(1);
  while (!s.empty() && (s.back() == ' ' || s.back() == '\t')) s.remove_suffix(1);
  return s;
}

// A cell as the message shows it: quoted, at most 40 characters.
std::string shown(std::string_view cell) {
  std::string s(cell.substr(0, 40));
  return "\"" + s + (cell.size() > 40 ? "...\"" : "\"");
}

void split(std::string_view line, std::vector<std::string_view>& cells) {
  cells.clear();
  std::size_t at = 0;
  for (;;) {
    const std::size_t comma = line.find(',', at);
    cells.push_back(trim(line.substr(at, comma == std::string_view::npos ? std::string_view::npos : comma - at)));
    if (comma == std::string_view::npos) break;
    at = comma + 1;
  }
}

}  // namespace

bool FlightLogReadOptions::IsValid(std::string* error) const {
  auto fail = [&](const std::string& m) {
    if (error) *error = m;
    return false;
  };
  if (!(std::isfinite(control_period_s) && control_period_s > 0.0))
    return fail("control_period must be finite and > 0 (s), got " + num(control_period_s));
  if (integration_substeps < 1 || integration_substeps > 100000)
    return fail("integration_substeps must be in [1, 100000], got " + std::to_string(integration_substeps));
  if (min_rows < 2) return fail("min_rows must be >= 2, got " + std::to_string(min_rows));
  return true;
}

FlightLog read_flight_log_csv(const std::filesystem::path& file, const FlightLogReadOptions& options) {
  std::string err;
  if (!options.IsValid(&err)) throw std::invalid_argument("read_flight_log_csv: " + err);
  const std::string f = file.string();
  const std::string text = read_csv_file(file, "a timeseries.csv flight log");  // a regular file within the CSV size limit
  std::string_view rest(text);
  if (rest.substr(0, 3) == "\xEF\xBB\xBF") rest.remove_prefix(3);  // UTF-8 byte-order mark

  // Lines, without their LF or CRLF.
  std::vector<std::string_view> lines;
  while (!rest.empty()) {
    const std::size_t nl = rest.find('\n');
    std::string_view line = rest.substr(0, nl);
    if (!line.empty() && line.back() == '\r') line.remove_suffix(1);
    lines.push_back(line);
    if (nl == std::string_view::npos) break;
    rest.remove_prefix(nl + 1);
  }
  while (!lines.empty() && trim(lines.back()).empty()) lines.pop_back();  // trailing empty lines
  if (lines.empty()) throw ConfigError(f + ":1: found an empty file, expected a header row");

  // The columns read: t, the 12 state components (true) or the 6 measured ones, the 4 inputs.
  const bool measured = options.columns == LogColumns::kMeasured;
  static constexpr const char* kTrueNames[12] = {"x", "y", "z", "vx", "vy", "vz", "phi", "theta", "psi", "p", "q", "r"};
  static constexpr const char* kMeasNames[6] = {"x_meas", "y_meas", "z_meas", "phi_meas", "theta_meas", "psi_meas"};
  static constexpr int kMeasIndex[6] = {kX, kY, kZ, kPhi, kTheta, kPsi};
  static constexpr const char* kInputNames[4] = {"T", "tau_phi", "tau_theta", "tau_psi"};
  struct Wanted { std::string name; int target; };  // target: -1 t, 0..11 state, 100+a input a
  std::vector<Wanted> wanted = {{"t", -1}};
  if (measured) {
    for (int i = 0; i < 6; ++i) wanted.push_back({kMeasNames[i], kMeasIndex[i]});
  } else {
    for (int i = 0; i < 12; ++i) wanted.push_back({kTrueNames[i], i});
  }
  for (int a = 0; a < 4; ++a) wanted.push_back({kInputNames[a], 100 + a});

  std::vector<std::string_view> cells;
  split(lines[0], cells);
  const std::size_t n_cells = cells.size();
  std::vector<std::size_t> at(wanted.size());
  for (std::size_t w = 0; w < wanted.size(); ++w) {
    std::size_t found = n_cells;
    for (std::size_t c = 0; c < n_cells; ++c) {
      if (cells[c] != wanted[w].name) continue;
      if (found != n_cells)
        throw ConfigError(f + ":1: " + wanted[w].name + ": found the column twice (header cells " + std::to_string(found + 1) +
                          " and " + std::to_string(c + 1) + "), expected it once");
      found = c;
    }
    if (found == n_cells)
      throw ConfigError(f + ":1: " + wanted[w].name + ": found no such column in the header, expected the timeseries.csv columns of " +
                        "`quadtune simulate` (t, " + (measured ? "x_meas..psi_meas" : "x..r") + ", T, tau_phi, tau_theta, tau_psi)");
    at[w] = found;
  }

  FlightLog log;
  log.control_period_s = options.control_period_s;
  log.integration_substeps = options.integration_substeps;
  const double h = options.control_period_s;
  const double nan = std::numeric_limits<double>::quiet_NaN();
  for (std::size_t li = 1; li < lines.size(); ++li) {
    const std::string where = f + ":" + std::to_string(li + 1) + ": ";
    if (trim(lines[li]).empty())
      throw ConfigError(where + "found an empty line, expected " + std::to_string(n_cells) + " cells as in the header");
    split(lines[li], cells);
    if (cells.size() != n_cells)
      throw ConfigError(where + "found " + std::to_string(cells.size()) + " cells, expected " + std::to_string(n_cells) + " as in the header");
    StateVector s = StateVector::Constant(nan);
    ControlInput u;
    double t = 0.0;
    for (std::size_t w = 0; w < wanted.size(); ++w) {
      std::string_view cell = cells[at[w]];
      const std::string& col = wanted[w].name;
      if (cell.empty()) throw ConfigError(where + col + ": found an empty cell, expected a finite number");
      std::string_view digits = cell;
      if (digits.front() == '+') digits.remove_prefix(1);
      double v = 0.0;
      const auto r = std::from_chars(digits.data(), digits.data() + digits.size(), v);
      if (r.ec == std::errc::result_out_of_range)
        throw ConfigError(where + col + ": found " + shown(cell) + ", expected a finite number (out of the double range)");
      if (r.ec != std::errc() || r.ptr != digits.data() + digits.size())
        throw ConfigError(where + col + ": found " + shown(cell) + ", expected a number");
      if (!std::isfinite(v)) throw ConfigError(where + col + ": found " + shown(cell) + ", expected a finite number");
      const int target = wanted[w].target;
      if (target == -1) t = v;
      else if (target >= 100) (target == 100 ? u.thrust_N : u.torque_Nm[target - 101]) = v;
      else s[target] = v;
    }
    if (!log.t.empty()) {
      const double prev = log.t.back();
      const double tol = 1e-9 * h + 4.0 * std::numeric_limits<double>::epsilon() * std::abs(t);
      if (!(t > prev))
        throw ConfigError(where + "t: found " + num(t) + " after " + num(prev) + ", expected t increasing by the control period " +
                          num(h) + " s");
      if (!(std::abs((t - prev) - h) <= tol))
        throw ConfigError(where + "t: found " + num(t) + " after " + num(prev) + " (a step of " + num(t - prev) +
                          " s), expected a step of the control period " + num(h) + " s");
    }
    log.t.push_back(t);
    log.state.push_back(s);
    log.input.push_back(u);
  }
  if (static_cast<long>(log.t.size()) < options.min_rows)
    throw ConfigError(f + ":" + std::to_string(lines.size()) + ": found " + std::to_string(log.t.size()) +
                      " data rows, expected at least " + std::to_string(options.min_rows) + " (one shooting segment)");
  return log;
}

}  // namespace quadtune

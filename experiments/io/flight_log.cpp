#include "experiments/io/flight_log.h"

#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>
#include <vector>

#include "experiments/io/csv.h"
#include "sim/keys.h"

namespace quadtune {

namespace {

// The words of this reader's messages about numeric cells (flight_log.h).
const CsvNumberWords kNumberWords = {"a finite number", "a number", "a finite number",
                                     "a finite number (out of the double range)"};

}  // namespace

bool FlightLogReadOptions::IsValid(std::string* error) const {
  auto fail = [&](const std::string& m) {
    if (error) *error = m;
    return false;
  };
  if (!(std::isfinite(control_period_s) && control_period_s > 0.0))
    return fail("control_period must be finite and > 0 (s), got " + number_text(control_period_s));
  if (integration_substeps < 1 || integration_substeps > 100000)
    return fail("integration_substeps must be in [1, 100000], got " + std::to_string(integration_substeps));
  if (min_rows < 2) return fail("min_rows must be >= 2, got " + std::to_string(min_rows));
  return true;
}

FlightLog read_flight_log_csv(const std::filesystem::path& file, const FlightLogReadOptions& options) {
  std::string err;
  if (!options.IsValid(&err)) throw std::invalid_argument("read_flight_log_csv: " + err);
  // The columns read: t, the 12 state components (true) or the 6 measured ones, the 4 inputs.
  const bool measured = options.columns == LogColumns::kMeasured;
  static constexpr const char* kMeasNames[6] = {"x_meas",   "y_meas",     "z_meas",
                                                "phi_meas", "theta_meas", "psi_meas"};
  static constexpr int kMeasIndex[6] = {kX, kY, kZ, kPhi, kTheta, kPsi};
  std::vector<std::string> names = {"t"};
  std::vector<int> target = {-1};  // -1 t, 0..11 state, 100+a input a
  for (int i = 0; i < (measured ? 6 : 12); ++i) {
    names.push_back(measured ? kMeasNames[i] : kStateNames[i]);
    target.push_back(measured ? kMeasIndex[i] : i);
  }
  for (int a = 0; a < 4; ++a) {
    names.push_back(kInputNames[a]);
    target.push_back(100 + a);
  }
  CsvReader in =
      CsvReader::open(file, "a timeseries.csv flight log", names,
                      std::string("a header naming the timeseries.csv columns of `quadtune simulate` (t, ") +
                          (measured ? "x_meas..psi_meas" : "x..r") + ", T, tau_phi, tau_theta, tau_psi)");

  FlightLog log;
  log.control_period_s = options.control_period_s;
  log.integration_substeps = options.integration_substeps;
  const double h = options.control_period_s;
  const double nan = std::numeric_limits<double>::quiet_NaN();
  while (in.next_row()) {
    StateVector s = StateVector::Constant(nan);
    ControlInput u;
    double t = 0.0;
    for (std::size_t w = 0; w < names.size(); ++w) {
      const double v = in.number(w, kNumberWords);
      if (target[w] == -1)
        t = v;
      else if (target[w] >= 100)
        (target[w] == 100 ? u.thrust_N : u.torque_Nm[target[w] - 101]) = v;
      else
        s[target[w]] = v;
    }
    if (!log.t.empty()) {
      const double prev = log.t.back();
      const double tol = 1e-9 * h + 4.0 * std::numeric_limits<double>::epsilon() * std::abs(t);
      if (!(t > prev))
        throw ConfigError(in.at() + "t: found " + number_text(t) + " after " + number_text(prev) +
                          ", expected t increasing by the control period " + number_text(h) + " s");
      if (!(std::abs((t - prev) - h) <= tol))
        throw ConfigError(in.at() + "t: found " + number_text(t) + " after " + number_text(prev) +
                          " (a step of " + number_text(t - prev) +
                          " s), expected a step of the control period " + number_text(h) + " s");
    }
    log.t.push_back(t);
    log.state.push_back(s);
    log.input.push_back(u);
  }
  if (static_cast<long>(log.t.size()) < options.min_rows)
    throw ConfigError(in.file() + ":" + std::to_string(in.last_line()) + ": found " +
                      std::to_string(log.t.size()) + " data rows, expected at least " +
                      std::to_string(options.min_rows) + " (one shooting segment)");
  return log;
}

}  // namespace quadtune

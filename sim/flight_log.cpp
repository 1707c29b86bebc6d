#include "sim/flight_log.h"

#include <cmath>
#include <limits>

#include "sim/keys.h"

namespace quadtune {
namespace {

bool positive(double v) { return std::isfinite(v) && v > 0.0; }

}  // namespace

bool FlightLog::IsValid(LogColumns columns, std::string* error) const {
  if (!positive(control_period_s))
    return fail(error, "control_period must be finite and > 0 (s), got " + number_text(control_period_s));
  if (integration_substeps < 1 || integration_substeps > 100000)
    return fail(error,
                "integration_substeps must be in [1, 100000], got " + std::to_string(integration_substeps));
  if (state.size() != t.size() || input.size() != t.size())
    return fail(error, "log has " + std::to_string(t.size()) + " times, " + std::to_string(state.size()) +
                           " states and " + std::to_string(input.size()) + " inputs; expected equal counts");
  const double h = control_period_s;
  for (std::size_t i = 0; i < piece_starts.size(); ++i)
    if (piece_starts[i] == 0 || piece_starts[i] >= t.size() || (i > 0 && piece_starts[i] <= piece_starts[i - 1]))
      return fail(error, "piece_starts[" + std::to_string(i) + "] = " + std::to_string(piece_starts[i]) +
                             " must increase inside (0, " + std::to_string(t.size()) + ")");
  std::size_t next_piece = 0;  // index into piece_starts
  for (std::size_t k = 0; k < t.size(); ++k) {
    const std::string row = "row " + std::to_string(k);
    if (!std::isfinite(t[k])) return fail(error, row + ": t must be finite, got " + number_text(t[k]));
    const bool starts_piece = next_piece < piece_starts.size() && piece_starts[next_piece] == k;
    if (starts_piece) {
      ++next_piece;
      if (!(t[k] - t[k - 1] > h))
        return fail(error, row + ": a piece after a gap must start more than the control period " +
                               number_text(h) + " s after the last, got " + number_text(t[k - 1]) + " -> " +
                               number_text(t[k]));
    } else if (k > 0) {
      const double dt = t[k] - t[k - 1];
      const double tol = 1e-9 * h + 4.0 * std::numeric_limits<double>::epsilon() * std::abs(t[k]);
      if (!(std::abs(dt - h) <= tol))
        return fail(error, row + ": t must step by the control period " + number_text(h) + " s, got " +
                               number_text(t[k - 1]) + " -> " + number_text(t[k]));
    }
    const ControlInput& u = input[k];
    if (!std::isfinite(u.thrust_N) || !std::isfinite(u.torque_Nm[0]) || !std::isfinite(u.torque_Nm[1]) ||
        !std::isfinite(u.torque_Nm[2]))
      return fail(error, row + ": inputs T, tau_phi, tau_theta, tau_psi must be finite");
    for (int i = 0; i < 12; ++i) {
      const bool observed = columns == LogColumns::kTrue || i == kX || i == kY || i == kZ || i == kPhi ||
                            i == kTheta || i == kPsi;
      const bool unobserved = columns == LogColumns::kMeasured && std::isnan(state[k][i]);
      if (observed && !unobserved && !std::isfinite(state[k][i]))
        return fail(error, row + ": state component " + std::to_string(i) + " must be finite, got " +
                               number_text(state[k][i]));
    }
  }
  return true;
}

}  // namespace quadtune

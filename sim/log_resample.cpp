#include "sim/log_resample.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>

#include "sim/keys.h"

namespace quadtune {

bool ResampleOptions::IsValid(std::string* error) const {
  auto fail = [&](const std::string& m) {
    if (error) *error = m;
    return false;
  };
  if (!(std::isfinite(control_period_s) && control_period_s > 0.0))
    return fail("control_period must be finite and > 0 (s), got " + number_text(control_period_s));
  if (!(std::isfinite(max_gap_s) && max_gap_s >= control_period_s))
    return fail("max_gap must be finite and >= the control period " + number_text(control_period_s) +
                " s, got " + number_text(max_gap_s));
  return true;
}

namespace {

void check_channel(const LogChannel& c) {
  auto bad = [&](const std::string& m) { throw std::invalid_argument("resample_log: " + c.name + ": " + m); };
  if (c.t.empty()) bad("no samples");
  if (c.v.size() != c.t.size())
    bad(std::to_string(c.t.size()) + " times but " + std::to_string(c.v.size()) + " values");
  for (std::size_t j = 0; j < c.t.size(); ++j) {
    if (!std::isfinite(c.t[j]) || !std::isfinite(c.v[j]))
      bad("sample " + std::to_string(j) + " is not finite");
    if (j > 0 && !(c.t[j] > c.t[j - 1]))
      bad("sample " + std::to_string(j) + ": time " + number_text(c.t[j]) + " after " + number_text(c.t[j - 1]) +
          ", expected strictly increasing times");
  }
}

// Channel c on the grid t0 + k h, k < n: values, and the grid times that fall in one of its gaps.
void channel_on_grid(const LogChannel& c, double t0, double h, double max_gap, std::size_t n,
                     std::vector<double>& out, std::vector<char>& dropped) {
  out.assign(n, 0.0);
  const std::size_t last = c.t.size() - 1;
  const double eps = 1e-9 * h;  // a grid time this close to a sample is at the sample (rounding of t0 + k h)
  std::size_t j = 0;
  for (std::size_t k = 0; k < n; ++k) {
    const double tk = t0 + static_cast<double>(k) * h;
    if (c.rule == ResampleRule::kHold) {
      while (j < last && c.t[j + 1] <= tk + 0.5 * h) ++j;
      out[k] = c.v[j];
      if (j < last && c.t[j + 1] - c.t[j] > max_gap && tk > c.t[j] + eps) dropped[k] = 1;
      continue;
    }
    while (j < last && c.t[j + 1] <= tk) ++j;
    if (c.t[j] == tk || j == last) {  // j == last: tk is the last sample (tk <= the end)
      out[k] = c.v[j];
      continue;
    }
    const double dt = c.t[j + 1] - c.t[j];
    if (dt > max_gap && tk > c.t[j] + eps && tk < c.t[j + 1] - eps) dropped[k] = 1;
    // Observed only within half a period of a sample: a slower topic leaves rows between its
    // samples unobserved (NaN) instead of inventing correlated values there.
    if (std::min(tk - c.t[j], c.t[j + 1] - tk) > 0.5 * h + eps) {
      out[k] = std::numeric_limits<double>::quiet_NaN();
      continue;
    }
    const double w = (tk - c.t[j]) / dt;
    out[k] = c.v[j] + w * (c.v[j + 1] - c.v[j]);
  }
}

}  // namespace

ResampledLog resample_log(const std::vector<LogChannel>& channels, const ResampleOptions& options) {
  std::string err;
  if (!options.IsValid(&err)) throw std::invalid_argument("resample_log: " + err);
  if (channels.empty()) throw std::invalid_argument("resample_log: no channels");
  double t0 = -std::numeric_limits<double>::infinity(), t_end = std::numeric_limits<double>::infinity();
  for (const auto& c : channels) {
    check_channel(c);
    t0 = std::max(t0, c.t.front());
    t_end = std::min(t_end, c.t.back());
  }
  const double h = options.control_period_s;
  if (!(t_end - t0 >= h))
    throw std::invalid_argument("resample_log: the channels share " + number_text(std::max(0.0, t_end - t0)) +
                                " s (from " + number_text(t0) + " to " + number_text(t_end) +
                                " s), less than one control period " + number_text(h) + " s");
  // Grid times up to t_end, allowing for the rounding of t0 + k h.
  const auto n = static_cast<std::size_t>(std::floor((t_end - t0) / h * (1.0 + 1e-12))) + 1;
  std::vector<char> dropped(n, 0);
  std::vector<std::vector<double>> grid(channels.size());
  for (std::size_t c = 0; c < channels.size(); ++c)
    channel_on_grid(channels[c], t0, h, options.max_gap_s, n, grid[c], dropped);

  ResampledLog out;
  out.values.resize(channels.size());
  std::size_t previous = n;  // the last grid index kept
  for (std::size_t k = 0; k < n; ++k) {
    if (dropped[k]) {
      ++out.grid_points_dropped;
      continue;
    }
    if (previous != n && previous + 1 != k) out.piece_starts.push_back(out.t.size());
    previous = k;
    out.t.push_back(t0 + static_cast<double>(k) * h);
    for (std::size_t c = 0; c < channels.size(); ++c) out.values[c].push_back(grid[c][k]);
  }
  return out;
}

}  // namespace quadtune

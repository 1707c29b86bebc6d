#include "sim/metrics.h"

#include <cmath>
#include <limits>

namespace quadtune {

double ChannelMetrics::operator[](int i) const {
  switch (i) {
    case 0: return rmse;
    case 1: return mae;
    case 2: return iae;
    case 3: return ise;
    case 4: return itae;
    case 5: return itse;
    case 6: return iac;
    default: return std::numeric_limits<double>::quiet_NaN();
  }
}

Metrics MetricsAccumulator::finish(double h) const {
  Metrics m;
  m.rows = n_;
  const double nan = std::numeric_limits<double>::quiet_NaN();
  for (int c = 0; c < kNumChannels; ++c) {
    ChannelMetrics& r = m.channel[c];
    if (n_ == 0) {
      r = {nan, nan, nan, nan, nan, nan, nan};
      continue;
    }
    r.rmse = std::sqrt(s_sq_[c] / n_);
    r.mae = s_abs_[c] / n_;
    r.iae = h * s_abs_[c];
    r.ise = h * s_sq_[c];
    r.itae = h * s_tabs_[c];
    r.itse = h * s_tsq_[c];
    r.iac = (c == kChX || c == kChY) ? nan : h * s_u_[c];
  }
  return m;
}

Metrics Metrics::undefined(long rows) {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  Metrics m;
  for (auto& c : m.channel) c = {nan, nan, nan, nan, nan, nan, nan};
  m.rows = rows;
  return m;
}

}  // namespace quadtune

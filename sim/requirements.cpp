#include "sim/requirements.h"

#include <algorithm>
#include <cmath>
#include <limits>

namespace quadtune {

namespace {
constexpr double kRequirementNan = std::numeric_limits<double>::quiet_NaN();
constexpr bool is_step_response_channel(int c) { return c == kChX || c == kChY || c == kChZ || c == kChPsi; }
}  // namespace

std::string_view requirement_channel_name(int channel) {
  return channel == kChAll ? kAllChannelName : kChannelNames[channel];
}

bool is_step_metric(int metric) {
  return metric == kReqRise || metric == kReqOvershoot || metric == kReqSettle;
}

bool requirement_applies(int metric, int channel) {
  switch (metric) {
    case kReqPeak: return channel >= 0 && channel < kNumChannels;
    case kReqSat:
      return channel == kChZ || channel == kChPhi || channel == kChTheta || channel == kChPsi ||
             channel == kChAll;
    case kReqTiltSat:
    case kReqPeakTilt:
    case kReqMinAlt: return channel == kChAll;
    case kReqRise:
    case kReqOvershoot:
    case kReqSettle: return channel >= 0 && channel < kNumChannels && is_step_response_channel(channel);
    default: return false;
  }
}

bool RequirementMetrics::has_row(int metric, int channel) const {
  if (!requirement_applies(metric, channel)) return false;
  return !is_step_metric(metric) || stepped[channel];
}

RequirementMetrics RequirementMetrics::undefined() const {
  RequirementMetrics m = *this;
  for (auto& row : m.value) row.fill(kRequirementNan);
  return m;
}

// Row k0 (the first with t_k >= t0): which channels have a step, and their D.
void RequirementAccumulator::start_steps(const RequirementSample& s) {
  step_started_ = true;
  for (int c = 0; c < kNumChannels; ++c) {
    if (!is_step_response_channel(c)) continue;
    // The jump of the reference at t0; at the first row (hover, or a step at t = 0) the jump from
    // the initial state y(0) = r - e.
    const double before = n_ > 0 ? prev_ref_[c] : s.ref[c] - s.e[c];
    const double d = s.e[c];
    if (!(std::abs(s.ref[c] - before) >= kMinStep && std::abs(d) >= kMinStep)) continue;
    Step& st = step_[c];
    st.active = true;
    st.d = d;
  }
}

void RequirementAccumulator::add(const RequirementSample& s) {
  if (t0_ && !step_started_ && s.t >= *t0_) start_steps(s);
  for (int c = 0; c < kNumChannels; ++c) {
    peak_[c] = std::max(peak_[c], std::abs(s.e[c]));
    Step& st = step_[c];
    if (!st.active) continue;
    const double p = 1.0 - s.e[c] / st.d;  // fraction of the step covered
    if (st.t_low < 0.0 && p >= kRiseLow) st.t_low = s.t;
    if (st.t_high < 0.0 && p >= kRiseHigh) st.t_high = s.t;
    st.max_over = std::max(st.max_over, p - 1.0);
    st.last_out = std::abs(s.e[c]) > kSettleBand * std::abs(st.d);
    if (st.last_out) st.t_out = s.t;
  }
  bool any = false;
  for (int i = 0; i < 4; ++i) {
    clipped_[i] += s.clipped[i];
    any = any || s.clipped[i];
  }
  any_clipped_ += any;
  tilt_clipped_ += s.tilt_clipped;
  // acos is decreasing: the peak tilt is acos of the lowest cos(phi) cos(theta), taken at the end.
  min_cos_tilt_ = n_ == 0 ? s.cos_tilt : std::min(min_cos_tilt_, s.cos_tilt);
  min_alt_ = n_ == 0 ? s.z : std::min(min_alt_, s.z);
  prev_ref_ = s.ref;
  ++n_;
}

RequirementMetrics RequirementAccumulator::finish() const {
  RequirementMetrics m;
  for (auto& row : m.value) row.fill(kRequirementNan);
  for (int c = 0; c < kNumChannels; ++c) m.stepped[c] = step_[c].active;
  if (n_ == 0) return m;
  const double n = static_cast<double>(n_);
  for (int c = 0; c < kNumChannels; ++c) m.value[kReqPeak][c] = peak_[c];
  const int sat_channel[4] = {kChZ, kChPhi, kChTheta, kChPsi};
  for (int i = 0; i < 4; ++i) m.value[kReqSat][sat_channel[i]] = static_cast<double>(clipped_[i]) / n;
  m.value[kReqSat][kChAll] = static_cast<double>(any_clipped_) / n;
  m.value[kReqTiltSat][kChAll] = static_cast<double>(tilt_clipped_) / n;
  m.value[kReqPeakTilt][kChAll] = std::acos(std::clamp(min_cos_tilt_, -1.0, 1.0));
  m.value[kReqMinAlt][kChAll] = min_alt_;
  for (int c = 0; c < kNumChannels; ++c) {
    const Step& st = step_[c];
    if (!st.active) continue;
    m.value[kReqRise][c] = st.t_high >= 0.0 ? st.t_high - st.t_low : kRequirementNan;
    m.value[kReqOvershoot][c] = 100.0 * st.max_over;
    m.value[kReqSettle][c] = st.last_out ? kRequirementNan : st.t_out - *t0_;
  }
  return m;
}

std::vector<RequirementRow> requirement_rows(const RequirementMetrics& m) {
  std::vector<RequirementRow> rows;
  for (int c = 0; c <= kChAll; ++c)
    for (int k = 0; k < kNumRequirementMetrics; ++k)
      if (m.has_row(k, c)) rows.push_back({k, c, m(k, c)});
  return rows;
}

}  // namespace quadtune

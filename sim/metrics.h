// Tracking metrics of docs/outputs.md, accumulated step by step in O(1) memory.
//   RMSE = sqrt(mean(e^2)), MAE = mean(|e|), IAE = h sum |e|, ISE = h sum e^2,
//   ITAE = h sum t_k |e|, ITSE = h sum t_k e^2, IAC = h sum |u|
// with e = reference - true state and u = T for z, tau_phi/tau_theta/tau_psi for the angles (no
// IAC for x, y: NaN).
#pragma once

#include <array>
#include <cmath>
#include <string_view>

namespace quadtune {

enum MetricChannel : int { kChX = 0, kChY, kChZ, kChPhi, kChTheta, kChPsi, kNumChannels };
inline constexpr std::array<std::string_view, kNumChannels> kChannelNames = {"x",   "y",     "z",
                                                                             "phi", "theta", "psi"};
inline constexpr std::array<std::string_view, 7> kMetricNames = {"RMSE", "MAE",  "IAE", "ISE",
                                                                 "ITAE", "ITSE", "IAC"};

struct ChannelMetrics {
  double rmse = 0, mae = 0, iae = 0, ise = 0, itae = 0, itse = 0, iac = 0;
  // Metric by index in kMetricNames order.
  double operator[](int i) const;
};

struct Metrics {
  std::array<ChannelMetrics, kNumChannels> channel{};
  long rows = 0;
  // Every value NaN: the metrics of a run that diverged (shared policy, sim/simulator.cpp).
  static Metrics undefined(long rows);
};

class MetricsAccumulator {
 public:
  // One row: time t_k (s), errors e per channel, |u| per channel (u for x and y ignored).
  void add(double t, const std::array<double, kNumChannels>& e, const std::array<double, kNumChannels>& u) {
    for (int c = 0; c < kNumChannels; ++c) {
      const double ae = std::abs(e[c]), e2 = e[c] * e[c];
      s_abs_[c] += ae;
      s_sq_[c] += e2;
      s_tabs_[c] += t * ae;
      s_tsq_[c] += t * e2;
      s_u_[c] += std::abs(u[c]);
    }
    ++n_;
  }
  Metrics finish(double h) const;
  long rows() const { return n_; }

 private:
  std::array<double, kNumChannels> s_abs_{}, s_sq_{}, s_tabs_{}, s_tsq_{}, s_u_{};
  long n_ = 0;
};

}  // namespace quadtune

// Requirement metrics of docs/outputs.md ("metrics.csv", requirement rows), accumulated step by
// step in O(1) memory beside the tracking metrics of sim/metrics.h (which stay as they are: verify's
// runs.csv and checkpoints read those 42 only). With e = reference - true state (the e of
// sim/metrics.h) and k over the N rows of the flight:
//   PEAK       max_k |e_k|                                       per channel x .. psi
//   SAT        (steps with the channel's command clipped) / N    z: T; phi, theta, psi: their torque
//   SAT (all)  (steps with any of the four clipped) / N
//   TILT_SAT   (steps with phi_ref or theta_ref clipped by limits.tilt_max) / N          (all)
//   PEAK_TILT  max_k acos(cos(phi_k) cos(theta_k)): the body z axis from vertical (rad)  (all)
//   MIN_ALT    min_k z_k (m)                                                              (all)
// "Clipped" is the test of SaturationCounts (sim/simulator.h): the command before saturation lies
// outside its limits.
//
// Step response, for trajectories with a step (Trajectory::step_time(): step at t_step, hover at
// 0, the start being the step from the initial state), on the channels x, y, z, psi whose
// reference jumps at t0 by at least kMinStep (hover: the reference differs from the initial state
// by that much). phi and theta are left out: their references are the position loop's outputs
// (eq. 27-28), not a step. With k0 the first row with t_k >= t0, D = e_k0 = r - y(t0) the step,
// and p_k = 1 - e_k / D the fraction of it covered ((y_k - y(t0)) / D, r constant after t0):
//   RISE       t(first p_k >= 0.9) - t(first p_k >= 0.1), k >= k0 (s); NaN if 90 % is never reached
//   OVERSHOOT  100 max(0, max_{k >= k0} sign(D) (y_k - r)) / |D| = 100 max(0, max_k (p_k - 1))  (%)
//   SETTLE     t_j - t0, j the last row with |e_j| > 0.02 |D| (s); NaN if that is the last row of
//              the flight (not settled when it ended)
// Times are the sampled t_k (no interpolation). A channel without a step has no value (NaN, no row).
//
// A diverged run: every value NaN (the policy of Metrics::undefined); which rows exist does not
// change.
#pragma once

#include <array>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "sim/metrics.h"

namespace quadtune {

enum RequirementMetric : int {
  kReqPeak = 0,
  kReqSat,
  kReqTiltSat,
  kReqPeakTilt,
  kReqMinAlt,
  kReqRise,
  kReqOvershoot,
  kReqSettle,
  kNumRequirementMetrics
};
// The one list of requirement metric names: the metrics.csv writer, the docs test and the
// tuner's constraints read these.
inline constexpr std::array<std::string_view, kNumRequirementMetrics> kRequirementNames = {
    "PEAK", "SAT", "TILT_SAT", "PEAK_TILT", "MIN_ALT", "RISE", "OVERSHOOT", "SETTLE"};
// The channel index of the vehicle-wide values, named "all" (as in verify's summary.csv).
inline constexpr int kChAll = kNumChannels;
inline constexpr std::string_view kAllChannelName = "all";
// kChannelNames[c] for c < kNumChannels, "all" for kChAll.
std::string_view requirement_channel_name(int channel);

// The smallest step |D| (m for x, y, z; rad for psi) that gets step-response values: below it the
// 2 % band is under 20 um or 20 urad, far inside the measurement noise (assumed).
inline constexpr double kMinStep = 1e-3;
inline constexpr double kRiseLow = 0.1, kRiseHigh = 0.9;  // 10-90 % rise time
inline constexpr double kSettleBand = 0.02;               // 2 % settling time

// Where a metric can apply: channels 0 .. kNumChannels - 1 or kChAll. The step metrics apply to
// x, y, z, psi (and a run has their rows only where it has a step: RequirementMetrics::stepped).
bool requirement_applies(int metric, int channel);
bool is_step_metric(int metric);  // RISE, OVERSHOOT, SETTLE

struct RequirementMetrics {
  // value[m][c]: metric m (kRequirementNames order) on channel c (x .. psi, then all); NaN where
  // the metric does not apply.
  std::array<std::array<double, kNumChannels + 1>, kNumRequirementMetrics> value{};
  std::array<bool, kNumChannels> stepped{};  // the channel has a step (step metrics' rows)
  double operator()(int metric, int channel) const { return value[metric][channel]; }
  // Whether metrics.csv has a row for (metric, channel) on this run.
  bool has_row(int metric, int channel) const;
  // Every value NaN, the rows kept: the metrics of a run that diverged.
  RequirementMetrics undefined() const;
};

// One control step as the requirement metrics see it.
struct RequirementSample {
  double t = 0.0;                          // t_k (s)
  std::array<double, kNumChannels> e{};    // reference - true state, as for MetricsAccumulator
  std::array<double, kNumChannels> ref{};  // x_r, y_r, z_r, phi_ref, theta_ref, psi_r
  double cos_tilt = 1.0;                   // cos(phi) cos(theta) of the true roll and pitch (tilt_cosine_t)
  double z = 0.0;                          // true altitude (m)
  std::array<bool, 4> clipped{};           // T, tau_phi, tau_theta, tau_psi clipped at this step
  bool tilt_clipped = false;               // phi_ref or theta_ref clipped at this step
};

class RequirementAccumulator {
 public:
  // step_time: t0 of the step response (Trajectory::step_time()); nullopt: no step metrics.
  explicit RequirementAccumulator(std::optional<double> step_time = std::nullopt) : t0_(step_time) {}
  void add(const RequirementSample& s);
  RequirementMetrics finish() const;
  long rows() const { return n_; }

 private:
  // The step response of one channel from row k0 on.
  struct Step {
    bool active = false;
    double d = 0.0;                      // D
    double t_low = -1.0, t_high = -1.0;  // first times p >= 0.1, 0.9 (-1: not yet)
    double max_over = 0.0;               // max(0, max p - 1)
    double t_out = 0.0;                  // last time outside the band
    bool last_out = false;               // the latest row was outside the band
  };
  void start_steps(const RequirementSample& s);
  std::optional<double> t0_;
  bool step_started_ = false;
  std::array<double, kNumChannels> prev_ref_{};
  std::array<double, kNumChannels> peak_{};
  std::array<long, 4> clipped_{};
  long any_clipped_ = 0, tilt_clipped_ = 0;
  double min_cos_tilt_ = 1.0, min_alt_ = 0.0;  // min cos(phi) cos(theta), min z
  std::array<Step, kNumChannels> step_{};
  long n_ = 0;
};

// The requirement rows of metrics.csv in their order: channels x .. psi then all, within a channel
// the metrics in kRequirementNames order, where has_row.
struct RequirementRow {
  int metric, channel;
  double value;
};
std::vector<RequirementRow> requirement_rows(const RequirementMetrics& m);

}  // namespace quadtune

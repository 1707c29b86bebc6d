// identify()'s residual model (tuning/identify.cpp only): what each multiple-shooting segment
// predicts from the logged inputs, by the simulator's own integrator with scalar T (automatic
// differentiation), and the evaluator that computes every segment's residuals and Jacobians at
// once, in parallel, for Ceres.
#pragma once

#include <array>
#include <cmath>
#include <limits>
#include <memory>
#include <vector>

#include <ceres/ceres.h>
#include <Eigen/Dense>

#include "sim/flight_log.h"
#include "sim/plant.h"

namespace quadtune::identify_detail {

inline constexpr int kNumParams = 8;  // mass, Ix, Iy, Iz, d_z, d_phi, d_theta, d_psi
// ... and k_T, k_D, l of the mixer, on a log of rotor commands (FlightLog::mixer): the Jets carry
// 11 parameters only then (3/8 more work per Jet operation otherwise spent on nothing).
inline constexpr int kNumMixerParams = 11;
inline constexpr int kObserved[6] = {kX, kY, kZ, kPhi, kTheta, kPsi};  // measured mode

// What every segment's residual reads: the log, held read-only and shared by all threads.
struct LogData {
  double h = 0.0;
  int substeps = 1;
  double g = 9.81;
  const std::vector<StateVector>* state = nullptr;
  const std::vector<ControlInput>* input = nullptr;
  std::array<double, kNumMixerParams> scale{};  // physical value = scale * theta
  std::array<double, 12> inv_residual_scale{};
  // Mixer logs: the logged T, tau are scaled by k_T / k_T,log and so on (tuning/identify.h); these
  // are scale / (the coefficient the log was mixed with) for k_T, k_D and l.
  std::array<double, 3> input_gain{1.0, 1.0, 1.0};
};

// The period's coefficients of eq. (2)-(4) for input u: with P = kNumMixerParams the inputs scale
// with the mixer's coefficients in theta[8..10]; with P = kNumParams they are the logged ones.
template <int P, class T>
PeriodCoefficientsT<T> period_coefficients(const LogData& d, const T* theta, const PlantParamsT<T>& p,
                                           const ControlInput& u, const PlantForcingT<T>& f) {
  if constexpr (P == kNumParams) {
    return PeriodCoefficientsT<T>(p, u, f);
  } else {
    const T kt = theta[8] * d.input_gain[0];
    const T tilt = kt * (theta[10] * d.input_gain[2]);
    const std::array<T, 3> tau = {u.torque_Nm[0] * tilt, u.torque_Nm[1] * tilt,
                                  u.torque_Nm[2] * (theta[9] * d.input_gain[1])};
    return PeriodCoefficientsT<T>(p, u.thrust_N * kt, tau, f);
  }
}

// The model with scalar T from the scaled parameters theta (physical = scale * theta).
template <class T>
PlantParamsT<T> model_params(const LogData& d, const T* theta) {
  return {theta[0] * d.scale[0], theta[1] * d.scale[1], theta[2] * d.scale[2], theta[3] * d.scale[3], T(d.g)};
}
template <class T>
PlantForcingT<T> model_forcing(const LogData& d, const T* theta) {
  return {theta[0] * d.scale[0],
          theta[4] * d.scale[4],
          {theta[5] * d.scale[5], theta[6] * d.scale[6], theta[7] * d.scale[7]}};
}

// A prediction that left the finite numbers (a trial step to an absurd inertia) is reported to
// Ceres as a failed evaluation: it shrinks the step, without the warning a NaN residual prints.
// NaN and Inf propagate, so the final state tells.
template <class T>
bool all_finite(const StateVectorT<T>& s) {
  using std::isfinite;
  for (int i = 0; i < 12; ++i)
    if (!isfinite(s[i])) return false;
  return true;
}

// columns = true: the segment starts from the logged state at row k0 and is compared on all 12
// components at rows k0+1 .. k0+L.
template <int P>
struct TrueSegment {
  const LogData* d;
  int k0, L;
  template <class T>
  bool operator()(const T* theta, T* residual) const {
    const PlantParamsT<T> p = model_params(*d, theta);
    const PlantForcingT<T> f = model_forcing(*d, theta);
    const auto& x = *d->state;
    StateVectorT<T> s;
    for (int i = 0; i < 12; ++i) s[i] = T(x[k0][i]);
    for (int j = 1; j <= L; ++j) {
      const PeriodCoefficientsT<T> c = period_coefficients<P>(*d, theta, p, (*d->input)[k0 + j - 1], f);
      integrate_period_t(c, d->h, d->substeps, s);
      const StateVector& obs = x[k0 + j];
      for (int i = 0; i < 12; ++i) residual[(j - 1) * 12 + i] = (s[i] - obs[i]) * d->inv_residual_scale[i];
    }
    return all_finite(s);
  }
};

// columns = measured: the segment starts from its free initial state x0 at row k0 and is compared
// on the 6 observed components at rows k0 .. k0+L-1; with `to_next`, out[6 L ..] is then the
// state predicted at row k0+L (where the next segment starts).
template <int P>
struct MeasuredSegment {
  const LogData* d;
  int k0, L;
  bool to_next;
  template <class T>
  bool operator()(const T* theta, const T* x0, T* out) const {
    const PlantParamsT<T> p = model_params(*d, theta);
    const PlantForcingT<T> f = model_forcing(*d, theta);
    const auto& x = *d->state;
    StateVectorT<T> s;
    for (int i = 0; i < 12; ++i) s[i] = x0[i];
    for (int j = 0; j < L; ++j) {
      if (j > 0) {
        const PeriodCoefficientsT<T> c = period_coefficients<P>(*d, theta, p, (*d->input)[k0 + j - 1], f);
        integrate_period_t(c, d->h, d->substeps, s);
      }
      const StateVector& obs = x[k0 + j];
      for (int o = 0; o < 6; ++o) {  // NaN: not observed at this row (a slower topic), no residual
        const int i = kObserved[o];
        out[j * 6 + o] = std::isnan(obs[i]) ? T(0.0) : (s[i] - obs[i]) * d->inv_residual_scale[i];
      }
    }
    if (to_next) {
      const PeriodCoefficientsT<T> c = period_coefficients<P>(*d, theta, p, (*d->input)[k0 + L - 1], f);
      integrate_period_t(c, d->h, d->substeps, s);
      for (int i = 0; i < 12; ++i) out[6 * L + i] = s[i];
    }
    return all_finite(s);
  }
};

// A starting state for a measured segment: a least-squares quadratic in time through the
// segment's positions and angles (the rows where each is observed) gives the values and first
// derivatives at its first row; the Euler-angle rates become body rates by inverting eq. (3).
inline std::array<double, 12> initial_state_guess(const LogData& d, int k0, int L) {
  double value[12] = {}, rate[12] = {};
  for (int i : kObserved) {
    std::vector<int> rows;
    for (int j = 0; j < L; ++j)
      if (!std::isnan((*d.state)[k0 + j][i])) rows.push_back(j);
    const int n = static_cast<int>(rows.size());
    if (n == 0) continue;  // never observed in this segment: 0 (the fit moves it)
    Eigen::MatrixXd A(n, 3);
    Eigen::VectorXd b(n);
    for (int r = 0; r < n; ++r) {
      const double tj = rows[r] * d.h;
      A(r, 0) = 1.0, A(r, 1) = tj, A(r, 2) = tj * tj;
      b[r] = (*d.state)[k0 + rows[r]][i];
    }
    const Eigen::VectorXd c = Eigen::ColPivHouseholderQR<Eigen::MatrixXd>(A).solve(b);  // minimum norm if n < 3
    value[i] = c[0], rate[i] = c[1];
  }
  std::array<double, 12> s{};
  for (int i = 0; i < 3; ++i) s[kX + i] = value[kX + i], s[kVx + i] = rate[kX + i];
  const double phi = value[kPhi], th = value[kTheta];
  s[kPhi] = phi, s[kTheta] = th, s[kPsi] = value[kPsi];
  const double dphi = rate[kPhi], dth = rate[kTheta], dpsi = rate[kPsi];
  s[kP] = dphi - std::sin(th) * dpsi;
  s[kQ] = std::cos(phi) * dth + std::sin(phi) * std::cos(th) * dpsi;
  s[kR] = -std::sin(phi) * dth + std::cos(phi) * std::cos(th) * dpsi;
  return s;
}

// The state the model predicts at rows k0 .. k0 + n - 1 of a segment that starts at x0 (theta
// scaled), with the integrator and inputs of the residuals: for the report's residuals.png.
template <int P>
std::vector<StateVector> predict_rows(const LogData& d, const double* theta, const StateVector& x0, int k0, int n) {
  const PlantParamsT<double> p = model_params(d, theta);
  const PlantForcingT<double> f = model_forcing(d, theta);
  std::vector<StateVector> out;
  StateVectorT<double> s = x0;
  for (int j = 0; j < n; ++j) {
    if (j > 0) integrate_period_t(period_coefficients<P>(d, theta, p, (*d.input)[k0 + j - 1], f), d.h, d.substeps, s);
    out.push_back(s);
  }
  return out;
}

// Segments: S control periods each, the last of each piece of the log taking the remainder; a
// piece shorter than one segment is left out (its rows counted in `unused`).
struct Span {
  int k0, L;
  bool next_in_piece;  // the next segment continues this one (no gap between them)
};
inline std::vector<Span> segment_spans(const FlightLog& log, int S, bool measured, long& unused) {
  std::vector<Span> spans;
  std::vector<std::size_t> starts = {0};
  starts.insert(starts.end(), log.piece_starts.begin(), log.piece_starts.end());
  unused = 0;
  for (std::size_t p = 0; p < starts.size(); ++p) {
    const long first = static_cast<long>(starts[p]);
    const long rows = static_cast<long>(p + 1 < starts.size() ? starts[p + 1] : log.rows()) - first;
    if (rows < S + 1) {
      unused += rows;
      continue;
    }
    const long n_obs = measured ? rows : rows - 1;  // rows observed (measured) or intervals (true)
    const long n_seg = n_obs / S;
    for (long s = 0; s < n_seg; ++s) {
      const long k0 = s * S;
      spans.push_back({static_cast<int>(first + k0), static_cast<int>(s + 1 == n_seg ? n_obs - k0 : S),
                       s + 1 < n_seg});
    }
  }
  return spans;
}

using RowMajor = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

// Residuals and Jacobians of every segment, computed for all segments at once before Ceres asks
// for them (ceres::EvaluationCallback), in parallel, each segment into its own slots.
//   block layout of segment s: theta (8, or 11 with the mixer), and in measured mode x0_s (12) and, when it has a
//   junction, x0_{s+1} (12); rows: observations, then the 12 defects of the junction.
class SegmentEvaluator final : public ceres::EvaluationCallback {
 public:
  struct Segment {
    int k0 = 0, L = 0;
    bool linked = false;                         // measured: has a junction to segment s+1
    std::unique_ptr<ceres::CostFunction> model;  // autodiff of TrueSegment / MeasuredSegment
    int rows = 0;                                // residuals Ceres sees
    // Cache at the last point: residuals, d/dtheta (rows x 8 or 11), d/dx0 (rows x 12).
    std::vector<double> r;
    RowMajor jt, jx;
    bool ok = false, has_jac = false;
  };

  // n_params: kNumParams, or kNumMixerParams on a log of rotor commands.
  SegmentEvaluator(const LogData& d, bool measured, int threads, int n_params)
      : d_(d), measured_(measured), threads_(threads), n_params_(n_params) {}

  void add_segment(int k0, int L, bool linked) {
    Segment sg;
    sg.k0 = k0, sg.L = L, sg.linked = linked;
    if (measured_) {
      const int n_out = 6 * L + (linked ? 12 : 0);
      sg.model = n_params_ == kNumParams ? measured_model<kNumParams>(k0, L, linked, n_out)
                                         : measured_model<kNumMixerParams>(k0, L, linked, n_out);
      sg.rows = n_out;
    } else {
      sg.model = n_params_ == kNumParams ? true_model<kNumParams>(k0, L) : true_model<kNumMixerParams>(k0, L);
      sg.rows = 12 * L;
    }
    sg.r.assign(sg.rows, 0.0);
    sg.jt.setZero(sg.rows, n_params_);
    if (measured_) sg.jx.setZero(sg.rows, 12);
    segments_.push_back(std::move(sg));
  }

  // Where the parameters live (Ceres updates them in place before each evaluation).
  void bind(double* theta, std::vector<std::array<double, 12>>* x0) { theta_ = theta, x0_ = x0; }
  // 1 / continuity_scale, or 0 to leave the segments independent (the defect rows vanish).
  void set_defect_weight(double w) { defect_weight_ = w; }
  double defect_weight() const { return defect_weight_; }

  void PrepareForEvaluation(bool evaluate_jacobians, bool new_evaluation_point) override {
    if (!new_evaluation_point && (have_jacobians_ || !evaluate_jacobians)) return;
    evaluate_all(evaluate_jacobians);
  }

  void evaluate_all(bool jacobians) {
    const int n = static_cast<int>(segments_.size());
#pragma omp parallel for schedule(static) num_threads(threads_)
    for (int s = 0; s < n; ++s) evaluate(s, jacobians);
    have_jacobians_ = jacobians;
  }

  const Segment& segment(int s) const { return segments_[s]; }
  int size() const { return static_cast<int>(segments_.size()); }
  int n_params() const { return n_params_; }

  // The model's state at every row of every segment (NaN in rows of none), from each segment's
  // start: the logged state (true mode) or x0 (measured mode). theta scaled, as bound.
  std::vector<StateVector> predictions(const double* theta, const std::vector<std::array<double, 12>>& x0) const {
    std::vector<StateVector> out(d_.state->size(), StateVector::Constant(std::numeric_limits<double>::quiet_NaN()));
    for (std::size_t s = 0; s < segments_.size(); ++s) {
      const Segment& sg = segments_[s];
      const StateVector start = measured_ ? StateVector(Eigen::Map<const StateVector>(x0[s].data())) : (*d_.state)[sg.k0];
      const int n = measured_ ? sg.L : sg.L + 1;
      const std::vector<StateVector> p = n_params_ == kNumParams ? predict_rows<kNumParams>(d_, theta, start, sg.k0, n)
                                                                 : predict_rows<kNumMixerParams>(d_, theta, start, sg.k0, n);
      for (int j = 0; j < n; ++j) out[sg.k0 + j] = p[j];
    }
    return out;
  }

 private:
  template <int P>
  std::unique_ptr<ceres::CostFunction> measured_model(int k0, int L, bool linked, int n_out) const {
    return std::make_unique<ceres::AutoDiffCostFunction<MeasuredSegment<P>, ceres::DYNAMIC, P, 12>>(
        new MeasuredSegment<P>{&d_, k0, L, linked}, n_out);
  }
  template <int P>
  std::unique_ptr<ceres::CostFunction> true_model(int k0, int L) const {
    return std::make_unique<ceres::AutoDiffCostFunction<TrueSegment<P>, ceres::DYNAMIC, P>>(
        new TrueSegment<P>{&d_, k0, L}, 12 * L);
  }

  void evaluate(int s, bool jacobians) {
    Segment& sg = segments_[s];
    const int n_out = sg.model->num_residuals();
    const double* params[2] = {theta_, measured_ ? (*x0_)[s].data() : nullptr};
    double* jac[2] = {sg.jt.data(), measured_ ? sg.jx.data() : nullptr};
    sg.ok = sg.model->Evaluate(params, sg.r.data(), jacobians ? jac : nullptr);
    sg.has_jac = jacobians && sg.ok;
    if (!sg.ok || !sg.linked) return;
    // The junction: (predicted state at the next start - x0_{s+1}) * w.
    const double w = defect_weight_;
    const auto& next = (*x0_)[s + 1];
    for (int i = 0; i < 12; ++i) {
      const int row = n_out - 12 + i;
      sg.r[row] = (sg.r[row] - next[i]) * w;
      if (jacobians) sg.jt.row(row) *= w, sg.jx.row(row) *= w;
    }
  }

  const LogData& d_;
  bool measured_;
  int threads_;
  int n_params_;
  double* theta_ = nullptr;
  std::vector<std::array<double, 12>>* x0_ = nullptr;
  double defect_weight_ = 0.0;
  bool have_jacobians_ = false;
  std::vector<Segment> segments_;
};

// What Ceres sees of segment s: the evaluator's cached values.
class CachedSegmentCost final : public ceres::CostFunction {
 public:
  CachedSegmentCost(SegmentEvaluator* ev, int s, bool measured) : ev_(ev), s_(s) {
    const auto& sg = ev->segment(s);
    set_num_residuals(sg.rows);
    mutable_parameter_block_sizes()->push_back(ev->n_params());
    if (measured) mutable_parameter_block_sizes()->push_back(12);
    if (sg.linked) mutable_parameter_block_sizes()->push_back(12);
  }
  bool Evaluate(double const* const* /*parameters: the evaluator's*/, double* residuals,
                double** jacobians) const override {
    const auto& sg = ev_->segment(s_);
    if (jacobians && !sg.has_jac) ev_->evaluate_all(true);  // not announced: evaluate now
    if (!sg.ok) return false;
    std::copy(sg.r.begin(), sg.r.end(), residuals);
    if (!jacobians) return true;
    if (jacobians[0]) std::copy(sg.jt.data(), sg.jt.data() + sg.jt.size(), jacobians[0]);
    if (sg.jx.size() && jacobians[1]) std::copy(sg.jx.data(), sg.jx.data() + sg.jx.size(), jacobians[1]);
    if (sg.linked && jacobians[2]) {
      Eigen::Map<RowMajor> jn(jacobians[2], sg.rows, 12);
      jn.setZero();
      for (int i = 0; i < 12; ++i) jn(sg.rows - 12 + i, i) = -ev_->defect_weight();
    }
    return true;
  }

 private:
  SegmentEvaluator* ev_;
  int s_;
};

}  // namespace quadtune::identify_detail

#include "tuning/identify.h"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <functional>
#include <limits>
#include <memory>
#include <stdexcept>

#include <ceres/ceres.h>
#include <ceres/covariance.h>
#include <ceres/manifold.h>
#include <Eigen/Dense>

#include "sim/keys.h"

#include "tuning/identify_segments.h"

namespace quadtune {

namespace {

using identify_detail::CachedSegmentCost;
using identify_detail::initial_state_guess;
using identify_detail::kNumMixerParams;
using identify_detail::kNumParams;
using identify_detail::kObserved;
using identify_detail::LogData;
using identify_detail::RowMajor;
using identify_detail::segment_spans;
using identify_detail::SegmentEvaluator;
using identify_detail::Span;

bool positive(double v) { return std::isfinite(v) && v > 0.0; }

using Values = std::array<double, kNumMixerParams>;  // in the order of kIdentifyParameterNames

Values to_array(const ModelParameters& m) {
  return {m.plant.mass,       m.plant.Ix,       m.plant.Iy,       m.plant.Iz,
          m.d_z,              m.d_torque_Nm[0], m.d_torque_Nm[1], m.d_torque_Nm[2],
          m.rotors.thrust_coefficient, m.rotors.drag_coefficient, m.rotors.arm_length_m};
}
ModelParameters from_array(const Values& a, const ModelParameters& base) {
  ModelParameters m = base;
  m.plant.mass = a[0], m.plant.Ix = a[1], m.plant.Iy = a[2], m.plant.Iz = a[3];
  m.d_z = a[4];
  m.d_torque_Nm = {a[5], a[6], a[7]};
  m.rotors.thrust_coefficient = a[8], m.rotors.drag_coefficient = a[9], m.rotors.arm_length_m = a[10];
  return m;
}
bool positive_parameter(int i) { return i < 4 || i >= kNumParams; }  // masses, inertias, mixer coefficients

int parameter_index(std::string_view name) {
  for (int i = 0; i < kNumMixerParams; ++i)
    if (kIdentifyParameterNames[i] == name) return i;
  return -1;
}

std::string allowed_names() {
  std::string s;
  for (auto n : kIdentifyParameterNames) s += (s.empty() ? "" : ", ") + std::string(n);
  return s;
}

// r = R (y - y0): the linearised, initial-state-free problem whose covariance ceres::Covariance
// computes (its J'J is the Schur complement of the fit's J'J).
class LinearCost final : public ceres::CostFunction {
 public:
  explicit LinearCost(Eigen::MatrixXd R) : R_(std::move(R)) {
    set_num_residuals(static_cast<int>(R_.rows()));
    mutable_parameter_block_sizes()->push_back(static_cast<int>(R_.cols()));
  }
  bool Evaluate(double const* const* parameters, double* residuals, double** jacobians) const override {
    const Eigen::Map<const Eigen::VectorXd> y(parameters[0], R_.cols());
    Eigen::Map<Eigen::VectorXd>(residuals, R_.rows()) = R_ * y;
    if (jacobians && jacobians[0])
      Eigen::Map<Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>>(
          jacobians[0], R_.rows(), R_.cols()) = R_;
    return true;
  }

 private:
  Eigen::MatrixXd R_;
};

}  // namespace

bool IdentifyOptions::IsValid(std::string* error) const {
  if (fit.empty()) return fail(error, "fit must name at least one parameter; allowed: " + allowed_names());
  for (std::size_t i = 0; i < fit.size(); ++i) {
    if (parameter_index(fit[i]) < 0)
      return fail(error, "fit: unknown parameter \"" + fit[i] + "\"; allowed: " + allowed_names());
    for (std::size_t j = 0; j < i; ++j)
      if (fit[j] == fit[i]) return fail(error, "fit: parameter \"" + fit[i] + "\" named twice");
  }
  const int min_steps = columns == LogColumns::kMeasured ? 3 : 1;
  if (segment_steps < min_steps || segment_steps > 1000000)
    return fail(error, "segment_steps must be in [" + std::to_string(min_steps) +
                           ", 1000000] with columns = " + std::string(to_string(columns)) + ", got " +
                           std::to_string(segment_steps));
  if (threads < 1 || threads > 1024)
    return fail(error, "threads must be in [1, 1024], got " + std::to_string(threads));
  if (!positive(true_state_scale))
    return fail(error, "true_state_scale must be finite and > 0, got " + number_text(true_state_scale));
  if (!positive(position_noise_std_m))
    return fail(error,
                "position_noise_std must be finite and > 0 (m), got " + number_text(position_noise_std_m));
  if (!positive(attitude_noise_std_rad))
    return fail(
        error, "attitude_noise_std must be finite and > 0 (rad), got " + number_text(attitude_noise_std_rad));
  if (!(continuity_scale >= 0.0) || !std::isfinite(continuity_scale))
    return fail(error, "continuity_scale must be finite and >= 0 (0: independent segments), got " +
                           number_text(continuity_scale));
  if (!(min_reciprocal_condition_number > 0.0 && min_reciprocal_condition_number < 1.0))
    return fail(error, "min_reciprocal_condition_number must be in (0, 1), got " +
                           number_text(min_reciprocal_condition_number));
  if (max_num_iterations < 1)
    return fail(error, "max_num_iterations must be >= 1, got " + std::to_string(max_num_iterations));
  if (!(function_tolerance >= 0.0) || !std::isfinite(function_tolerance))
    return fail(error, "function_tolerance must be finite and >= 0, got " + number_text(function_tolerance));
  if (!(gradient_tolerance >= 0.0) || !std::isfinite(gradient_tolerance))
    return fail(error, "gradient_tolerance must be finite and >= 0, got " + number_text(gradient_tolerance));
  if (!(parameter_tolerance >= 0.0) || !std::isfinite(parameter_tolerance))
    return fail(error,
                "parameter_tolerance must be finite and >= 0, got " + number_text(parameter_tolerance));
  return true;
}

namespace {

// The log and the starting values, checked; returns the start as an array (mass, Ix, Iy, Iz,
// d_z, d_phi, d_theta, d_psi, k_T, k_D, l).
Values checked_start(const FlightLog& log, const ModelParameters& start, const IdentifyOptions& options) {
  std::string err;
  if (!options.IsValid(&err)) throw std::invalid_argument("identify: " + err);
  if (!log.IsValid(options.columns, &err)) throw std::invalid_argument("identify: flight log: " + err);
  const long rows = static_cast<long>(log.rows());
  const int S = options.segment_steps;
  if (rows < S + 1)
    throw std::invalid_argument("identify: flight log has " + std::to_string(rows) +
                                " rows, fewer than one segment (segment_steps " + std::to_string(S) +
                                " needs at least " + std::to_string(S + 1) + ")");
  for (const auto& f : options.fit)
    if (parameter_index(f) >= kNumParams && !log.mixer)
      throw std::invalid_argument("identify: fit: " + f +
                                  " needs a log of rotor commands (a log map with log.rotors), not of T and tau");
  const Values start_values = to_array(start);
  for (int i = 0; i < kNumMixerParams; ++i)
    if (positive_parameter(i) && !positive(start_values[i]))
      throw std::invalid_argument("identify: starting " + std::string(kIdentifyParameterNames[i]) +
                                  " must be finite and > 0, got " + number_text(start_values[i]));
  if (log.mixer) {
    const RotorParams& m = *log.mixer;
    for (double v : {m.thrust_coefficient, m.drag_coefficient, m.arm_length_m})
      if (!positive(v))
        throw std::invalid_argument("identify: the log's mixer coefficients must be finite and > 0, got " +
                                    number_text(v));
  }
  for (int i = 4; i < kNumParams; ++i)
    if (!std::isfinite(start_values[i]))
      throw std::invalid_argument("identify: starting " + std::string(kIdentifyParameterNames[i]) +
                                  " must be finite, got " + number_text(start_values[i]));
  if (!positive(start.plant.g))
    throw std::invalid_argument("identify: plant.g must be finite and > 0, got " +
                                number_text(start.plant.g));
  return start_values;
}

// Scaled parameters theta = value / scale: mass and inertias relative to their start, the
// disturbances in units of 1 m/s^2 and 1e-3 N m (the size of the paper's eq. 43-47 terms).
LogData log_data(const FlightLog& log, const ModelParameters& start, const Values& start_values,
                 const IdentifyOptions& options, bool measured) {
  LogData d;
  d.h = log.control_period_s;
  d.substeps = log.integration_substeps;
  d.g = start.plant.g;
  d.state = &log.state;
  d.input = &log.input;
  d.scale = {start_values[0], start_values[1], start_values[2], start_values[3], 1.0, 1e-3, 1e-3, 1e-3,
             start_values[8], start_values[9], start_values[10]};
  if (log.mixer)  // the mixer's scaled coefficients, relative to those the inputs were mixed with
    d.input_gain = {start_values[8] / log.mixer->thrust_coefficient, start_values[9] / log.mixer->drag_coefficient,
                    start_values[10] / log.mixer->arm_length_m};
  for (int i = 0; i < 12; ++i) d.inv_residual_scale[i] = 1.0 / options.true_state_scale;
  if (measured) {
    for (int i = 0; i < 3; ++i) d.inv_residual_scale[kX + i] = 1.0 / options.position_noise_std_m;
    for (int i = 0; i < 3; ++i) d.inv_residual_scale[kPhi + i] = 1.0 / options.attitude_noise_std_rad;
  }
  return d;
}

// The problem: theta (8, unfitted entries held by a SubsetManifold) and, measured, x0 per
// segment. Returns the number of observation residuals.
long build_problem(ceres::Problem& problem, SegmentEvaluator& ev, const LogData& d,
                   const std::vector<Span>& spans, bool measured, bool linked,
                   const std::vector<int>& fit_index, double* theta,
                   std::vector<std::array<double, 12>>& x0) {
  const int n_seg = static_cast<int>(spans.size());
  long m_obs = 0;
  for (int s = 0; s < n_seg; ++s) {
    const Span& sp = spans[s];
    const bool to_next = linked && sp.next_in_piece;
    ev.add_segment(sp.k0, sp.L, to_next);
    if (!measured) m_obs += 12L * sp.L;
    for (int j = 0; measured && j < sp.L; ++j)  // the observed components only (NaN: not observed)
      for (int i : kObserved) m_obs += std::isnan((*d.state)[sp.k0 + j][i]) ? 0 : 1;
    if (measured) x0[s] = initial_state_guess(d, sp.k0, sp.L);
  }
  for (int s = 0; s < n_seg; ++s) {
    auto* c = new CachedSegmentCost(&ev, s, measured);
    if (!measured)
      problem.AddResidualBlock(c, nullptr, theta);
    else if (ev.segment(s).linked)
      problem.AddResidualBlock(c, nullptr, theta, x0[s].data(), x0[s + 1].data());
    else
      problem.AddResidualBlock(c, nullptr, theta, x0[s].data());
  }
  std::vector<int> constant;
  const int n_params = ev.n_params();
  for (int i = 0; i < n_params; ++i)
    if (std::find(fit_index.begin(), fit_index.end(), i) == fit_index.end()) constant.push_back(i);
  if (!constant.empty()) problem.SetManifold(theta, new ceres::SubsetManifold(n_params, constant));
  // Mass, inertias and mixer coefficients stay positive: at least 1e-6 of their start.
  for (int i : fit_index)
    if (positive_parameter(i)) problem.SetParameterLowerBound(theta, i, 1e-6);
  return m_obs;
}

// IdentifyOptions::stop and on_iteration as a Ceres iteration callback: report the iteration,
// abort after it when the stop flag is up.
class StopCallback final : public ceres::IterationCallback {
 public:
  explicit StopCallback(const IdentifyOptions& o) : stop_(o.stop), on_iteration_(o.on_iteration) {}
  ceres::CallbackReturnType operator()(const ceres::IterationSummary& s) override {
    if (on_iteration_) on_iteration_(++iterations_, s.cost);
    return stopped() ? ceres::SOLVER_ABORT : ceres::SOLVER_CONTINUE;
  }
  bool stopped() const { return stop_ != nullptr && stop_->load(); }

 private:
  const std::atomic<bool>* stop_;
  const std::function<void(long, double)>& on_iteration_;
  long iterations_ = 0;
};

ceres::Solver::Options solver_options(const IdentifyOptions& options, bool measured, StopCallback* stop) {
  ceres::Solver::Options so;
  so.callbacks.push_back(stop);
  so.minimizer_type = ceres::TRUST_REGION;
  so.trust_region_strategy_type = ceres::LEVENBERG_MARQUARDT;
  so.max_num_iterations = options.max_num_iterations;
  so.function_tolerance = options.function_tolerance;
  so.gradient_tolerance = options.gradient_tolerance;
  so.parameter_tolerance = options.parameter_tolerance;
  so.num_threads = 1;  // the evaluator runs the threads (see the header: determinism)
  so.logging_type = ceres::SILENT;
  so.minimizer_progress_to_stdout = false;
  // With bounds Ceres would run a projected line search after each step, evaluating the Jacobian
  // at every candidate (it calls the search "not terribly effective", issue 187); Plus() already
  // projects the step onto the bounds.
  so.max_num_line_search_step_size_iterations = 0;
  so.dense_linear_algebra_library_type = ceres::EIGEN;  // no multithreaded BLAS: same bits everywhere
  if (measured) {
    // Banded in the initial states, bordered by theta: sparse Cholesky. SuiteSparse's CHOLMOD
    // where Ceres has it: Eigen's sparse Cholesky inside the (static, uninstrumented) Ceres
    // library frees memory that the AddressSanitizer build's Eigen allocated with its own
    // aligned malloc (one inline Eigen function, two definitions), which aborts that build.
    so.linear_solver_type = ceres::SPARSE_NORMAL_CHOLESKY;
    so.sparse_linear_algebra_library_type =
        ceres::IsSparseLinearAlgebraLibraryTypeAvailable(ceres::SUITE_SPARSE) ? ceres::SUITE_SPARSE
                                                                              : ceres::EIGEN_SPARSE;
  } else {
    so.linear_solver_type = ceres::DENSE_QR;
  }
  return so;
}

// Solves, in one stage or (measured, linked) two, and reports each stage into res.
void solve_stages(ceres::Problem& problem, SegmentEvaluator& ev, const ceres::Solver::Options& so,
                  const StopCallback& stop, const IdentifyOptions& options, bool measured, bool linked,
                  IdentifyResult& res) {
  std::vector<std::pair<std::string, ceres::Solver::Summary>> stages;
  if (linked) {
    // Two stages: junctions scaled like the measurement noise (the initial states, fitted to
    // their own segments, are then not far from consistent), loose tolerances, a start for
    // the second; then at continuity_scale, warm-started (a large trust region: close to
    // Gauss-Newton). On the tests' conical flights this takes about half the iterations of
    // starting with independent segments and tightening a hundredfold per stage, for the same
    // minimum.
    const double noise = std::max(options.position_noise_std_m, options.attitude_noise_std_rad);
    ceres::Solver::Options first = so;
    first.function_tolerance = std::max(so.function_tolerance, 1e-6);
    first.parameter_tolerance = std::max(so.parameter_tolerance, 1e-6);
    ceres::Solver::Options second = so;
    second.initial_trust_region_radius = 1e8;
    if (noise > options.continuity_scale) {
      ev.set_defect_weight(1.0 / noise);
      stages.emplace_back("continuity " + number_text(noise), ceres::Solver::Summary{});
      ceres::Solve(first, &problem, &stages.back().second);
      if (stop.stopped()) {
        res.interrupted = true;
        return;
      }
    } else {
      second = so;
    }
    ev.set_defect_weight(1.0 / options.continuity_scale);
    stages.emplace_back("continuity " + number_text(options.continuity_scale), ceres::Solver::Summary{});
    ceres::Solve(second, &problem, &stages.back().second);
  } else {
    stages.emplace_back(measured ? "independent segments" : "true states", ceres::Solver::Summary{});
    ceres::Solve(so, &problem, &stages.back().second);
  }
  if (stop.stopped()) {
    res.interrupted = true;
    return;
  }
  for (const auto& [name, sm] : stages) {
    res.brief_report += (res.brief_report.empty() ? "" : "\n") + name + ": " + sm.BriefReport();
    res.full_report += (res.full_report.empty() ? "" : "\n") + ("Stage: " + name + "\n") + sm.FullReport();
    res.iterations += std::max(0, static_cast<int>(sm.iterations.size()) - 1);  // iteration 0 is the start
    res.solver_seconds += sm.total_time_in_seconds;
  }
  const ceres::Solver::Summary& summary = stages.back().second;
  res.termination = ceres::TerminationTypeToString(summary.termination_type);
  res.converged = summary.termination_type == ceres::CONVERGENCE;
  res.final_cost = summary.final_cost;
}

// Residuals and Jacobians at the estimate (the evaluator, threaded, each segment its own slots):
// the RMS per state component and the residual variance SSR / (m - p).
void residual_statistics(SegmentEvaluator& ev, const LogData& d, bool measured, IdentifyResult& res) {
  ev.evaluate_all(true);
  std::array<double, 12> sum_sq{};
  std::array<long, 12> count{};
  double ssr = 0.0;
  for (int s = 0; s < ev.size(); ++s) {
    const auto& sg = ev.segment(s);
    if (!sg.ok)
      throw std::runtime_error("identify: residual evaluation failed at the estimate (segment " +
                               std::to_string(s) + ")");
    const int n_obs = (measured ? 6 : 12) * sg.L;
    for (int k = 0; k < sg.rows; ++k) {
      ssr += sg.r[k] * sg.r[k];
      if (k >= n_obs) continue;
      const int i = measured ? kObserved[k % 6] : k % 12;
      const std::size_t row = sg.k0 + (measured ? k / 6 : k / 12 + 1);
      if (std::isnan((*d.state)[row][i])) continue;  // not observed
      const double e = sg.r[k] / d.inv_residual_scale[i];
      sum_sq[i] += e * e;
      ++count[i];
    }
  }
  for (int i = 0; i < 12; ++i)
    res.residual_rms[i] = count[i] > 0 ? std::sqrt(sum_sq[i] / static_cast<double>(count[i]))
                                       : std::numeric_limits<double>::quiet_NaN();
  const long dof = res.num_residuals - res.num_free_parameters;
  res.residual_variance = dof > 0 ? ssr / static_cast<double>(dof) : std::numeric_limits<double>::quiet_NaN();
}

// Row `row` of a theta Jacobian, its fitted columns only.
Eigen::RowVectorXd fitted(const RowMajor& jt, int row, const std::vector<int>& fit_index) {
  const int n_fit = static_cast<int>(fit_index.size());
  Eigen::RowVectorXd v(n_fit);
  for (int j = 0; j < n_fit; ++j) v[j] = jt(row, fit_index[j]);
  return v;
}

Eigen::MatrixXd qr_r(Eigen::MatrixXd M) {  // upper-triangular R of M (at least cols rows)
  if (M.rows() < M.cols()) {
    const long r0 = M.rows();
    M.conservativeResize(M.cols(), Eigen::NoChange);
    M.bottomRows(M.cols() - r0).setZero();
  }
  const Eigen::HouseholderQR<Eigen::MatrixXd> qr(M);
  Eigen::MatrixXd R = qr.matrixQR().topRows(M.cols()).triangularView<Eigen::Upper>();
  return R;
}

// True states: no initial states, the rows on theta are folded in segment by segment.
Eigen::MatrixXd true_state_r(const SegmentEvaluator& ev, const std::vector<int>& fit_index) {
  const int n_fit = static_cast<int>(fit_index.size());
  Eigen::MatrixXd carry(0, n_fit);
  for (int s = 0; s < ev.size(); ++s) {
    const auto& sg = ev.segment(s);
    Eigen::MatrixXd M(carry.rows() + sg.rows, n_fit);
    M.topRows(carry.rows()) = carry;
    for (int k = 0; k < sg.rows; ++k) M.row(carry.rows() + k) = fitted(sg.jt, k, fit_index);
    carry = qr_r(std::move(M));
  }
  return carry;
}

// Measured: the carried rows C act on [x0_s | theta]; segment s appends its rows on
// [x0_s | x0_{s+1} | theta]; a QR eliminates x0_s, and what it leaves on [x0_{s+1} | theta] is
// carried on.
Eigen::MatrixXd measured_r(const SegmentEvaluator& ev, const std::vector<int>& fit_index) {
  const int n_fit = static_cast<int>(fit_index.size());
  Eigen::MatrixXd carry(0, 12 + n_fit);  // on [x0_s | theta]
  const double w = ev.defect_weight();
  for (int s = 0; s < ev.size(); ++s) {
    const auto& sg = ev.segment(s);
    const int nx = sg.linked ? 24 : 12;
    Eigen::MatrixXd M = Eigen::MatrixXd::Zero(carry.rows() + sg.rows, nx + n_fit);
    M.block(0, 0, carry.rows(), 12) = carry.leftCols(12);
    M.block(0, nx, carry.rows(), n_fit) = carry.rightCols(n_fit);
    for (int k = 0; k < sg.rows; ++k) {
      const long row = carry.rows() + k;
      M.block(row, 0, 1, 12) = sg.jx.row(k);
      M.block(row, nx, 1, n_fit) = fitted(sg.jt, k, fit_index);
    }
    if (sg.linked)
      for (int i = 0; i < 12; ++i) M(carry.rows() + sg.rows - 12 + i, 12 + i) = -w;
    const Eigen::MatrixXd Rm = qr_r(std::move(M));
    // x0_s eliminated: what is left acts on [x0_{s+1} | theta], or on theta alone when the
    // segment has no junction (then the x0_{s+1} part of the carry is zero).
    const long left = Rm.rows() - 12;
    carry = Eigen::MatrixXd::Zero(left, 12 + n_fit);
    if (sg.linked)
      carry = Rm.block(12, 12, left, 12 + n_fit);
    else
      carry.rightCols(n_fit) = Rm.block(12, 12, left, n_fit);
  }
  return carry.rightCols(n_fit);  // the last segment has no junction
}

// Identifiability: null directions of R (theta units) from its SVD; a parameter whose unit
// vector lies at least half (in norm) in the null space is not identifiable. Then, while the
// rest is still rank-deficient, the parameter loading most on the weakest direction is dropped.
std::vector<char> identifiable_parameters(const Eigen::MatrixXd& R, int n_fit,
                                          double min_reciprocal_condition_number) {
  const double sv_ratio = std::sqrt(min_reciprocal_condition_number);
  std::vector<char> identifiable(n_fit, 1);
  {
    const Eigen::JacobiSVD<Eigen::MatrixXd> svd(R, Eigen::ComputeFullV);
    const Eigen::VectorXd sv = svd.singularValues();
    const double smax = sv.size() ? sv[0] : 0.0;
    for (int j = 0; j < n_fit; ++j) {
      double load = 0.0;
      for (int k = 0; k < n_fit; ++k)
        if (!(sv[k] > sv_ratio * smax)) load += svd.matrixV()(j, k) * svd.matrixV()(j, k);
      if (load >= 0.25) identifiable[j] = 0;
    }
  }
  for (;;) {
    std::vector<int> idx;
    for (int j = 0; j < n_fit; ++j)
      if (identifiable[j]) idx.push_back(j);
    if (idx.empty()) break;
    Eigen::MatrixXd Rs(n_fit, idx.size());
    for (std::size_t j = 0; j < idx.size(); ++j) Rs.col(j) = R.col(idx[j]);
    const Eigen::JacobiSVD<Eigen::MatrixXd> svd(Rs, Eigen::ComputeFullV);
    const Eigen::VectorXd sv = svd.singularValues();
    const long last = sv.size() - 1;
    if (sv[last] > sv_ratio * sv[0]) break;
    int worst = 0;
    for (std::size_t j = 1; j < idx.size(); ++j)
      if (std::abs(svd.matrixV()(j, last)) > std::abs(svd.matrixV()(worst, last)))
        worst = static_cast<int>(j);
    identifiable[idx[worst]] = 0;
  }
  return identifiable;
}

// Covariance of the identifiable ones `idx` (theta units) by ceres::Covariance on
// r = R_idx (y - y0); NaN elsewhere. Sets res.covariance_ok, or res.covariance_message.
Eigen::MatrixXd covariance_theta(const Eigen::MatrixXd& R, const std::vector<int>& idx, int n_fit,
                                 const IdentifyOptions& options, IdentifyResult& res) {
  const int q = static_cast<int>(idx.size());
  Eigen::MatrixXd cov_theta =
      Eigen::MatrixXd::Constant(n_fit, n_fit, std::numeric_limits<double>::quiet_NaN());
  if (q > 0) {
    Eigen::MatrixXd Rq(n_fit, q);
    for (int j = 0; j < q; ++j) Rq.col(j) = R.col(idx[j]);
    std::vector<double> y(q, 0.0);
    ceres::Problem cp;
    cp.AddResidualBlock(new LinearCost(Rq), nullptr, y.data());
    ceres::Covariance::Options co;
    co.algorithm_type = ceres::DENSE_SVD;
    co.min_reciprocal_condition_number = options.min_reciprocal_condition_number;
    co.null_space_rank = 0;
    co.num_threads = 1;
    ceres::Covariance cov(co);
    const std::vector<const double*> blocks = {y.data()};
    if (cov.Compute(blocks, &cp)) {
      std::vector<double> c(static_cast<std::size_t>(q) * q);
      cov.GetCovarianceMatrix(blocks, c.data());
      for (int a = 0; a < q; ++a)
        for (int b = 0; b < q; ++b)  // symmetric to the bit (the SVD's product is only to rounding)
          cov_theta(idx[a], idx[b]) =
              0.5 * (c[static_cast<std::size_t>(a) * q + b] + c[static_cast<std::size_t>(b) * q + a]);
      res.covariance_ok = true;
    } else {
      res.covariance_message =
          "ceres::Covariance failed (Jacobian rank-deficient at min_reciprocal_condition_number " +
          number_text(options.min_reciprocal_condition_number) + ")";
    }
  } else {
    res.covariance_message = "no fitted parameter is identifiable";
  }
  return cov_theta;
}

// Each fitted parameter's estimate, standard error (sigma^2-scaled when scale_covariance),
// 95 % interval, and the correlations among the identifiable ones.
void parameter_estimates(const std::vector<int>& fit_index, const std::vector<char>& identifiable,
                         const Eigen::MatrixXd& cov_theta, const Values& start_values, const Values& est,
                         const LogData& d,
                         const IdentifyOptions& options, IdentifyResult& res) {
  const int n_fit = static_cast<int>(fit_index.size());
  const double var_scale = options.scale_covariance ? res.residual_variance : 1.0;
  res.correlation = Eigen::MatrixXd::Constant(n_fit, n_fit, std::numeric_limits<double>::quiet_NaN());
  for (int a = 0; a < n_fit; ++a) {
    const int ia = fit_index[a];
    ParameterEstimate pe;
    pe.name = options.fit[a];
    pe.start = start_values[ia];
    pe.estimate = est[ia];
    pe.identifiable = identifiable[a] != 0;
    if (!pe.identifiable) {
      pe.std_error = std::numeric_limits<double>::infinity();
    } else if (!res.covariance_ok) {
      pe.std_error = std::numeric_limits<double>::quiet_NaN();
    } else {
      pe.std_error = d.scale[ia] * std::sqrt(var_scale * cov_theta(a, a));
      for (int b = 0; b < n_fit; ++b)
        if (identifiable[b])
          res.correlation(a, b) = cov_theta(a, b) / std::sqrt(cov_theta(a, a) * cov_theta(b, b));
    }
    pe.ci_low = pe.estimate - 1.96 * pe.std_error;
    pe.ci_high = pe.estimate + 1.96 * pe.std_error;
    res.parameters.push_back(pe);
  }
}

}  // namespace

// The phases: check, scale, segment, build the problem, solve (abandoned when options.stop is
// raised), residual statistics, R (the Schur complement of the initial states), identifiability,
// covariance, estimates.
IdentifyResult identify(const FlightLog& log, const ModelParameters& start, const IdentifyOptions& options) {
  const Values start_values = checked_start(log, start, options);
  const bool measured = options.columns == LogColumns::kMeasured;
  const LogData d = log_data(log, start, start_values, options, measured);
  std::vector<int> fit_index;
  for (const auto& n : options.fit) fit_index.push_back(parameter_index(n));
  const int n_fit = static_cast<int>(fit_index.size());
  long unused = 0;
  const std::vector<Span> spans = segment_spans(log, options.segment_steps, measured, unused);
  if (spans.empty())
    throw std::invalid_argument("identify: flight log has no piece between its gaps of at least " +
                                std::to_string(options.segment_steps + 1) + " rows (one segment of segment_steps " +
                                std::to_string(options.segment_steps) + ")");
  const int n_seg = static_cast<int>(spans.size());
  const bool linked = measured && options.continuity_scale > 0.0 && n_seg > 1;
  const int n_params = log.mixer ? kNumMixerParams : kNumParams;

  double theta[kNumMixerParams];
  for (int i = 0; i < kNumMixerParams; ++i) theta[i] = start_values[i] / d.scale[i];
  std::vector<std::array<double, 12>> x0(measured ? n_seg : 0);
  SegmentEvaluator ev(d, measured, options.threads, n_params);
  ev.bind(theta, &x0);
  ceres::Problem::Options po;
  po.evaluation_callback = &ev;
  ceres::Problem problem(po);
  const long m_obs = build_problem(problem, ev, d, spans, measured, linked, fit_index, theta, x0);

  IdentifyResult res;
  StopCallback stop(options);
  solve_stages(problem, ev, solver_options(options, measured, &stop), stop, options, measured, linked, res);
  if (res.interrupted) return res;
  res.num_segments = n_seg;
  res.num_rows_unused = unused;
  res.num_residuals = m_obs + (linked ? 12L * (n_seg - 1) : 0L);
  res.num_free_parameters = n_fit + (measured ? 12L * n_seg : 0L);

  Values est{};
  for (int i = 0; i < kNumMixerParams; ++i)
    est[i] = (std::find(fit_index.begin(), fit_index.end(), i) == fit_index.end()) ? start_values[i]
                                                                                   : theta[i] * d.scale[i];
  res.estimate = from_array(est, start);
  residual_statistics(ev, d, measured, res);
  res.predicted = ev.predictions(theta, x0);

  // R (n_fit x n_fit) with R'R = the Schur complement of the initial states in J'J, by QR over
  // the segments in order.
  const Eigen::MatrixXd R = measured ? measured_r(ev, fit_index) : true_state_r(ev, fit_index);
  const std::vector<char> identifiable =
      identifiable_parameters(R, n_fit, options.min_reciprocal_condition_number);
  std::vector<int> idx;
  std::string unidentified;
  for (int j = 0; j < n_fit; ++j) {
    if (identifiable[j])
      idx.push_back(j);
    else
      unidentified += (unidentified.empty() ? "" : ", ") + options.fit[j];
  }
  const Eigen::MatrixXd cov_theta = covariance_theta(R, idx, n_fit, options, res);
  if (!unidentified.empty())
    res.covariance_message += (res.covariance_message.empty() ? "" : "; ") +
                              std::string("not identifiable from this log: ") + unidentified;
  parameter_estimates(fit_index, identifiable, cov_theta, start_values, est, d, options, res);
  return res;
}

}  // namespace quadtune

// NLopt and Ceres searches over the normalised box u in [0, 1]^n (see search.h).
#include "tuning/search.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <exception>
#include <limits>
#include <stdexcept>
#include <utility>

#include <ceres/ceres.h>
#include <nlopt.hpp>

#include "sim/keys.h"
#include "tuning/search_algorithms.h"

namespace quadtune {

namespace {

using namespace search_detail;

using Clock = std::chrono::steady_clock;

enum class Halt { kNone, kBudget, kInterrupted, kTime, kError };

const char* halt_reason(Halt h) {
  switch (h) {
    case Halt::kBudget: return "MAXEVAL_REACHED";
    case Halt::kInterrupted: return "interrupted";
    case Halt::kTime: return "MAXTIME_REACHED";
    case Halt::kError: return "FAILURE";
    case Halt::kNone: break;
  }
  return "";
}

// Counts and records every objective call, tracks the best, and refuses calls past the stage's
// share of the budget, after *stop is set or after max_time_s.
class Engine {
 public:
  Engine(const std::vector<SearchParameter>& params, const Objective& f, const SearchOptions& options,
         const EvaluationObserver& observe)
      : params_(params),
        f_(f),
        options_(options),
        observe_(observe),
        start_(Clock::now()),
        x_(params.size()) {
    best_u_.resize(params.size());
    for (std::size_t j = 0; j < params.size(); ++j) best_u_[j] = to_u(j, params[j].start);
  }

  std::size_t n() const { return params_.size(); }
  const SearchOptions& options() const { return options_; }

  double to_u(std::size_t j, double x) const {
    const SearchParameter& p = params_[j];
    return box_fraction(x, p.lo, p.hi, p.log);
  }
  double to_x(std::size_t j, double u) const {
    const SearchParameter& p = params_[j];
    u = std::clamp(u, 0.0, 1.0);
    const double x =
        p.log ? std::exp(std::log(p.lo) + u * (std::log(p.hi) - std::log(p.lo))) : p.lo + u * (p.hi - p.lo);
    return std::clamp(x, p.lo, p.hi);
  }
  std::vector<double> to_x(const std::vector<double>& u) const {
    std::vector<double> x(u.size());
    for (std::size_t j = 0; j < u.size(); ++j) x[j] = to_x(j, u[j]);
    return x;
  }

  void begin_stage(const std::string& name, long budget) {
    stage_ = name;
    stage_first_ = evaluations_;
    stage_cap_ = evaluations_ + budget;
    if (halt_ == Halt::kBudget) halt_ = Halt::kNone;
  }
  long stage_evaluations() const { return evaluations_ - stage_first_; }
  long stage_remaining() const { return stage_cap_ - evaluations_; }
  long evaluations() const { return evaluations_; }
  Halt halt() const { return halt_; }
  void set_halt(Halt h) {
    if (halt_ == Halt::kNone || halt_ == Halt::kBudget) halt_ = h;
  }
  // A stop that also ends the later stages.
  bool final_halt() const { return halt_ != Halt::kNone && halt_ != Halt::kBudget; }
  double elapsed_s() const { return std::chrono::duration<double>(Clock::now() - start_).count(); }
  bool time_is_up() const { return options_.max_time_s > 0 && elapsed_s() >= options_.max_time_s; }

  // False (and the reason recorded) if no further call may be made.
  bool may_evaluate() {
    if (halt_ != Halt::kNone) return false;
    if (options_.stop && options_.stop->load()) {
      halt_ = Halt::kInterrupted;
    } else if (evaluations_ >= stage_cap_) {
      halt_ = Halt::kBudget;
    } else if (time_is_up()) {
      halt_ = Halt::kTime;
    }
    return halt_ == Halt::kNone;
  }

  // One objective call at u (precondition: may_evaluate()). Exceptions of the objective or the
  // observer propagate; the call is counted either way.
  const Evaluation& evaluate(const double* u, const std::vector<double>* exact_x = nullptr) {
    for (std::size_t j = 0; j < n(); ++j) x_[j] = exact_x ? (*exact_x)[j] : to_x(j, u[j]);
    const long index = evaluations_++;
    last_ = f_(std::span<const double>(x_));
    if (last_.constraints.size() != options_.n_constraints)
      throw std::runtime_error("run_search: the objective returned " +
                               std::to_string(last_.constraints.size()) +
                               " constraint values at evaluation " + std::to_string(index) + ", expected " +
                               std::to_string(options_.n_constraints));
    last_u_.assign(u, u + n());
    const double c = ranked_cost(last_);
    // Strictly lower wins (the earliest of equal costs stays); NaN never replaces a number.
    const bool improved = best_index_ < 0 || (!std::isnan(c) && (std::isnan(best_cost_) || c < best_cost_));
    if (improved) {
      best_cost_ = c;
      best_n_diverged_ = last_.n_diverged;
      best_index_ = index;
      best_u_.assign(u, u + n());
      best_constraints_ = last_.constraints;
    }
    if (observe_)
      observe_(EvaluationRecord{index, stage_, std::span<const double>(x_), last_, best_cost_, improved});
    return last_;
  }

  // Records an exception of the objective or the observer; rethrown by rethrow_if_failed().
  void fail(std::exception_ptr e) {
    if (!error_) error_ = std::move(e);
    halt_ = Halt::kError;
  }
  void rethrow_if_failed() const {
    if (error_) std::rethrow_exception(error_);
  }

  const std::vector<double>& best_u() const { return best_u_; }
  double best_cost() const { return best_index_ < 0 ? std::numeric_limits<double>::infinity() : best_cost_; }
  long best_n_diverged() const { return best_n_diverged_; }
  long best_index() const { return best_index_; }
  const std::vector<double>& best_constraints() const { return best_constraints_; }
  // The evaluation at u if it was the latest one (NLopt asks for the constraints at the point it
  // just evaluated), else null.
  const Evaluation* last_at(const double* u) const {
    return !last_u_.empty() && std::equal(u, u + n(), last_u_.begin()) ? &last_ : nullptr;
  }

 private:
  const std::vector<SearchParameter>& params_;
  const Objective& f_;
  const SearchOptions& options_;
  const EvaluationObserver& observe_;
  const Clock::time_point start_;
  std::string stage_;
  long evaluations_ = 0, stage_first_ = 0, stage_cap_ = 0;
  Halt halt_ = Halt::kNone;
  std::exception_ptr error_;
  std::vector<double> x_;  // scratch: the physical point of the current call
  Evaluation last_;
  std::vector<double> best_u_, last_u_, best_constraints_;
  double best_cost_ = std::numeric_limits<double>::infinity();
  long best_n_diverged_ = 0, best_index_ = -1;
};

// ---------------------------------------------------------------------------------------------
// NLopt

// The NLopt objective. A refused call throws nlopt::forced_stop, which nlopt.hpp turns into
// nlopt_force_stop(); the algorithm then returns NLOPT_FORCED_STOP and optimize() rethrows it.
double nlopt_objective(unsigned /*n*/, const double* u, double* /*grad: derivative-free only*/, void* data) {
  Engine& e = *static_cast<Engine*>(data);
  if (!e.may_evaluate()) throw nlopt::forced_stop();
  double c = 0.0;
  try {
    c = e.evaluate(u).cost;
  } catch (...) {
    e.fail(std::current_exception());
    throw nlopt::forced_stop();
  }
  return std::isfinite(c) ? c : HUGE_VAL;
}

// The same with the penalty of ranked_cost: what algorithms without native constraints minimise.
double nlopt_penalised_objective(unsigned /*n*/, const double* u, double* /*grad*/, void* data) {
  Engine& e = *static_cast<Engine*>(data);
  if (!e.may_evaluate()) throw nlopt::forced_stop();
  double c = 0.0;
  try {
    c = ranked_cost(e.evaluate(u));
  } catch (...) {
    e.fail(std::current_exception());
    throw nlopt::forced_stop();
  }
  return std::isfinite(c) ? c : HUGE_VAL;
}

// Constraint j of the point NLopt just evaluated (an evaluation of its own, counted, otherwise).
struct NloptConstraint {
  Engine* engine;
  std::size_t j;
};
double nlopt_constraint(unsigned /*n*/, const double* u, double* /*grad*/, void* data) {
  const NloptConstraint& k = *static_cast<NloptConstraint*>(data);
  Engine& e = *k.engine;
  if (const Evaluation* last = e.last_at(u)) return last->constraints[k.j];
  if (!e.may_evaluate()) throw nlopt::forced_stop();
  try {
    return e.evaluate(u).constraints[k.j];
  } catch (...) {
    e.fail(std::current_exception());
    throw nlopt::forced_stop();
  }
}

int as_int(long v) { return static_cast<int>(std::min<long>(v, std::numeric_limits<int>::max())); }

nlopt::opt make_opt(const std::string& name, std::size_t n) {
  const nlopt_algorithm a = nlopt_algorithm_from_string(name.c_str());
  if (static_cast<int>(a) < 0) throw std::logic_error("NLopt does not know '" + name + "'");
  return nlopt::opt(static_cast<nlopt::algorithm>(a), static_cast<unsigned>(n));
}

StageSummary run_nlopt(Engine& e, const std::string& name, std::vector<double> u, long budget, double step) {
  const SearchOptions& o = e.options();
  const std::size_t n = e.n();
  StageSummary s;
  s.algorithm = name;
  nlopt::opt opt = make_opt(name, n);
  opt.set_lower_bounds(std::vector<double>(n, 0.0));
  opt.set_upper_bounds(std::vector<double>(n, 1.0));
  // Constraints: native where NLopt has them, else the penalty (search.h, ranked_cost).
  const bool native = constraints_are_native(name);
  std::vector<NloptConstraint> constraints;
  for (std::size_t j = 0; native && j < o.n_constraints; ++j) constraints.push_back({&e, j});
  opt.set_min_objective(o.n_constraints > 0 && !native ? nlopt_penalised_objective : nlopt_objective, &e);
  for (NloptConstraint& k : constraints) opt.add_inequality_constraint(nlopt_constraint, &k, 0.0);
  opt.set_maxeval(as_int(budget));
  opt.set_xtol_rel(o.xtol_rel);
  opt.set_ftol_rel(o.ftol_rel);
  if (step > 0) opt.set_initial_step(step);
  // No NLopt maxtime: max_time_s is checked before every call (Engine::may_evaluate), one mechanism
  // for every stage.
  if (runs_subsidiary(name)) {
    // NLopt's G_MLSL* and AUGLAG need a local optimiser, GN_MLSL* would take one from global state.
    const std::string& inner = o.mlsl_local_algorithm.empty() ? o.local_algorithm : o.mlsl_local_algorithm;
    nlopt::opt local = make_opt(inner, n);
    local.set_xtol_rel(o.xtol_rel);
    local.set_ftol_rel(o.ftol_rel);
    const long cap = o.mlsl_local_maxeval > 0 ? o.mlsl_local_maxeval
                                              : std::max<long>(20 * (static_cast<long>(n) + 1), budget / 10);
    local.set_maxeval(as_int(cap));
    opt.set_local_optimizer(local);
    s.message =
        "local optimiser " + inner + ", at most " + std::to_string(cap) + " evaluations per local run";
  }

  e.begin_stage(name, budget);
  nlopt::srand(static_cast<unsigned long>(o.seed));
  double f_min = 0.0;
  std::string detail;
  try {
    const nlopt_result r = static_cast<nlopt_result>(opt.optimize(u, f_min));
    const char* name = nlopt_result_to_string(r);
    s.stop_reason = name ? name : "NLopt result " + std::to_string(static_cast<int>(r));
  } catch (const nlopt::forced_stop&) {
    s.stop_reason = "FORCED_STOP";
  } catch (const nlopt::roundoff_limited&) {
    s.stop_reason = "ROUNDOFF_LIMITED";
  } catch (const std::invalid_argument& ex) {
    s.stop_reason = "INVALID_ARGS";
    detail = ex.what();
  } catch (const std::bad_alloc&) {
    throw;
  } catch (const std::runtime_error& ex) {
    s.stop_reason = "FAILURE";
    detail = ex.what();
  }
  e.rethrow_if_failed();
  if (e.halt() != Halt::kNone) s.stop_reason = halt_reason(e.halt());
  if (e.halt() == Halt::kBudget)
    detail = "NLopt asked for call " + std::to_string(budget + 1) + " of a " + std::to_string(budget) +
             "-call share: refused (nlopt::forced_stop)";
  if (!detail.empty()) s.message += (s.message.empty() ? "" : "; ") + detail;
  s.evaluations = e.stage_evaluations();
  return s;
}

// ---------------------------------------------------------------------------------------------
// Ceres

// r(u) = Evaluation::residuals, Jacobian by central differences in u clamped to the box (see
// SearchOptions::ceres_relative_step). The residuals of the last centre are kept, so Ceres's
// re-evaluation of an accepted candidate together with its Jacobian costs 2n calls, not 2n + 1.
class BoxResiduals final : public ceres::CostFunction {
 public:
  BoxResiduals(Engine& e, std::vector<double> u0, std::vector<double> r0, double h)
      : e_(e), n_(static_cast<int>(u0.size())), h_(h), center_u_(std::move(u0)), center_r_(std::move(r0)) {
    set_num_residuals(static_cast<int>(center_r_.size()));
    mutable_parameter_block_sizes()->push_back(n_);
  }

  bool Evaluate(double const* const* parameters, double* residuals, double** jacobians) const override {
    const double* u = parameters[0];
    if (!std::equal(u, u + n_, center_u_.begin())) {
      if (!call(u, center_r_)) return false;  // a refused candidate: Ceres rejects the step
      center_u_.assign(u, u + n_);
    }
    std::copy(center_r_.begin(), center_r_.end(), residuals);
    if (jacobians == nullptr || jacobians[0] == nullptr) return true;
    // A Jacobian that cannot be completed (budget, stop flag, time, an exception) is returned as
    // zeros: failing it would make Ceres log an error, and BudgetCallback ends the solve at the
    // end of this iteration anyway. Budget: refuse it whole rather than spend calls on half of one.
    const int m = num_residuals();
    double* J = jacobians[0];
    std::fill(J, J + static_cast<std::size_t>(m) * n_, 0.0);
    if (e_.stage_remaining() < 2L * n_) {
      e_.set_halt(Halt::kBudget);
      return true;
    }
    std::vector<double> v(u, u + n_), r_lo(m), r_hi(m);
    for (int j = 0; j < n_; ++j) {
      const double a = std::max(0.0, u[j] - h_), b = std::min(1.0, u[j] + h_);
      v[j] = a;
      if (!call(v.data(), r_lo)) return true;
      v[j] = b;
      if (!call(v.data(), r_hi)) return true;
      v[j] = u[j];
      const double width = b - a;
      for (int i = 0; i < m; ++i) J[i * n_ + j] = (r_hi[i] - r_lo[i]) / width;
    }
    return true;
  }

 private:
  bool call(const double* u, std::vector<double>& r) const {
    if (!e_.may_evaluate()) return false;
    try {
      const Evaluation& ev = e_.evaluate(u);
      if (ev.residuals.size() != r.size())
        throw std::runtime_error("run_search: the objective returned " + std::to_string(ev.residuals.size()) +
                                 " residuals at evaluation " + std::to_string(e_.evaluations() - 1) +
                                 "; the first call of the ceres stage returned " + std::to_string(r.size()) +
                                 " and the count must not change");
      std::copy(ev.residuals.begin(), ev.residuals.end(), r.begin());
    } catch (...) {
      e_.fail(std::current_exception());
      return false;
    }
    return true;
  }

  Engine& e_;
  const int n_;
  const double h_;
  mutable std::vector<double> center_u_, center_r_;
};

// Ends the solve once another iteration (a candidate and its Jacobian, 1 + 2n calls) might not
// fit in the budget, once a call was refused, or on the stop flag or the time limit.
class BudgetCallback final : public ceres::IterationCallback {
 public:
  BudgetCallback(Engine& e, long per_iteration) : e_(e), per_iteration_(per_iteration) {}
  ceres::CallbackReturnType operator()(const ceres::IterationSummary&) override {
    if (e_.halt() == Halt::kBudget) return ceres::SOLVER_TERMINATE_SUCCESSFULLY;
    if (e_.halt() != Halt::kNone) return ceres::SOLVER_ABORT;
    if (e_.options().stop && e_.options().stop->load()) {
      e_.set_halt(Halt::kInterrupted);
      return ceres::SOLVER_ABORT;
    }
    if (e_.time_is_up()) {
      e_.set_halt(Halt::kTime);
      return ceres::SOLVER_ABORT;
    }
    if (e_.stage_remaining() < per_iteration_) {
      e_.set_halt(Halt::kBudget);
      return ceres::SOLVER_TERMINATE_SUCCESSFULLY;
    }
    return ceres::SOLVER_CONTINUE;
  }

 private:
  Engine& e_;
  const long per_iteration_;
};

StageSummary run_ceres(Engine& e, std::vector<double> u, long budget) {
  const SearchOptions& o = e.options();
  const long n = static_cast<long>(e.n());
  StageSummary s;
  s.algorithm = kCeres;
  e.begin_stage(kCeres, budget);
  // The first call fixes the residual count.
  std::vector<double> r0;
  if (!e.may_evaluate()) {
    s.stop_reason = halt_reason(e.halt());
    return s;
  }
  try {
    r0 = e.evaluate(u.data()).residuals;
  } catch (...) {
    e.fail(std::current_exception());
  }
  e.rethrow_if_failed();
  s.evaluations = e.stage_evaluations();
  if (r0.empty()) {
    s.stop_reason = "FAILURE";
    s.message =
        "the objective returns no residuals (Evaluation::residuals is empty); the ceres stage needs them";
    return s;
  }
  if (e.stage_remaining() < 2 * n) {
    s.stop_reason = "MAXEVAL_REACHED";
    s.message = "budget left (" + std::to_string(e.stage_remaining()) +
                " calls) is below one Jacobian (2n = " + std::to_string(2 * n) + " calls)";
    return s;
  }

  BoxResiduals cost(e, u, std::move(r0), o.ceres_relative_step);
  BudgetCallback callback(e, 1 + 2 * n);
  ceres::Problem::Options problem_options;
  problem_options.cost_function_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  ceres::Problem problem(problem_options);
  problem.AddResidualBlock(&cost, nullptr, u.data());
  for (int j = 0; j < static_cast<int>(n); ++j) {
    problem.SetParameterLowerBound(u.data(), j, 0.0);
    problem.SetParameterUpperBound(u.data(), j, 1.0);
  }
  ceres::Solver::Options so;
  so.minimizer_type = ceres::TRUST_REGION;
  so.trust_region_strategy_type = ceres::LEVENBERG_MARQUARDT;
  so.linear_solver_type = ceres::DENSE_QR;
  so.num_threads = 1;
  // The projected line search Ceres runs on bounded problems evaluates Jacobians at trial steps
  // (2n calls each); without it an iteration costs at most 1 + 2n calls.
  so.max_num_line_search_step_size_iterations = 0;
  so.max_num_iterations = as_int(budget);
  so.function_tolerance = o.ftol_rel;
  so.parameter_tolerance = o.xtol_rel;
  so.logging_type = ceres::SILENT;
  so.minimizer_progress_to_stdout = false;
  so.callbacks.push_back(&callback);
  ceres::Solver::Summary summary;
  ceres::Solve(so, &problem, &summary);
  e.rethrow_if_failed();

  s.evaluations = e.stage_evaluations();
  s.stop_reason = e.halt() != Halt::kNone ? halt_reason(e.halt())
                                          : ceres::TerminationTypeToString(summary.termination_type);
  s.message = summary.BriefReport();
  return s;
}

StageSummary run_stage(Engine& e, const std::string& name, const std::vector<double>& u, long budget,
                       double step = 0.0) {
  return name == kCeres ? run_ceres(e, u, budget) : run_nlopt(e, name, u, budget, step);
}

StageSummary skipped(const std::string& name, std::string why) {
  StageSummary s;
  s.algorithm = name;
  s.stop_reason = "skipped";
  s.message = std::move(why);
  return s;
}

std::string stage_line(const StageSummary& s) {
  std::string line = s.algorithm + ": " + std::to_string(s.evaluations) + " evaluations, " + s.stop_reason +
                     ", best cost " + number_text(s.best_cost, 9);
  if (!s.message.empty()) line += "; " + s.message;
  return line;
}

}  // namespace

double total_violation(const Evaluation& e) {
  double v = 0.0;
  for (double c : e.constraints) v += std::max(0.0, c);
  return v;
}

double ranked_cost(const Evaluation& e) {
  const double v = total_violation(e);
  return v > 0.0 ? e.cost + e.infeasible_offset * (1.0 + v) : e.cost;
}

bool constraints_are_native(std::string_view algorithm) {
  return algorithm == "LN_COBYLA" || algorithm == "GN_ISRES" || algorithm == "AUGLAG";
}

double box_fraction(double x, double lo, double hi, bool log) {
  const double u = log ? std::log(x / lo) / std::log(hi / lo) : (x - lo) / (hi - lo);
  return std::clamp(u, 0.0, 1.0);
}

SearchSummary run_search(const std::vector<SearchParameter>& params, const Objective& f,
                         const SearchOptions& options, const EvaluationObserver& observe) {
  std::string error;
  if (!options.IsValid(params, &error)) throw std::invalid_argument("run_search: " + error);

  Engine e(params, f, options, observe);
  const std::vector<double> u0 = e.best_u();  // the start point, before anything is evaluated
  const bool polish = !is_local(options.algorithm) && !no_polish(options.local_algorithm);
  long first_budget =
      polish ? std::max<long>(1, static_cast<long>(std::floor(options.global_fraction * options.budget)))
             : options.budget;

  SearchSummary out;
  auto add = [&](StageSummary s) {
    s.best_cost = e.best_cost();
    out.stage_reports.push_back(stage_line(s));
    out.stages.push_back(std::move(s));
  };
  if (options.evaluate_start) {
    // The start itself, at its exact physical value: the best is then never worse than it.
    e.begin_stage("start", 1);
    StageSummary s;
    s.algorithm = "start";
    if (e.may_evaluate()) {
      std::vector<double> x0;
      for (const auto& p : params) x0.push_back(p.start);
      e.evaluate(u0.data(), &x0);
      s.evaluations = 1;
      s.stop_reason = "done";
    } else {
      s.stop_reason = halt_reason(e.halt());
    }
    add(std::move(s));
    e.rethrow_if_failed();
    first_budget -= 1;
  }
  if (first_budget > 0 && !e.final_halt())
    add(run_stage(e, options.algorithm, u0, first_budget));
  else
    add(skipped(options.algorithm, e.final_halt() ? std::string("not run: ") + halt_reason(e.halt())
                                                  : "not run: no budget left"));
  if (polish) {
    const long left = options.budget - e.evaluations();
    if (e.final_halt())
      add(skipped(options.local_algorithm, std::string("not run: ") + halt_reason(e.halt())));
    else if (left <= 0)
      add(skipped(options.local_algorithm, "not run: no budget left"));
    else
      add(run_stage(e, options.local_algorithm, e.best_u(), left, options.polish_initial_step));
  }

  out.best_x = e.to_x(e.best_u());
  out.best_cost = e.best_cost();
  out.best_n_diverged = e.best_n_diverged();
  out.best_index = e.best_index();
  out.best_constraints = e.best_constraints();
  out.best_feasible = std::all_of(out.best_constraints.begin(), out.best_constraints.end(),
                                  [](double c) { return c <= 0.0; });
  out.evaluations = e.evaluations();
  out.interrupted = e.halt() == Halt::kInterrupted;
  out.time_limit_reached = e.halt() == Halt::kTime;
  for (const StageSummary& s : out.stages)
    if (s.stop_reason != "skipped") out.stop_reason = s.stop_reason;
  out.wall_time_s = e.elapsed_s();
  return out;
}

std::string SearchSummary::BriefReport() const {
  std::string r =
      "search: " + std::to_string(evaluations) + " evaluations, best cost " + number_text(best_cost, 9);
  if (best_index >= 0)
    r += " (evaluation " + std::to_string(best_index) + ", " + std::to_string(best_n_diverged) + " diverged)";
  r += ", stop: " + stop_reason;
  if (interrupted) r += " (interrupted)";
  if (time_limit_reached) r += " (time limit: not reproducible)";
  r += " [";
  for (std::size_t i = 0; i < stages.size(); ++i)
    r += (i ? "; " : "") + stages[i].algorithm + " " + std::to_string(stages[i].evaluations) + " " +
         stages[i].stop_reason;
  return r + "]";
}

}  // namespace quadtune

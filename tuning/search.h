// The search engine of `quadtune tune`: minimises a black-box objective over a box of named
// parameters with NLopt (global, then a local polish) or Ceres (bounded least squares). It knows
// nothing about quadrotors; the caller's objective flies the scenarios.
//
// Every algorithm works in the normalised box u in [0, 1]^n:
//   linear parameter:  x = lo + u (hi - lo)                                   u = (x - lo) / (hi - lo)
//   log parameter:     x = exp(log lo + u (log hi - log lo)), needs lo > 0    u = log(x / lo) / log(hi / lo)
// (x is clamped to [lo, hi] against rounding), so the tolerances, initial steps and Ceres's finite
// difference step are fractions of each parameter's range.
//
// Stages: `algorithm` runs first from the start point with floor(global_fraction budget)
// evaluations (all of the budget if no polish follows); `local_algorithm` then polishes from the
// best point found so far with what is left. A local `algorithm` (LN_* or "ceres") runs alone.
//
// Budget: `budget` is a hard cap on the number of objective calls over all stages. Calls are
// counted here; when a stage's share is used up, when *stop is set or when max_time_s has passed,
// the next call is refused (NLopt is stopped by nlopt::forced_stop; Ceres by its iteration
// callback, which also ends the solve when one more iteration, at most 1 + 2n calls, might not
// fit), so the evaluation count never exceeds the budget and the best of everything evaluated is
// kept.
//
// Determinism: the sequence of evaluated x (bit for bit) is a function of (params, options,
// objective) as long as the objective is a function of x and max_time_s = 0. nlopt::srand(seed)
// is called before every NLopt optimize() (NLopt's generator is otherwise seeded from the clock;
// its state is thread-local, so searches on different threads do not disturb each other, but the
// objective must not run NLopt itself). Ceres runs single-threaded with a dense QR solver. No
// threads are started here.
//
// Throws std::invalid_argument if the options are not valid (SearchOptions::IsValid). Exceptions
// thrown by the objective or the observer stop the search and propagate out of run_search.
#pragma once

#include <atomic>
#include <cstdint>
#include <functional>
#include <span>
#include <string>
#include <string_view>
#include <vector>

namespace quadtune {

// One searched parameter, in physical units. The box is [lo, hi]; `start` lies in it.
struct SearchParameter {
  std::string name;    // unique, non-empty; used in messages
  double lo = 0.0;     // lower bound (physical units), finite
  double hi = 1.0;     // upper bound (physical units), finite, > lo
  double start = 0.5;  // start of the first stage (physical units), lo <= start <= hi
  bool log = false;    // search in log(x); needs lo > 0
};

// Where x lies in the box [lo, hi] as the search sees it (on the log scale when `log`): 0 at lo,
// 1 at hi, clamped to [0, 1]. The searches run in this coordinate.
double box_fraction(double x, double lo, double hi, bool log);

// One evaluation of the objective at physical x. The objective never throws for a bad candidate:
// a diverged or failed candidate gets a finite cost (the caller's divergence penalty) and
// n_diverged > 0. A non-finite cost is passed to NLopt as +HUGE_VAL and never becomes the best.
struct Evaluation {
  double cost = 0.0;    // minimised
  long n_diverged = 0;  // how many of the caller's runs diverged (reported, not used)
  // Weighted residual vector for the Ceres stage (Ceres minimises 1/2 sum r_i^2, which need not
  // equal cost). Its length is fixed by the first call of a Ceres stage. Ignored by NLopt.
  std::vector<double> residuals;
  // Constraints (tuning/constraint.h): c_j <= 0 is feasible; SearchOptions::n_constraints of them
  // at every call, finite. Empty when the search has none.
  std::vector<double> constraints;
  // U: a candidate with V = sum_j max(0, c_j) > 0 ranks at cost + U (1 + V) (ranked_cost), above
  // every feasible candidate when U bounds the cost from above.
  double infeasible_offset = 0.0;
};
// sum_j max(0, c_j): 0 for a feasible (or unconstrained) evaluation.
double total_violation(const Evaluation& e);
// What the search minimises and ranks the best by: cost when feasible, cost + U (1 + V) when not.
// Algorithms with native constraints (constraints_are_native) get cost and the c_j themselves;
// the others this penalised cost.
double ranked_cost(const Evaluation& e);
// LN_COBYLA, GN_ISRES and AUGLAG (around the local algorithm) take inequality constraints natively
// (NLopt add_inequality_constraint).
bool constraints_are_native(std::string_view algorithm);
using Objective = std::function<Evaluation(std::span<const double> x)>;

// What the observer sees after every evaluation, in the order they happened. The views are valid
// only during the call.
struct EvaluationRecord {
  long index;                 // 0-based position in the sequence of all evaluations of the search
  std::string_view stage;     // the algorithm that asked for it: "GN_DIRECT_L", "LN_BOBYQA", "ceres"
  std::span<const double> x;  // physical x
  const Evaluation& eval;
  double best_cost;       // lowest cost so far, this evaluation included (ranked_cost with constraints)
  bool new_best = false;  // this evaluation became the best (the first one always does)
};
using EvaluationObserver = std::function<void(const EvaluationRecord&)>;

struct SearchOptions {
  // First stage: an NLopt derivative-free algorithm named without the "NLOPT_" prefix (see
  // known_algorithms()), or "ceres". A local one (LN_*, "ceres") runs alone from the start point.
  std::string algorithm = "GN_DIRECT_L";
  // Polish from the best point of the first stage: an LN_* algorithm, "ceres", or "" / "none"
  // for no polish. Ignored when `algorithm` is itself local.
  std::string local_algorithm = "LN_BOBYQA";
  // The local optimiser MLSL runs from its promising points (algorithm = G_MLSL, G_MLSL_LDS,
  // GN_MLSL, GN_MLSL_LDS), or AUGLAG on each augmented-Lagrangian subproblem (algorithm =
  // AUGLAG, from the start point): an LN_* algorithm; "" = local_algorithm (which must then be LN_*).
  std::string mlsl_local_algorithm = "";
  // Evaluations per MLSL local run (AUGLAG subproblem); 0 = automatic: max(20 (n + 1), first-stage
  // budget / 10). Each also stops at xtol_rel / ftol_rel and at the stage's remaining budget.
  long mlsl_local_maxeval = 0;
  long budget = 200;  // total objective calls over all stages (>= 1), a hard cap
  // Evaluate the start point first (stage "start", one call of the first stage's share), so the
  // best is never worse than the start whatever the algorithm samples.
  bool evaluate_start = false;
  // Share of the budget the first stage gets when a polish follows, in (0, 1]: the first stage
  // gets max(1, floor(global_fraction budget)) calls, the polish the rest (unused calls included).
  double global_fraction = 0.75;
  // Wall-clock limit over all stages (s); 0 = none. The only stop that depends on the machine:
  // a run that hits it is not reproducible, SearchSummary::time_limit_reached says so.
  double max_time_s = 0.0;
  // Relative tolerances in u (NLopt xtol_rel / ftol_rel, Ceres parameter_tolerance /
  // function_tolerance); 0 disables one. Each stage stops at the first criterion met.
  double xtol_rel = 1e-6;
  double ftol_rel = 1e-8;
  // Initial step of an NLopt polish stage, in u (a fraction of each range), in [0, 0.5]; 0 =
  // NLopt's heuristic, min(0.25, 0.75 x the distance to the nearer bound). A first-stage local
  // algorithm always uses the heuristic. (BOBYQA also stops at rho = xtol_rel x this step.)
  double polish_initial_step = 0.0;
  std::uint64_t seed = 1;  // nlopt::srand(seed) before every NLopt optimize()
  // Ceres Jacobian by central differences in u with step h = ceres_relative_step (a fraction of
  // each parameter's range, in (0, 0.5)): dr/du_j = (r(b) - r(a)) / (b - a) with
  // a = max(0, u_j - h), b = min(1, u_j + h), so no call leaves the box. A Jacobian costs 2n calls.
  double ceres_relative_step = 1e-3;
  // Set (e.g. from a SIGINT handler) to stop cleanly: no further call is made, the best so far is
  // returned and SearchSummary::interrupted is true. Not owned; may be null.
  const std::atomic<bool>* stop = nullptr;
  // How many constraints every evaluation returns (Evaluation::constraints); 0 = unconstrained.
  // Native algorithms get them as NLopt inequality constraints (tolerance 0), the others and
  // Ceres the penalty of ranked_cost (Ceres: the objective adds a residual for it).
  std::size_t n_constraints = 0;

  // Checks the options against the parameters; on failure writes a message that names the option
  // or parameter, the value found and what is allowed.
  bool IsValid(const std::vector<SearchParameter>& params, std::string* error) const;
};

// What one stage did.
struct StageSummary {
  std::string algorithm;  // "GN_DIRECT_L", "LN_BOBYQA", "ceres", ...
  long evaluations = 0;   // objective calls made by this stage
  // Why it ended: an NLopt result name ("MAXEVAL_REACHED", "XTOL_REACHED", "FTOL_REACHED",
  // "ROUNDOFF_LIMITED", "FAILURE", ...), a Ceres termination type ("CONVERGENCE",
  // "NO_CONVERGENCE", "FAILURE"), or ours: "MAXEVAL_REACHED" (this stage's share of the budget),
  // "MAXTIME_REACHED", "interrupted", "skipped".
  std::string stop_reason;
  std::string message;     // detail: NLopt's error message, Ceres's BriefReport, why skipped
  double best_cost = 0.0;  // lowest cost of the whole search at the end of this stage
};

struct SearchSummary {
  std::vector<double> best_x;       // physical; the start point if nothing was evaluated
  double best_cost = 0.0;           // +infinity if nothing was evaluated (ranked_cost)
  // With constraints: whether the best is feasible (the best of the feasible evaluations when any
  // was, else the least infeasible by ranked_cost) and its c_j.
  bool best_feasible = true;
  std::vector<double> best_constraints;
  long best_n_diverged = 0;         // n_diverged of the best evaluation (reported, not avoided)
  long best_index = -1;             // EvaluationRecord::index of the best; -1 if none
  long evaluations = 0;             // objective calls over all stages (<= budget)
  std::string stop_reason;          // stop reason of the last stage that ran
  bool interrupted = false;         // *stop was set
  bool time_limit_reached = false;  // max_time_s stopped it (not reproducible)
  double wall_time_s = 0.0;         // elapsed (s), informational
  std::vector<StageSummary> stages;
  // One line per stage: algorithm, evaluations, stop reason, best cost, and for Ceres its
  // BriefReport (iterations, initial and final cost, termination).
  std::vector<std::string> stage_reports;

  std::string BriefReport() const;
};

// Minimises f over the box of `params`. `observe`, if set, is called after every evaluation.
SearchSummary run_search(const std::vector<SearchParameter>& params, const Objective& f,
                         const SearchOptions& options, const EvaluationObserver& observe = {});

// Every name SearchOptions::algorithm accepts, NLopt ones first and "ceres" last.
std::vector<std::string> known_algorithms();

}  // namespace quadtune

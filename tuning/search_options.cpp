// The options of a search, checked before it runs (SearchOptions::IsValid), and the algorithm
// names it accepts (tuning/search_algorithms.h).
#include "tuning/search.h"

#include <algorithm>
#include <cmath>
#include <iterator>
#include <set>
#include <span>
#include <string>
#include <vector>

#include "sim/keys.h"
#include "tuning/search_algorithms.h"

namespace quadtune {

namespace search_detail {
namespace {

// The NLopt names accepted, each checked by tests/test_search.cpp. Left out: the gradient-based
// ones (LD_*, GD_*), LN_NEWUOA (no bounds), LN_AUGLAG* / AUGLAG_EQ (AUGLAG wraps the local
// algorithm already, for tune's constraints) and GN_AGS (not built into every NLopt, and it
// ignores a start point). AUGLAG sits with the global ones: like MLSL it runs a subsidiary
// local algorithm and may be followed by a polish.
constexpr const char* kGlobalNlopt[] = {
    "GN_DIRECT",
    "GN_DIRECT_L",
    "GN_DIRECT_L_RAND",
    "GN_DIRECT_NOSCAL",
    "GN_DIRECT_L_NOSCAL",
    "GN_DIRECT_L_RAND_NOSCAL",
    "GN_ORIG_DIRECT",
    "GN_ORIG_DIRECT_L",
    "GN_CRS2_LM",
    "GN_ISRES",
    "GN_ESCH",
    "GN_MLSL",
    "GN_MLSL_LDS",
    "G_MLSL",
    "G_MLSL_LDS",
    "AUGLAG",
};
constexpr const char* kLocalNlopt[] = {
    "LN_BOBYQA", "LN_SBPLX", "LN_NELDERMEAD", "LN_COBYLA", "LN_NEWUOA_BOUND", "LN_PRAXIS",
};

bool in_list(std::string_view name, std::span<const char* const> list) {
  return std::any_of(list.begin(), list.end(), [&](const char* s) { return name == s; });
}

}  // namespace

bool is_global_nlopt(std::string_view name) { return in_list(name, kGlobalNlopt); }
bool is_local_nlopt(std::string_view name) { return in_list(name, kLocalNlopt); }
bool is_mlsl(std::string_view name) { return name.find("MLSL") != std::string_view::npos; }
bool runs_subsidiary(std::string_view name) { return is_mlsl(name) || name == "AUGLAG"; }
bool is_local(std::string_view name) { return is_local_nlopt(name) || name == kCeres; }
bool no_polish(std::string_view name) { return name.empty() || name == "none"; }

}  // namespace search_detail

namespace {

using namespace search_detail;

std::string join_known() {
  std::string s;
  for (const std::string& a : known_algorithms()) s += (s.empty() ? "" : ", ") + a;
  return s;
}

// Why `name` is not accepted for `option`; "" if it is. local_only: LN_* or ceres.
std::string algorithm_error(const std::string& option, const std::string& name, bool local_only) {
  const std::string head = option + " = '" + name + "' ";
  if (name.rfind("NLOPT_", 0) == 0)
    return head + "is not allowed: write NLopt names without the NLOPT_ prefix, e.g. '" + name.substr(6) +
           "'";
  if (name.rfind("LD_", 0) == 0 || name.rfind("GD_", 0) == 0)
    return head +
           "is a gradient-based NLopt algorithm; the objective has no gradient, use a "
           "derivative-free one (GN_*, G_MLSL*, LN_*)";
  if (local_only) {
    if (is_local(name)) return "";
    if (is_global_nlopt(name))
      return head + "is a global algorithm; allowed here: " + std::string(kCeres) +
             ", none, or one of LN_BOBYQA, "
             "LN_SBPLX, LN_NELDERMEAD, LN_COBYLA, LN_NEWUOA_BOUND, LN_PRAXIS";
    return head +
           "is not a known local algorithm; allowed: ceres, none, LN_BOBYQA, LN_SBPLX, LN_NELDERMEAD, "
           "LN_COBYLA, LN_NEWUOA_BOUND, LN_PRAXIS";
  }
  if (is_global_nlopt(name) || is_local(name)) return "";
  return head + "is not a known algorithm; allowed: " + join_known();
}

}  // namespace

std::vector<std::string> known_algorithms() {
  std::vector<std::string> names(std::begin(kGlobalNlopt), std::end(kGlobalNlopt));
  names.insert(names.end(), std::begin(kLocalNlopt), std::end(kLocalNlopt));
  names.emplace_back(kCeres);
  return names;
}

bool SearchOptions::IsValid(const std::vector<SearchParameter>& params, std::string* error) const {
  auto fail = [&](std::string message) {
    if (error) *error = std::move(message);
    return false;
  };
  if (params.empty()) return fail("parameters: none given; at least one parameter is searched");
  std::set<std::string> names;
  for (std::size_t j = 0; j < params.size(); ++j) {
    const SearchParameter& p = params[j];
    const std::string who = "parameter '" + p.name + "'";
    if (p.name.empty()) return fail("parameter " + std::to_string(j) + ": the name is empty");
    if (!names.insert(p.name).second) return fail(who + ": the name is used twice");
    if (!std::isfinite(p.lo) || !std::isfinite(p.hi))
      return fail(who + ": bounds must be finite, got lo = " + number_text(p.lo) +
                  ", hi = " + number_text(p.hi));
    if (!(p.lo < p.hi))
      return fail(who + ": needs lo < hi, got lo = " + number_text(p.lo) + ", hi = " + number_text(p.hi));
    if (p.log && !(p.lo > 0)) return fail(who + ": log scaling needs lo > 0, got lo = " + number_text(p.lo));
    if (!std::isfinite(p.start) || p.start < p.lo || p.start > p.hi)
      return fail(who + ": start = " + number_text(p.start) + " is outside [lo, hi] = [" + number_text(p.lo) +
                  ", " + number_text(p.hi) + "]");
  }
  if (std::string m = algorithm_error("algorithm", algorithm, false); !m.empty()) return fail(m);
  if (!no_polish(local_algorithm)) {
    if (std::string m = algorithm_error("local_algorithm", local_algorithm, true); !m.empty()) return fail(m);
  }
  if (runs_subsidiary(algorithm)) {
    const bool own = !mlsl_local_algorithm.empty();
    const std::string& inner = own ? mlsl_local_algorithm : local_algorithm;
    if (!is_local_nlopt(inner))
      return fail(
          std::string(own ? "mlsl_local_algorithm" : "local_algorithm") + " = '" + inner +
          "': algorithm = " + algorithm +
          (is_mlsl(algorithm) ? " runs it from its promising points" : " runs it on each subproblem") +
          ", so it must be an NLopt local algorithm "
          "(LN_BOBYQA, LN_SBPLX, LN_NELDERMEAD, LN_COBYLA, LN_NEWUOA_BOUND, LN_PRAXIS)" +
          (own ? "" : "; or set mlsl_local_algorithm"));
  } else if (!mlsl_local_algorithm.empty() &&
             !algorithm_error("mlsl_local_algorithm", mlsl_local_algorithm, true).empty()) {
    return fail(algorithm_error("mlsl_local_algorithm", mlsl_local_algorithm, true));
  }
  if (mlsl_local_algorithm == kCeres)
    return fail("mlsl_local_algorithm = 'ceres': MLSL's local optimiser must be an NLopt LN_* algorithm");
  if (mlsl_local_maxeval < 0)
    return fail("mlsl_local_maxeval = " + std::to_string(mlsl_local_maxeval) +
                ": must be >= 0 (0 = automatic)");
  if (budget < 1) return fail("budget = " + std::to_string(budget) + ": must be >= 1 objective evaluation");
  if (!(global_fraction > 0 && global_fraction <= 1))
    return fail("global_fraction = " + number_text(global_fraction) + ": must be in (0, 1]");
  if (!(std::isfinite(max_time_s) && max_time_s >= 0))
    return fail("max_time_s = " + number_text(max_time_s) + ": must be finite and >= 0 (0 = no limit)");
  if (!(std::isfinite(xtol_rel) && xtol_rel >= 0))
    return fail("xtol_rel = " + number_text(xtol_rel) + ": must be finite and >= 0 (0 = off)");
  if (!(std::isfinite(ftol_rel) && ftol_rel >= 0))
    return fail("ftol_rel = " + number_text(ftol_rel) + ": must be finite and >= 0 (0 = off)");
  if (!(polish_initial_step >= 0 && polish_initial_step <= 0.5))
    return fail("polish_initial_step = " + number_text(polish_initial_step) +
                ": must be in [0, 0.5] (a fraction of each parameter's range; 0 = NLopt's heuristic)");
  if (!(ceres_relative_step > 0 && ceres_relative_step < 0.5))
    return fail("ceres_relative_step = " + number_text(ceres_relative_step) +
                ": must be in (0, 0.5) (a fraction of each parameter's range)");
  return true;
}

}  // namespace quadtune

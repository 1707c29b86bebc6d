#include "experiments/workflows/tune_run.h"
#include "experiments/workflows/settings.h"

#include <cmath>
#include <map>
#include <sstream>

#include "experiments/io/output.h"
#include "experiments/io/plot.h"
#include "sim/keys.h"

namespace quadtune {
namespace {

nlohmann::json set_json(const SetScore& s) {
  return {{"cost", s.cost},
          {"n_scenarios", s.costs.size()},
          {"n_diverged", s.n_diverged},
          {"n_invalid", s.n_invalid}};
}

// Per second of the search's wall time, counting what this run flew (not what it replayed).
double flown_rate(const TuneResult& r, long count) {
  return static_cast<double>(count) / std::max(r.search.wall_time_s, 1e-9);
}

nlohmann::json bests_json(const TuneResult& r) {
  nlohmann::json b = nlohmann::json::array();
  for (const auto& x : r.bests)
    b.push_back({{"evaluation", x.index + 1}, {"cost", x.cost}, {"validation_cost", x.validation_cost}});
  return b;
}

std::string seeds_text(std::int64_t first, long count) {
  return std::to_string(first) + ".." + std::to_string(first + count - 1);
}

double parse_flag_number(const std::string& text, const std::string& flag) {
  double v = 0.0;
  if (!parse_finite(text, &v)) throw ConfigError(flag + ": found \"" + text + "\", expected a finite number");
  return v;
}

}  // namespace

ParamSetting parse_param_flag(const std::string& s) {
  const std::string flag = "--param " + s;
  const auto eq = s.find('=');
  if (eq == std::string::npos || eq == 0) throw ConfigError(flag + ": expected KEY=LO:HI or KEY=LO:HI:log");
  ParamSetting p;
  p.key = s.substr(0, eq);
  p.origin = "--param";
  const std::vector<std::string_view> parts = split_text(std::string_view(s).substr(eq + 1), ':');
  if (parts.size() < 2 || parts.size() > 3 || (parts.size() == 3 && parts[2] != "log" && parts[2] != "linear"))
    throw ConfigError(flag + ": expected KEY=LO:HI or KEY=LO:HI:log");
  p.lo = parse_flag_number(std::string(parts[0]), flag + " (LO)");
  p.hi = parse_flag_number(std::string(parts[1]), flag + " (HI)");
  p.log = parts.size() == 3 && parts[2] == "log";
  return p;
}

TuneStart make_tune_start(const TuneRequest& a) {
  TuneStart out;
  std::vector<std::string> overrides = a.set;
  overrides.push_back("experiment.controller=\"" + a.controller + "\"");
  out.experiment = load_checked_experiment(a.experiment, overrides, a.params_files);
  TuneSettings t = read_tune_settings(out.experiment);
  if (!a.spaces.empty()) t.spaces = a.spaces;
  if (!a.params.empty()) {
    if (a.spaces.empty()) t.spaces.clear();  // --param alone: exactly these parameters
    t.params.clear();
    for (const auto& p : a.params) t.params.push_back(parse_param_flag(p));
  }
  if (a.algorithm) t.algorithm = *a.algorithm;
  if (a.local_algorithm) t.local_algorithm = *a.local_algorithm;
  if (a.budget) t.budget = *a.budget;
  if (a.max_time) t.max_time_s = *a.max_time;
  if (a.seed) t.seed = static_cast<std::uint64_t>(*a.seed);
  if (!a.constraints.empty()) {  // replaces [tune] constraints
    t.constraints.clear();
    for (const auto& c : a.constraints) t.constraints.push_back(parse_constraint(c, "--constraint"));
  }
  if (a.budget && *a.budget < 1)
    throw ConfigError("--budget: found " + std::to_string(*a.budget) + ", expected an integer >= 1");
  out.setup = make_tune_setup(out.experiment, t, overrides, a.params_files, a.threads);
  return out;
}

TuneSetup make_tune_setup(const Experiment& ex, const TuneSettings& settings,
                          const std::vector<std::string>& overrides,
                          const std::vector<std::filesystem::path>& params_files, int threads) {
  TuneSetup s;
  s.settings = settings;
  s.controller = ex.scenario.controller.kind;
  s.experiments.push_back(ex);
  std::vector<std::string> over = overrides;
  over.push_back("experiment.controller=\"" + std::string(to_string(s.controller)) + "\"");
  for (const auto& f : settings.experiments)
    s.experiments.push_back(load_checked_experiment(f, over, params_files));
  std::string err;
  if (!settings.IsValid(&err)) throw ConfigError("tune: " + err);
  try {
    s.problem.params = resolve_parameters(settings, s.controller, ex.scenario);
  } catch (const std::invalid_argument& e) {
    throw ConfigError(std::string("tune: ") + e.what());
  }
  std::vector<Scenario> bases;
  for (const auto& e : s.experiments) bases.push_back(e.scenario);
  s.problem.training =
      scenario_set(bases, settings.train_seed_first, settings.train_seed_count, settings.mass_factors);
  s.problem.validation = scenario_set(bases, settings.validation_seed_first, settings.validation_seed_count,
                                      settings.mass_factors);
  s.problem.objective = settings.objective;
  s.problem.threads = threads;
  s.problem.validate_bests = true;  // history.csv's validation_cost (issue 15, item 6)
  s.problem.constraints = settings.constraints;
  for (const Constraint& c : settings.constraints)
    for (const Experiment& e : s.experiments)
      if (c.requirement && is_step_metric(c.metric) && !e.scenario.trajectory->step_time())
        throw ConfigError(c.origin + " \"" + c.text + "\": " + c.name() +
                          " exists for step and hover trajectories only; " + e.path.string() +
                          " flies another trajectory, so every candidate would be infeasible");
  SearchOptions& o = s.problem.search;
  o.algorithm = settings.algorithm;
  o.local_algorithm = settings.local_algorithm;
  o.budget = settings.budget;
  o.max_time_s = settings.max_time_s;
  o.seed = settings.seed;
  o.evaluate_start = true;  // the start's own cost is evaluation 1: the best is never worse
  std::vector<SearchParameter> sp;
  for (const auto& p : s.problem.params) sp.push_back({p.key.name(), p.lo, p.hi, p.start, p.log});
  if (!o.IsValid(sp, &err)) throw ConfigError("tune: " + err);
  return s;
}

std::string history_header(const std::vector<TuneParameter>& params) {
  std::string h = "evaluation,stage";
  for (const auto& p : params) h += "," + p.key.name();
  return h + ",cost,best_cost,n_diverged\n";
}

void append_history_row(std::string& out, const EvaluationRecord& r) {
  out += std::to_string(r.index + 1);
  out += ',';
  out += r.stage;
  for (double x : r.x) {
    out += ',';
    append_number(out, x);
  }
  out += ',';
  append_number(out, r.eval.cost);
  out += ',';
  append_number(out, r.best_cost);
  out += ',' + std::to_string(r.eval.n_diverged);
  out += '\n';
}

std::vector<std::string> term_columns(const ObjectiveOptions& objective) {
  std::vector<std::string> names;
  std::map<std::string, int> seen;
  for (const auto& t : objective.terms) {
    std::string n =
        "term:" + std::string(kMetricNames[t.metric]) + ":" + std::string(kChannelNames[t.channel]);
    const int k = ++seen[n];
    names.push_back(k == 1 ? n : n + "#" + std::to_string(k));
  }
  return names;
}

std::string history_header(const std::vector<TuneParameter>& params, const ObjectiveOptions& objective,
                           std::span<const Constraint> constraints) {
  std::string h = history_header(params);
  h.pop_back();  // '\n'
  for (const auto& n : term_columns(objective)) h += "," + n;
  h += ",validation_cost";
  std::map<std::string, int> seen;  // a constraint given twice on one metric gets "#2", as terms do
  for (const Constraint& c : constraints) {
    const std::string n = "violation:" + c.name();
    const int k = ++seen[n];
    h += "," + (k == 1 ? n : n + "#" + std::to_string(k));
  }
  return h + (constraints.empty() ? "\n" : ",feasible\n");
}

void append_history_row(std::string& out, const TuneEvaluation& e) {
  append_history_row(out, e.search);
  out.pop_back();  // '\n'
  for (double t : e.terms) {
    out += ',';
    append_number(out, t);
  }
  out += ',';
  if (e.validation_cost) append_number(out, *e.validation_cost);
  const Evaluation& ev = e.search.eval;
  for (double c : ev.constraints) {
    out += ',';
    append_number(out, c);
  }
  if (!ev.constraints.empty()) out += total_violation(ev) > 0.0 ? ",0" : ",1";
  out += '\n';
}

std::string timing_header() { return "evaluation,wall_seconds,validation_seconds,replayed\n"; }

void append_timing_row(std::string& out, const TuneEvaluation& e) {
  out += std::to_string(e.search.index + 1) + ',';
  append_number(out, e.wall_seconds);
  out += ',';
  append_number(out, e.validation_seconds);
  out += e.replayed ? ",1\n" : ",0\n";
}
std::string infeasible_warning(const TuneSetup& s, const TuneResult& r) {
  if (s.problem.constraints.empty() || r.train_best.feasible()) return "";
  std::string list;
  for (const Constraint& c : s.problem.constraints) list += (list.empty() ? "" : ", ") + c.describe();
  return "none of the " + std::to_string(r.search.evaluations) + " evaluated points met the constraints (" +
         list + ") on the training scenarios: best.toml holds the least infeasible one, marked NOT FEASIBLE";
}

namespace {
// best.toml's and report.md's line per constraint: the training value of the start and the best.
std::string constraint_line(const Constraint& c, std::size_t j, const TuneResult& r) {
  return c.describe() + ": training value start " + number_text(r.train_start.constraint_values[j], 6) +
         ", best " + number_text(r.train_best.constraint_values[j], 6) + " (violation " +
         number_text(r.train_best.constraint_violations[j], 6) + ", <= 0 feasible); validation best " +
         number_text(r.validation_best.constraint_values[j], 6);
}
}  // namespace

namespace {
// The command without the options that cannot change the result (--threads, --quiet, --out,
// --resume), so that best.toml is byte-identical for any thread count, output folder and resume.
std::string result_command(const std::string& command) {
  std::istringstream in(command);
  std::string w, out;
  bool skip_next = false;
  while (in >> w) {
    if (skip_next) {
      skip_next = false;
      continue;
    }
    if (w == "--threads" || w == "--out") {
      skip_next = true;
      continue;
    }
    if (w.rfind("--threads=", 0) == 0 || w.rfind("--out=", 0) == 0 || w == "--quiet" || w == "--resume")
      continue;
    out += (out.empty() ? "" : " ") + w;
  }
  return out;
}
}  // namespace

std::string best_toml(const TuneSetup& s, const TuneResult& r, const std::string& command) {
  Scenario best = s.experiments.front().scenario;
  apply(s.problem.params, r.best, best);
  std::string t;
  if (const std::string w = infeasible_warning(s, r); !w.empty())
    t += "# NOT FEASIBLE: " + w + ". Do not use these values as tuned parameters.\n";
  t += "# quadtune tune: the best parameters found, as an override file (quadtune simulate|verify --params "
       "best.toml).\n";
  t += "# command: " + result_command(command) + "\n";
  t += "# controller: " + std::string(to_string(s.controller)) +
       "; objective: " + s.problem.objective.describe() + "\n";
  t += "# training cost (" + std::to_string(r.train_best.costs.size()) + " scenarios, seeds " +
       seeds_text(s.settings.train_seed_first, s.settings.train_seed_count) + "): start " +
       number_text(r.train_start.cost) + ", best " + number_text(r.train_best.cost) + "\n";
  t += "# validation cost (" + std::to_string(r.validation_best.costs.size()) + " scenarios, seeds " +
       seeds_text(s.settings.validation_seed_first, s.settings.validation_seed_count) + "): start " +
       number_text(r.validation_start.cost) + ", best " + number_text(r.validation_best.cost) + "\n";
  t += "# evaluations: " + std::to_string(r.search.evaluations) + ", stop: " + r.search.stop_reason + "\n";
  for (std::size_t j = 0; j < s.problem.constraints.size(); ++j)
    t += "# constraint " + constraint_line(s.problem.constraints[j], j, r) + "\n";
  std::vector<const KeySpec*> written;
  for (const auto& p : s.problem.params) {
    if (std::find(written.begin(), written.end(), p.key.spec) != written.end()) continue;
    written.push_back(p.key.spec);
    t += p.key.spec->name + " = " + format_value(best, *p.key.spec) + "\n";
  }
  return t;
}

std::string convergence_plot_script(const std::vector<TuneParameter>& params) {
  const std::size_t cost_col = 3 + params.size();
  std::string s = png_terminal("convergence.png");
  s += "set datafile separator ','\nset key top right\nset grid\nset logscale y\n";
  s += "set xlabel 'evaluation'\nset ylabel 'cost (objective, log scale)'\nset title 'quadtune tune: cost "
       "and best so far'\n";
  s += "plot 'history.csv' using 1:" + std::to_string(cost_col) +
       " skip 1 with points pt 7 ps 0.5 lc rgb '#9e9e9e' title 'cost', \\\n";
  s += "     'history.csv' using 1:" + std::to_string(cost_col + 1) +
       " skip 1 with lines lw 2 lc rgb '#1f77b4' title 'best so far'\n";
  return s;
}

namespace {
// The new best with the lowest validation cost (the first of equals); null without bests.
const TuneResult::Best* validation_best(const TuneResult& r) {
  const TuneResult::Best* b = nullptr;
  for (const auto& x : r.bests)
    if (!b || x.validation_cost < b->validation_cost) b = &x;
  return b;
}

// "" unless a new best before the last had a lower validation cost than the last one.
std::string validation_best_note(const TuneResult& r) {
  const TuneResult::Best* b = validation_best(r);
  if (!b || b == &r.bests.back() || !(b->validation_cost < r.bests.back().validation_cost)) return "";
  return ". Of the " + std::to_string(r.bests.size()) + " new bests scored on the validation scenarios, " +
         "evaluation " + std::to_string(b->index + 1) + " (training cost " + number_text(b->cost, 6) +
         ") had the lowest validation cost, " + number_text(b->validation_cost, 6) +
         ": its parameters are that row of history.csv";
}
}  // namespace

std::string validation_warning(const TuneResult& r) {
  // Worse by more than rounding: when no evaluation beat the start, the best is the start mapped
  // through the search's box and back, which may differ from it in the last bits (and its costs
  // in the last digits), and that is no warning.
  constexpr double kRelativeTolerance = 1e-9;
  if (!(r.validation_best.cost > r.validation_start.cost * (1.0 + kRelativeTolerance))) return "";
  // Overfitting is a training cost that fell while the validation cost rose. With constraints the
  // best may cost more than the start on training, bought for feasibility: no warning then.
  if (!(r.train_best.cost < r.train_start.cost)) return "";
  return "the best point's validation cost (" + number_text(r.validation_best.cost, 6) +
         ") is worse than the start's (" + number_text(r.validation_start.cost, 6) +
         ") on the held-out scenarios, while its training cost went from " +
         number_text(r.train_start.cost, 6) + " to " + number_text(r.train_best.cost, 6) +
         ": the search fitted the training scenarios, not the task (more training seeds or mass "
         "factors, or a robust aggregate, may help); check before using best.toml" +
         validation_best_note(r);
}

std::string tune_report(const TuneSetup& s, const TuneResult& r, const std::string& command, bool interrupted,
                        const std::string& plot_error) {
  std::ostringstream o;
  o << "# quadtune tune: " << s.experiments.front().name << ", controller " << to_string(s.controller)
    << "\n\n";
  if (interrupted)
    o << "**Interrupted** (SIGINT/SIGTERM) after " << r.search.evaluations
      << " evaluations: the best so far is reported.\n\n";
  o << "Command: `" << command << "`\n\n";
  o << "Objective: " << s.problem.objective.describe()
    << ". A diverged flight costs B (2 - t_end/T), above any completed flight (tuning/objective.h).\n\n";
  o << "Training: " << r.train_best.costs.size() << " scenarios (" << s.experiments.size()
    << " experiment file(s) x seeds " << seeds_text(s.settings.train_seed_first, s.settings.train_seed_count)
    << " x mass factors [";
  for (std::size_t i = 0; i < s.settings.mass_factors.size(); ++i)
    o << (i ? ", " : "") << s.settings.mass_factors[i];
  o << "]). Validation: " << r.validation_best.costs.size() << " scenarios (seeds "
    << seeds_text(s.settings.validation_seed_first, s.settings.validation_seed_count) << ", disjoint).\n\n";
  o << "## Cost\n\n| set | start | best | change | diverged (start / best) |\n|---|---|---|---|---|\n";
  auto line = [&](const char* name, const SetScore& a, const SetScore& b) {
    o << "| " << name << " | " << number_text(a.cost, 6) << " | " << number_text(b.cost, 6) << " | "
      << number_text(100.0 * (b.cost - a.cost) / a.cost, 3) << " % | " << a.n_diverged + a.n_invalid << " / "
      << b.n_diverged + b.n_invalid << " |\n";
  };
  line("training", r.train_start, r.train_best);
  line("validation", r.validation_start, r.validation_best);
  if (const std::string w = validation_warning(r); !w.empty()) o << "\n**Warning:** " << w << "\n";
  if (!s.problem.constraints.empty()) {
    o << "\n## Constraints\n\nAggregated like the objective over the training scenarios; a diverged flight "
         "makes a candidate infeasible (tuning/constraint.h).\n\n";
    for (std::size_t j = 0; j < s.problem.constraints.size(); ++j)
      o << "- " << constraint_line(s.problem.constraints[j], j, r) << "\n";
    if (const std::string w = infeasible_warning(s, r); !w.empty()) o << "\n**NOT FEASIBLE:** " << w << "\n";
  }
  o << "\n## Parameters\n\n| key | lo | hi | scale | start | best |\n|---|---|---|---|---|---|\n";
  for (std::size_t i = 0; i < s.problem.params.size(); ++i) {
    const auto& p = s.problem.params[i];
    o << "| `" << p.key.name() << "` | " << number_text(p.lo, 6) << " | " << number_text(p.hi, 6) << " | "
      << (p.log ? "log" : "linear") << " | " << number_text(r.start[i], 6) << " | "
      << number_text(r.best[i], 8) << " |\n";
  }
  o << "\n## Validation metrics (means over the completed validation flights)\n\n| channel | metric | start "
       "| best |\n|---|---|---|---|\n";
  for (int c = 0; c < kNumChannels; ++c)
    for (int m = 0; m < 7; ++m) {
      if (m == 6 && c < kChZ) continue;
      if (m != 0 && m != 6) continue;  // RMSE and IAC per channel; every metric is in runs of verify
      o << "| " << kChannelNames[c] << " | " << kMetricNames[m] << " | "
        << number_text(r.validation_start.mean_metrics[c][m], 6) << " | "
        << number_text(r.validation_best.mean_metrics[c][m], 6) << " |\n";
    }
  o << "\n## Search\n\n";
  o << "Algorithm " << s.settings.algorithm << ", polish " << s.settings.local_algorithm << ", budget "
    << s.settings.budget << ", seed " << s.settings.seed << ". Evaluations: " << r.search.evaluations
    << " in " << number_text(r.wall_seconds, 4) << " s ("
    << number_text(flown_rate(r, r.search.evaluations - r.replayed), 4) << " evaluations/s, "
    << number_text(flown_rate(r, r.flights_flown), 4) << " flights/s"
    << (r.replayed > 0 ? ", " + std::to_string(r.replayed) + " evaluations replayed from the record" : "")
    << (r.bests.empty() ? "" : ", validation of the new bests included")
    << "). Stop: " << r.search.stop_reason << ".\n\n";
  for (const auto& line : r.search.stage_reports) o << "- " << line << "\n";
  if (const TuneResult::Best* b = validation_best(r))
    o << "\nEvery new best was scored on the validation scenarios (history.csv, `validation_cost`): "
      << r.bests.size() << " bests x " << r.validation_best.costs.size()
      << " scenarios = " << r.validation_flights << " extra flights. The lowest validation cost, "
      << number_text(b->validation_cost, 6) << ", was evaluation " << b->index + 1 << "'s.\n";
  o << "\n![convergence](convergence.png)\n";
  if (!plot_error.empty()) o << "\n(convergence.png not drawn: " << plot_error << ")\n";
  return o.str();
}

nlohmann::json tune_manifest(const TuneSetup& s, const TuneResult& r, bool interrupted) {
  nlohmann::json m;
  nlohmann::json params = nlohmann::json::array();
  for (std::size_t i = 0; i < s.problem.params.size(); ++i) {
    const auto& p = s.problem.params[i];
    params.push_back({{"key", p.key.name()},
                      {"lo", p.lo},
                      {"hi", p.hi},
                      {"log", p.log},
                      {"start", r.start[i]},
                      {"best", r.best[i]}});
  }
  nlohmann::json terms = nlohmann::json::array();
  for (const auto& t : s.problem.objective.terms)
    terms.push_back(
        {{"channel", kChannelNames[t.channel]}, {"metric", kMetricNames[t.metric]}, {"weight", t.weight}});
  nlohmann::json files = nlohmann::json::array();
  for (const auto& e : s.experiments)
    files.push_back({{"file", e.path.string()}, {"config_sha256", e.config_sha256}});
  nlohmann::json constraints = nlohmann::json::array();
  for (std::size_t j = 0; j < s.problem.constraints.size(); ++j) {
    const Constraint& c = s.problem.constraints[j];
    constraints.push_back({{"text", c.text},
                           {"name", c.name()},
                           {"bound", c.at_most ? "<=" : ">="},
                           {"value", c.value},
                           {"train_start", r.train_start.constraint_values[j]},
                           {"train_best", r.train_best.constraint_values[j]},
                           {"train_best_violation", r.train_best.constraint_violations[j]},
                           {"validation_best", r.validation_best.constraint_values[j]}});
  }
  m["tune"] = {
      {"spaces", s.settings.spaces},
      {"parameters", params},
      {"objective",
       {{"terms", terms},
        {"aggregate", std::string(to_string(s.problem.objective.aggregation))},
        {"std_weight", s.problem.objective.std_weight},
        {"cvar_level", s.problem.objective.cvar_level},
        {"divergence_penalty",
         "B (2 - t_end / T), B = sum of w_i x the metric's bound (tuning/objective.h)"}}},
      {"training",
       {{"seed_first", s.settings.train_seed_first},
        {"seed_count", s.settings.train_seed_count},
        {"mass_factors", s.settings.mass_factors},
        {"experiments", files}}},
      {"validation",
       {{"seed_first", s.settings.validation_seed_first}, {"seed_count", s.settings.validation_seed_count}}},
      {"algorithm", s.settings.algorithm},
      {"local_algorithm", s.settings.local_algorithm},
      {"budget", s.settings.budget},
      {"max_time", s.settings.max_time_s},
      {"search_seed", s.settings.seed},
      {"evaluations", r.search.evaluations},
      {"stop_reason", r.search.stop_reason},
      {"stages", r.search.stage_reports},
      {"interrupted", interrupted},
      {"time_limit_reached", r.search.time_limit_reached},
      {"train_start", set_json(r.train_start)},
      {"train_best", set_json(r.train_best)},
      {"validation_start", set_json(r.validation_start)},
      {"validation_best", set_json(r.validation_best)},
      {"validation_worse", !validation_warning(r).empty()},
      {"bests", bests_json(r)},
      {"validation_flights", r.validation_flights},
      {"threads", s.problem.threads},
      {"constraints", constraints},
      {"feasible", r.train_best.feasible()},
  };
  m["wall_seconds"] = r.wall_seconds;
  m["evaluations_per_second"] = flown_rate(r, r.search.evaluations - r.replayed);
  m["status"] = interrupted ? "interrupted" : "ok";
  return m;
}

}  // namespace quadtune

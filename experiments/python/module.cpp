// `import quadtune`: the engine of the command line for Python (docs/python.md). Each function is
// a thin binding over the same library call its command makes -- load_checked_experiment,
// simulate, simulate_batch, make_verify_setup + run_campaign, make_tune_start + run_tuning -- and
// returns what the command writes, in memory: the CLI's own writers' text read into columns
// (tables.h), so that a value here is the value of the CLI's file bit for bit. Nothing here
// touches the disk but reading the experiment files. Long calls release the GIL and stop on
// Ctrl-C (StopGuard) with KeyboardInterrupt and no partial result.
#include <algorithm>
#include <initializer_list>
#include <cstdint>
#include <limits>
#include <memory>
#include <optional>
#include <string>
#include <type_traits>
#include <vector>

#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>
#include <pybind11/stl/filesystem.h>

#include "experiments/io/config.h"
#include "experiments/io/output.h"
#include "experiments/python/tables.h"
#include "experiments/version.h"
#include "experiments/workflows/settings.h"
#include "experiments/workflows/tune_run.h"
#include "experiments/workflows/verify_run.h"
#include "sim/keys.h"

namespace quadtune::python {
namespace {
namespace fs = std::filesystem;

// An experiment as load() read it, with what it was loaded with: simulate, verify and tune load
// the file again with their own overrides on top, as the commands do.
struct PyExperiment {
  Experiment ex;
  std::vector<std::string> set;
  std::vector<fs::path> params;
};

struct PyRun {
  std::string status, reason, controller;
  std::uint64_t seed = 0;
  long rows = 0;
  double t_end = 0.0;
  py::dict metrics, saturation;
  py::object timeseries = py::none();
  py::object final_state;
};

// Thrown by the sink when the guard saw SIGINT.
struct Stopped {};

// Collects timeseries.csv's rows as values (timeseries_columns, append_timeseries_values) and
// stops the flight on SIGINT.
class ArraySink final : public StepSink {
 public:
  ArraySink(bool keep, const std::atomic<bool>* stop) : keep_(keep), stop_(stop) {}
  void begin(std::span<const std::string> extra) override {
    if (keep_) columns = timeseries_columns(extra);
  }
  void record(const StepRecord& row, std::span<const double> extra) override {
    if (stop_->load()) throw Stopped{};
    if (keep_) append_timeseries_values(row, extra, values);
  }
  std::vector<std::string> columns;
  std::vector<double> values;

 private:
  bool keep_;
  const std::atomic<bool>* stop_;
};

// The overrides simulate's flags make (experiments/cli/simulate.cpp), after the experiment's own.
std::vector<std::string> flight_overrides(const std::optional<std::string>& controller,
                                          const std::optional<std::int64_t>& seed,
                                          const std::optional<bool>& noise,
                                          const std::optional<bool>& disturbances) {
  std::vector<std::string> o;
  if (controller) o.push_back("experiment.controller=\"" + *controller + "\"");
  if (seed) {
    if (*seed < 0) throw ConfigError("seed: found " + std::to_string(*seed) + ", expected an integer >= 0");
    o.push_back("experiment.seed=" + std::to_string(*seed));
  }
  if (noise) o.push_back(std::string("noise.enabled=") + (*noise ? "true" : "false"));
  if (disturbances) o.push_back(std::string("disturbances.enabled=") + (*disturbances ? "true" : "false"));
  return o;
}

// The threads of a call: 0 (every core) or more.
void check_threads(int threads) {
  if (threads < 0) throw ConfigError("threads: found " + std::to_string(threads) + ", expected >= 0 (0: all cores)");
}

// The commands read their files when they run; so do these functions. An Experiment whose files
// changed since load() would then not be the one flown: refused, naming it.
void check_unchanged(const PyExperiment& e) {
  if (load_checked_experiment(e.ex.path, e.set, e.params).config_sha256 != e.ex.config_sha256)
    throw ConfigError(e.ex.path.string() +
                      ": changed since quadtune.load (its resolved configuration differs); load it again");
}

// The experiment as a command loads it: the file again, its overrides, then `more`.
Experiment reload(const PyExperiment& e, const std::vector<std::string>& more) {
  check_unchanged(e);
  std::vector<std::string> o = e.set;
  o.insert(o.end(), more.begin(), more.end());
  return load_checked_experiment(e.ex.path, o, e.params);
}

PyExperiment load(const fs::path& path, const py::handle& params, const py::handle& set) {
  PyExperiment e;
  for (const auto& p : strings_of(params, "params")) e.params.emplace_back(p);
  e.set = overrides_of(set, "set");
  e.ex = load_checked_experiment(path, e.set, e.params);
  return e;
}

PyRun simulate_one(const PyExperiment& e, const std::optional<std::string>& controller,
                   const std::optional<std::int64_t>& seed, bool timeseries, const std::optional<bool>& noise,
                   const std::optional<bool>& disturbances) {
  const Experiment ex = reload(e, flight_overrides(controller, seed, noise, disturbances));
  const StopGuard guard;
  ArraySink sink(timeseries, guard.flag());
  RunResult r;
  bool stopped = false;
  {
    const py::gil_scoped_release release;
    try {
      r = simulate(ex.scenario, &sink);
    } catch (const Stopped&) {
      stopped = true;
    }
  }
  if (stopped) guard.raise_if_stopped();
  PyRun out;
  out.status = std::string(to_string(r.status));
  out.reason = r.reason;
  out.controller = std::string(to_string(ex.scenario.controller.kind));
  out.seed = ex.scenario.seed;
  out.rows = r.rows;
  out.t_end = r.t_end;
  out.metrics = columns_of_csv(metrics_csv(r), "metrics.csv");
  out.saturation["thrust"] = r.saturation.thrust;
  out.saturation["tau_phi"] = r.saturation.torque[0];
  out.saturation["tau_theta"] = r.saturation.torque[1];
  out.saturation["tau_psi"] = r.saturation.torque[2];
  out.saturation["tilt"] = r.saturation.tilt;
  out.final_state = py::array_t<double>(12, r.final_state.data());
  if (timeseries) out.timeseries = columns_of_rows(std::move(sink.values), sink.columns);
  return out;
}

// Flights in chunks, so that SIGINT is seen between them (simulate_batch's results do not depend
// on how the scenarios are cut).
std::vector<RunResult> fly_batch(const std::vector<Scenario>& scenarios, int threads, const StopGuard& guard) {
  constexpr std::size_t kChunk = 256;
  std::vector<RunResult> out;
  out.reserve(scenarios.size());
  for (std::size_t first = 0; first < scenarios.size() && !guard.stopped(); first += kChunk) {
    const std::size_t n = std::min(kChunk, scenarios.size() - first);
    auto part = simulate_batch(std::span<const Scenario>(scenarios).subspan(first, n), threads);
    for (auto& r : part) out.push_back(std::move(r));
  }
  return out;
}

py::dict simulate_many(const PyExperiment& e, const std::vector<std::int64_t>& seeds,
                       const std::optional<std::string>& controller, int threads,
                       const std::optional<bool>& noise, const std::optional<bool>& disturbances) {
  check_threads(threads);
  const Experiment ex = reload(e, flight_overrides(controller, std::nullopt, noise, disturbances));
  std::vector<Scenario> scenarios(seeds.size(), ex.scenario);
  for (std::size_t i = 0; i < seeds.size(); ++i) {
    if (seeds[i] < 0)
      throw ConfigError("seeds[" + std::to_string(i) + "]: found " + std::to_string(seeds[i]) +
                        ", expected an integer >= 0");
    scenarios[i].seed = static_cast<std::uint64_t>(seeds[i]);
  }
  const StopGuard guard;
  std::vector<RunResult> results;
  {
    const py::gil_scoped_release release;
    results = fly_batch(scenarios, threads, guard);
  }
  guard.raise_if_stopped();
  const auto n = static_cast<py::ssize_t>(results.size());
  py::array_t<std::uint64_t> seed(n);
  py::array_t<double> t_end(n);
  py::array_t<long> rows(n);
  py::list status(n), reason(n);
  std::vector<std::string> names;
  std::vector<double> values;  // run-major, one per metric row
  for (py::ssize_t i = 0; i < n; ++i) {
    const RunResult& r = results[static_cast<std::size_t>(i)];
    seed.mutable_data()[i] = scenarios[static_cast<std::size_t>(i)].seed;
    t_end.mutable_data()[i] = r.t_end;
    rows.mutable_data()[i] = r.rows;
    status[i] = std::string(to_string(r.status));
    reason[i] = r.reason;
    for (const MetricRow& m : metric_rows(r)) {
      if (i == 0) names.push_back(std::string(m.metric) + ":" + std::string(m.channel));
      values.push_back(m.value);
    }
  }
  py::dict out;
  out["seed"] = seed;
  out["status"] = status;
  out["reason"] = reason;
  out["rows"] = rows;
  out["t_end"] = t_end;
  for (auto [k, v] : columns_of_rows(std::move(values), names)) out[k] = v;
  return out;
}

// {name: "controller"} or {name: ("controller", [files])} or ["NAME=CONTROLLER[:FILE,...]"].
std::vector<std::string> variant_specs(const py::handle& variants) {
  if (!py::isinstance<py::dict>(variants)) return strings_of(variants, "variants");
  std::vector<std::string> out;
  for (const auto& [k, v] : variants.cast<py::dict>()) {
    std::string spec = k.cast<std::string>() + "=";
    if (py::isinstance<py::str>(v)) {
      spec += v.cast<std::string>();
    } else {
      const auto t = v.cast<py::tuple>();
      if (t.size() != 2) throw py::type_error("variants: expected {name: controller} or {name: (controller, [files])}");
      spec += t[0].cast<std::string>();
      const auto files = strings_of(t[1], "variants[\"" + k.cast<std::string>() + "\"] files");
      for (std::size_t i = 0; i < files.size(); ++i) spec += (i == 0 ? ":" : ",") + files[i];
    }
    out.push_back(spec);
  }
  return out;
}

// {key: spec} or ["KEY=SPEC"].
std::vector<std::string> pair_specs(const py::handle& value, const std::string& argument) {
  if (!py::isinstance<py::dict>(value)) return strings_of(value, argument);
  std::vector<std::string> out;
  for (const auto& [k, v] : value.cast<py::dict>()) out.push_back(k.cast<std::string>() + "=" + v.cast<std::string>());
  return out;
}

// A keyword argument's value (None: not given), or TypeError naming the argument. A bool is not
// taken for a number (runs=True is a mistake, not 1).
template <typename T>
std::optional<T> optional_of(const py::handle& v, const char* name) {
  if (v.is_none()) return std::nullopt;
  const bool number_wanted = !std::is_same_v<T, std::string>;
  if (!(number_wanted && py::isinstance<py::bool_>(v))) {
    try {
      return v.cast<T>();
    } catch (const py::cast_error&) {
    }
  }
  throw py::type_error(std::string(name) + ": found a " +
                       py::str(v.get_type().attr("__name__")).cast<std::string>() + ", expected " +
                       (std::is_same_v<T, std::string> ? "a str"
                        : std::is_integral_v<T>         ? "an int"
                                                        : "a number"));
}

// The keyword arguments of verify() or tune(): each of the names the function takes (None when not
// given); any other name is a TypeError in Python's own words.
class Keywords {
 public:
  Keywords(const py::kwargs& kw, const std::string& function, std::initializer_list<const char*> names) : kw_(kw) {
    for (const auto& [k, v] : kw) {
      const std::string name = k.cast<std::string>();
      if (std::none_of(names.begin(), names.end(), [&name](const char* n) { return name == n; }))
        throw py::type_error(function + "() got an unexpected keyword argument '" + name + "'");
    }
  }
  py::object operator()(const char* name) const {
    if (kw_.contains(name)) return kw_[name];
    return py::none();
  }

 private:
  const py::kwargs& kw_;
};

py::dict verify(const PyExperiment& e, const py::kwargs& kw) {
  const Keywords arg(kw, "verify",
                     {"controllers", "variants", "draws", "runs", "batch", "max_runs", "seed", "ci", "confidence",
                      "until_halfwidth", "prior_flights", "prior_learning", "set", "params", "params_for",
                      "threads"});
  VerifyRequest r;
  r.experiment = e.ex.path;
  if (!arg("controllers").is_none()) r.controllers = strings_of(arg("controllers"), "controllers");
  if (!arg("variants").is_none()) r.variants = variant_specs(arg("variants"));
  if (!arg("draws").is_none()) r.draws = pair_specs(arg("draws"), "draws");
  r.runs = optional_of<long>(arg("runs"), "runs");
  r.batch = optional_of<long>(arg("batch"), "batch");
  r.max_runs = optional_of<long>(arg("max_runs"), "max_runs");
  r.seed = optional_of<std::int64_t>(arg("seed"), "seed");
  r.ci = optional_of<std::string>(arg("ci"), "ci");
  r.confidence = optional_of<double>(arg("confidence"), "confidence");
  r.until_halfwidth = optional_of<double>(arg("until_halfwidth"), "until_halfwidth");
  r.prior_flights = optional_of<long>(arg("prior_flights"), "prior_flights");
  r.prior_learning = optional_of<std::string>(arg("prior_learning"), "prior_learning");
  r.set = e.set;
  for (auto& s : overrides_of(arg("set"), "set")) r.set.push_back(std::move(s));
  r.params = e.params;
  for (const auto& p : strings_of(arg("params"), "params")) r.params.emplace_back(p);
  if (!arg("params_for").is_none()) r.params_for = pair_specs(arg("params_for"), "params_for");
  const int threads = optional_of<int>(arg("threads"), "threads").value_or(0);
  check_threads(threads);
  check_unchanged(e);
  const VerifySetup s = make_verify_setup(r);
  const StopGuard guard;
  CampaignOutcome o;
  std::string runs, summary, comparison;
  {
    const py::gil_scoped_release release;
    CampaignComm one_process;
    CampaignHooks hooks;
    hooks.threads = threads;
    hooks.stop = guard.flag();
    o = run_campaign(s, {}, nullptr, one_process, hooks);
    if (!o.interrupted) {
      runs_csv(s, o.records, o.runs, [&runs](const std::string& text) { runs += text; });
      summary = summary_csv(s, summarize(s.settings, o.records, o.runs, threads));
      comparison = comparison_csv(s, compare_controllers(s.settings, o.records, o.runs, threads));
    }
  }
  guard.raise_if_stopped();
  py::dict out;
  out["runs"] = columns_of_csv(runs, "runs.csv");
  out["summary"] = columns_of_csv(summary, "summary.csv");
  out["comparison"] = columns_of_csv(comparison, "comparison.csv");
  out["n_runs"] = o.runs;
  out["variants"] = [&s] {
    py::list l;
    for (std::size_t j = 0; j < s.settings.controllers.size(); ++j) l.append(s.settings.variant_name(j));
    return l;
  }();
  out["stop_reason"] = o.stop_reason;
  out["fingerprint_sha256"] = s.fingerprint_sha256;
  return out;
}

py::dict tune(const PyExperiment& e, const std::string& controller, const py::kwargs& kw) {
  const Keywords arg(kw, "tune",
                     {"budget", "algorithm", "local_algorithm", "seed", "spaces", "param", "constraints", "max_time",
                      "set", "params", "threads"});
  TuneRequest r;
  r.experiment = e.ex.path;
  r.controller = controller;
  r.spaces = strings_of(arg("spaces"), "spaces");
  r.params = strings_of(arg("param"), "param");
  r.set = e.set;
  for (auto& s : overrides_of(arg("set"), "set")) r.set.push_back(std::move(s));
  r.params_files = e.params;
  for (const auto& p : strings_of(arg("params"), "params")) r.params_files.emplace_back(p);
  r.constraints = strings_of(arg("constraints"), "constraints");
  r.algorithm = optional_of<std::string>(arg("algorithm"), "algorithm");
  r.local_algorithm = optional_of<std::string>(arg("local_algorithm"), "local_algorithm");
  r.budget = optional_of<long>(arg("budget"), "budget");
  r.max_time = optional_of<double>(arg("max_time"), "max_time");
  r.seed = optional_of<std::int64_t>(arg("seed"), "seed");
  r.threads = optional_of<int>(arg("threads"), "threads").value_or(0);
  check_threads(r.threads);
  check_unchanged(e);
  TuneStart start = make_tune_start(r);
  TuneSetup& setup = start.setup;
  const StopGuard guard;
  setup.problem.search.stop = guard.flag();
  std::string history = history_header(setup.problem.params, setup.problem.objective, setup.problem.constraints);
  TuneResult result;
  {
    const py::gil_scoped_release release;
    result = run_tuning(setup.problem, [&history](const TuneEvaluation& ev) { append_history_row(history, ev); }, {});
  }
  guard.raise_if_stopped();
  py::dict best;
  for (std::size_t i = 0; i < setup.problem.params.size(); ++i)
    best[py::str(setup.problem.params[i].key.name())] = result.best[i];
  py::dict out;
  out["history"] = columns_of_csv(history, "history.csv");
  out["best"] = best;
  out["best_toml"] = best_toml(setup, result, "quadtune.tune (Python)");
  out["evaluations"] = result.search.evaluations;
  out["stop_reason"] = result.search.stop_reason;
  out["train_cost_start"] = result.train_start.cost;
  out["train_cost_best"] = result.train_best.cost;
  out["validation_cost_start"] = result.validation_start.cost;
  out["validation_cost_best"] = result.validation_best.cost;
  out["feasible"] = result.search.best_feasible;
  out["warnings"] = [&] {
    py::list l;
    for (const std::string& w : {validation_warning(result), infeasible_warning(setup, result)})
      if (!w.empty()) l.append(w);
    return l;
  }();
  return out;
}

}  // namespace
}  // namespace quadtune::python

PYBIND11_MODULE(quadtune, m) {
  namespace qp = quadtune::python;
  namespace py = pybind11;
  using py::arg;
  m.doc() = "quadtune: the quadrotor closed loop of the command line, for Python (docs/python.md).";
  m.attr("__version__") = quadtune::kVersion;
  m.attr("git_commit") = quadtune::kGitCommit;
  m.attr("controllers") = quadtune::controller_names();
  py::register_exception<quadtune::ConfigError>(m, "ConfigError", PyExc_ValueError);
  // A value of the wrong type inside a dict or list argument (a non-str draw spec, say) is a
  // TypeError, as for a wrong top-level argument, not pybind11's RuntimeError.
  py::register_exception_translator([](std::exception_ptr p) {
    try {
      if (p) std::rethrow_exception(p);
    } catch (const py::cast_error& e) {
      PyErr_SetString(PyExc_TypeError, e.what());
    }
  });

  py::class_<qp::PyExperiment>(m, "Experiment", "A loaded, validated experiment file (quadtune.load).")
      .def_property_readonly("name", [](const qp::PyExperiment& e) { return e.ex.name; })
      .def_property_readonly("description", [](const qp::PyExperiment& e) { return e.ex.description; })
      .def_property_readonly("path", [](const qp::PyExperiment& e) { return e.ex.path; })
      .def_property_readonly("config_sha256", [](const qp::PyExperiment& e) { return e.ex.config_sha256; })
      .def_property_readonly("set", [](const qp::PyExperiment& e) { return e.set; },
                             "The overrides it was loaded with, as --set takes them")
      .def_property_readonly(
          "config",
          [](const qp::PyExperiment& e) {
            return py::module_::import("json").attr("loads")(e.ex.resolved.dump());
          },
          "The resolved configuration (the manifest's \"config\") as a dict")
      .def(
          "__getitem__",
          [](const qp::PyExperiment& e, const std::string& key) {
            return quadtune::get_number(e.ex.scenario, quadtune::parse_key_ref(key));
          },
          "A numeric key's value, e.g. exp[\"plant.mass\"] or exp[\"position_gains.k[0]\"]")
      .def("__repr__", [](const qp::PyExperiment& e) {
        return "<quadtune.Experiment " + e.ex.name + " from " + e.ex.path.string() + ">";
      });

  py::class_<qp::PyRun>(m, "Run", "One flight (quadtune.simulate): status, metrics, time series.")
      .def_readonly("status", &qp::PyRun::status, "\"ok\" or \"diverged\"")
      .def_readonly("reason", &qp::PyRun::reason, "Why a diverged flight ended (\"\" when ok)")
      .def_readonly("controller", &qp::PyRun::controller)
      .def_readonly("seed", &qp::PyRun::seed)
      .def_readonly("rows", &qp::PyRun::rows, "Control steps flown")
      .def_readonly("t_end", &qp::PyRun::t_end, "Time the flight ended (s)")
      .def_readonly("metrics", &qp::PyRun::metrics,
                    "metrics.csv as columns: {\"channel\": [...], \"metric\": [...], \"value\": array}")
      .def_readonly("saturation", &qp::PyRun::saturation, "Steps with each input clipped")
      .def_readonly("timeseries", &qp::PyRun::timeseries,
                    "timeseries.csv as {column: float64 array} (views of one array), or None")
      .def_readonly("final_state", &qp::PyRun::final_state, "x y z vx vy vz phi theta psi p q r at the end")
      .def(
          "metric",
          [](const qp::PyRun& r, const std::string& metric, const std::string& channel) -> py::object {
            const auto ch = r.metrics["channel"].cast<py::list>(), me = r.metrics["metric"].cast<py::list>();
            const auto v = r.metrics["value"].cast<py::array_t<double>>();
            for (py::ssize_t i = 0; i < static_cast<py::ssize_t>(ch.size()); ++i)
              if (ch[i].cast<std::string>() == channel && me[i].cast<std::string>() == metric) return py::float_(v.at(i));
            throw quadtune::ConfigError("metric: found " + metric + " on " + channel +
                                        ", expected a row of metrics.csv (docs/outputs.md)");
          },
          arg("metric"), arg("channel"), "One value of metrics.csv, e.g. run.metric(\"RMSE\", \"x\")")
      .def("__repr__", [](const qp::PyRun& r) {
        return "<quadtune.Run " + r.controller + " seed " + std::to_string(r.seed) + ": " + r.status + ", " +
               std::to_string(r.rows) + " steps>";
      });

  m.def("load", &qp::load, arg("path"), arg("params") = py::list(), arg("set") = py::none(),
        "load(path, params=[], set=None) -> Experiment\n\n"
        "Reads and validates an experiment file as every command does: `params` are override files "
        "(--params, the later wins), `set` a dict {key: value} or a list of \"key=value\" (--set). "
        "Raises quadtune.ConfigError with the CLI's message (file:line: key: found X, expected Y).");
  m.def("simulate", &qp::simulate_one, arg("exp"), arg("controller") = py::none(), arg("seed") = py::none(),
        arg("timeseries") = true, arg("noise") = py::none(), arg("disturbances") = py::none(),
        "simulate(exp, controller=None, seed=None, timeseries=True, noise=None, disturbances=None) -> Run\n\n"
        "One flight, as `quadtune simulate EXP --controller C --seed N [--no-noise] [--no-disturbances]`. "
        "None keeps the experiment's value.");
  m.def("simulate_batch", &qp::simulate_many, arg("exp"), arg("seeds"), arg("controller") = py::none(),
        arg("threads") = 0, arg("noise") = py::none(), arg("disturbances") = py::none(),
        "simulate_batch(exp, seeds, controller=None, threads=0, ...) -> dict of columns\n\n"
        "One flight per seed, in parallel (OpenMP, the GIL released): {\"seed\", \"status\", \"reason\", "
        "\"rows\", \"t_end\", then \"<METRIC>:<channel>\" for every row of metrics.csv}, one entry per seed "
        "whatever `threads`.");
  m.def("verify", &qp::verify, arg("exp"),
        "verify(exp, *, controllers=None, variants=None, draws=None, runs=None, seed=None, batch=None, "
        "ci=None, confidence=None, until_halfwidth=None, max_runs=None, prior_flights=None, "
        "prior_learning=None, set=None, params=None, params_for=None, threads=0) -> dict\n\n"
        "A Monte Carlo campaign, as `quadtune verify` with the flags of those names; returns "
        "{\"runs\", \"summary\", \"comparison\"} (runs.csv, summary.csv, comparison.csv as columns), "
        "\"n_runs\", \"variants\", \"stop_reason\", \"fingerprint_sha256\". Writes nothing.");
  m.def("tune", &qp::tune, arg("exp"), arg("controller"),
        "tune(exp, controller, *, budget=None, algorithm=None, local_algorithm=None, seed=None, "
        "spaces=None, param=None, constraints=None, max_time=None, set=None, params=None, threads=0) -> dict\n\n"
        "A search, as `quadtune tune` with the flags of those names; returns {\"history\"} "
        "(history.csv as columns), \"best\" {key: value}, \"best_toml\" (best.toml's text), "
        "\"evaluations\", \"stop_reason\", the training and validation costs, \"feasible\", \"warnings\". "
        "Writes nothing.");
  m.def("number_text", py::overload_cast<double>(&quadtune::number_text), arg("v"),
        "The shortest text that reads back as exactly v: how the CLI writes every number");
}

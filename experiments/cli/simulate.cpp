// `quadtune simulate` and `quadtune validate`: one flight to files; experiment files checked.
#include <chrono>
#include <cmath>
#include <cstdio>
#include <memory>
#include <optional>

#include <CLI/CLI.hpp>

#include "experiments/cli/commands.h"
#include "experiments/cli/common.h"
#include "experiments/io/config.h"
#include "experiments/io/output.h"
#include "experiments/io/output_folder.h"
#include "experiments/io/provenance.h"
#include "experiments/study/reproduce.h"
#include "experiments/workflows/settings.h"

namespace quadtune::cli {
namespace fs = std::filesystem;
namespace {

struct SimulateArgs {
  std::string experiment;
  std::optional<std::string> controller;
  std::optional<std::int64_t> seed;
  bool no_noise = false, no_disturbances = false, quiet = false;
  std::vector<std::string> set, params;
  std::string out;
  std::optional<std::string> init_weights;
  std::vector<std::string> timeseries;  // --timeseries every N | none
};

// --timeseries: every N (rows k with k % N == 0; default every 1) or none (no timeseries.csv).
struct TimeseriesChoice {
  long every = 1;  // 0: none
};
constexpr std::int64_t kMaxEvery = 1000000000;

// The flags that are shorthands for keys, as overrides (applied after --params and --set).
std::vector<std::string> overrides_of(const SimulateArgs& a) {
  std::vector<std::string> o = a.set;
  if (a.controller) o.push_back("experiment.controller=\"" + *a.controller + "\"");
  if (a.seed) o.push_back("experiment.seed=" + std::to_string(*a.seed));
  if (a.no_noise) o.push_back("noise.enabled=false");
  if (a.no_disturbances) o.push_back("disturbances.enabled=false");
  return o;
}

TimeseriesChoice parse_timeseries(const std::vector<std::string>& v) {
  std::string found;
  for (const auto& t : v) found += (found.empty() ? "" : " ") + t;
  const std::string expected =
      ", expected \"every N\" (N a decimal integer in [1, " + std::to_string(kMaxEvery) + "]) or \"none\"";
  if (v.empty()) return {};
  if (v.size() == 1 && v[0] == "none") return {0};
  if (v.size() != 2 || v[0] != "every") throw ConfigError("--timeseries: found \"" + found + "\"" + expected);
  std::int64_t n = 0;
  const std::string err = check_decimal_integer(v[1], 1, kMaxEvery, &n);
  if (!err.empty()) throw ConfigError("--timeseries every: " + err);
  return {static_cast<long>(n)};
}

void load_init_weights(Experiment& ex, const std::string& wf) {
  if (ex.scenario.controller.kind != ControllerKind::kFel)
    throw ConfigError("--init-weights " + wf + ": found controller " +
                      std::string(to_string(ex.scenario.controller.kind)) +
                      ", expected the fel controller (only it has weights)");
  std::string text;
  try {
    text = read_text_file(wf, "a weights file (fel_weights.json)");  // a regular file within the size limit
  } catch (const ConfigError& e) {
    throw ConfigError(std::string("--init-weights ") + e.what());
  }
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(text);
  } catch (const nlohmann::json::exception& e) {
    throw ConfigError(wf + ": found invalid JSON (" + std::string(e.what()) +
                      "), expected a fel_weights.json");
  }
  auto w = fel_weights_from_json(j.is_object() && j.contains("weights") ? j.at("weights") : j, wf);
  for (int a = 0; a < 3; ++a)
    if (w[a].hidden != ex.scenario.controller.fel.hidden)
      throw ConfigError(
          wf + ": " +
          std::string(a == 0   ? "phi"
                      : a == 1 ? "theta"
                               : "psi") +
          ".hidden: found " + std::to_string(w[a].hidden) +
          ", expected attitude.fel.hidden = " + std::to_string(ex.scenario.controller.fel.hidden));
  ex.scenario.controller.fel_initial_weights = std::move(w);
  // The weights are part of the configuration: record where they came from and what they were.
  ex.resolved["attitude"]["fel"]["initial_weights"] = {{"file", wf}, {"sha256", sha256_hex(text)}};
  ex.config_sha256 = config_hash(ex.resolved);
}

void print_table(const RunResult& r, std::FILE* out) {
  std::fprintf(out, "%-6s", "");
  for (auto m : kMetricNames) std::fprintf(out, " %12.*s", static_cast<int>(m.size()), m.data());
  std::fprintf(out, "\n");
  for (int c = 0; c < kNumChannels; ++c) {
    std::fprintf(out, "%-6.*s", static_cast<int>(kChannelNames[c].size()), kChannelNames[c].data());
    for (int m = 0; m < 7; ++m) {
      const double v = r.metrics.channel[c][m];
      if (std::isnan(v))
        std::fprintf(out, " %12s", "-");
      else
        std::fprintf(out, " %12.5g", v);
    }
    std::fprintf(out, "\n");
  }
}

// The CSV sink (none with --timeseries none), stopping the flight when SIGINT or SIGTERM arrives.
class StoppableSink final : public StepSink {
 public:
  StoppableSink(const fs::path& p, long every) {
    if (every > 0) csv_.emplace(p, every);
  }
  void begin(std::span<const std::string> extra) override {
    if (csv_) csv_->begin(extra);
  }
  void record(const StepRecord& row, std::span<const double> extra) override {
    if (stop_requested()) throw Interrupted{};
    if (csv_) csv_->record(row, extra);
  }
  bool writes() const { return csv_.has_value(); }
  long rows_written() const { return csv_ ? csv_->rows_written() : 0; }
  void commit() {
    if (csv_) csv_->commit();
  }

 private:
  std::optional<TimeseriesCsvSink> csv_;
};

// The manifest's "fel" object: the hyperparameters, the adaptation step they mean (sim/fel.h) and
// where the initial weights came from.
nlohmann::json fel_manifest(const Scenario& sc, const SimulateArgs& args) {
  const auto& f = sc.controller.fel;
  return {
      {"hidden", f.hidden},
      {"learning_rate", {f.learning_rate[0], f.learning_rate[1], f.learning_rate[2]}},
      {"output_scale", f.output_scale},
      // The normalised step (sim/fel.h): per control step, u_nn at the current input moves
      // by adaptation_step x u_pid to first order, whatever output_scale, hidden or u_max.
      {"adaptation",
       {{"rule", "eta / |dy/dW|^2 (normalised LMS) in units of u / u_max, sim/fel.h"},
        {"u_max_Nm", {sc.limits.torque_max_Nm[0], sc.limits.torque_max_Nm[1], sc.limits.torque_max_Nm[2]}},
        {"adaptation_step", {f.learning_rate[0], f.learning_rate[1], f.learning_rate[2]}},
        {"adaptation_rate_per_s",
         {f.learning_rate[0] / sc.control_period_s, f.learning_rate[1] / sc.control_period_s,
          f.learning_rate[2] / sc.control_period_s}}}},
      {"initialisation", sc.controller.fel_initial_weights
                             ? nlohmann::json{{"from_file", *args.init_weights}}
                             : nlohmann::json{{"uniform_range", f.init_range},
                                              {"output_uniform_range", f.init_output_range},
                                              {"stream", std::string(kStreamFelInit)},
                                              {"seed", sc.seed}}}};
}

int run_simulate(const SimulateArgs& args, const std::string& command_line) {
  Experiment ex;
  TimeseriesChoice series;
  try {
    series = parse_timeseries(args.timeseries);
    std::vector<fs::path> params(args.params.begin(), args.params.end());
    ex = load_checked_experiment(args.experiment, overrides_of(args), params);
    if (args.init_weights) load_init_weights(ex, *args.init_weights);
  } catch (const ConfigError& e) {
    error("simulate", e.what());
    return kExitBadInput;
  }
  const Scenario& sc = ex.scenario;
  const std::string ctrl(to_string(sc.controller.kind));
  const fs::path out = args.out.empty() ? fs::path("results") / "simulate" /
                                              (ex.name + "-" + ctrl + "-seed" + std::to_string(sc.seed))
                                        : fs::path(args.out);
  try {
    OutputFolder folder(out);
    StoppableSink ts(folder.path("timeseries.csv"), series.every);
    const auto t0 = std::chrono::steady_clock::now();
    RunResult r;
    try {
      r = simulate(sc, &ts);
    } catch (const Interrupted&) {
      return interrupted("simulate", out);
    }
    const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    ts.commit();
    if (ts.writes()) folder.add("timeseries.csv");
    folder.write("metrics.csv", metrics_csv(r));

    nlohmann::json m = command_provenance(command_line);
    m.update(experiment_provenance(ex));
    m["params_files"] = args.params;
    m["status"] = std::string(to_string(r.status));
    m["reason"] = r.reason;
    m["t_end"] = r.t_end;
    m["rows"] = r.rows;
    m["wall_seconds"] = wall;
    m["timeseries"] = ts.writes() ? nlohmann::json{{"every", series.every}, {"rows", ts.rows_written()}}
                                  : nlohmann::json("none");
    m["saturation_steps"] = {{"thrust", r.saturation.thrust},
                             {"tau_phi", r.saturation.torque[0]},
                             {"tau_theta", r.saturation.torque[1]},
                             {"tau_psi", r.saturation.torque[2]},
                             {"tilt", r.saturation.tilt}};
    if (sc.controller.kind == ControllerKind::kFel) {
      m["fel"] = fel_manifest(sc, args);
      nlohmann::json w = {{"description",
                           "FEL network weights at the end of the run (eq. 30): "
                           "w1 is H x 3 row-major; load with --init-weights"},
                          {"weights", fel_weights_to_json(*r.fel_final_weights)}};
      folder.write("fel_weights.json", w.dump(1) + "\n");
    }
    if (stop_requested()) return interrupted("simulate", out);  // a signal while the files were written
    folder.commit(std::move(m));

    if (!args.quiet) {
      std::printf("%s  controller=%s  seed=%llu  status=%s%s%s  (%.3f s wall)\n", ex.name.c_str(),
                  ctrl.c_str(), static_cast<unsigned long long>(sc.seed),
                  std::string(to_string(r.status)).c_str(), r.reason.empty() ? "" : ": ", r.reason.c_str(),
                  wall);
      print_table(r, stdout);
      std::printf("wrote %s\n", out.string().c_str());
    }
    return r.status == RunStatus::kOk ? kExitOk : kExitDiverged;
  } catch (...) {
    return exit_code_of_current_exception("simulate");
  }
}

}  // namespace

Runner add_simulate(CLI::App& app, const std::string& command_line) {
  auto a = std::make_shared<SimulateArgs>();
  auto* s = app.add_subcommand("simulate",
                               "Fly one experiment once; write timeseries.csv, metrics.csv, manifest.json");
  // Not ->required(): `--timeseries none exp.toml` hands the file to --timeseries (it takes 1 or 2
  // values), and the runner gives it back.
  s->add_option("experiment", a->experiment,
                "Experiment file (TOML), e.g. experiments/conical.toml (required)");
  s->add_option("--controller", a->controller, "Attitude controller (overrides experiment.controller)")
      ->check(CLI::IsMember(controller_names()));
  s->add_option("--seed", a->seed,
                "Run seed >= 0: measurement noise and FEL initialisation streams (overrides experiment.seed)")
      ->check(DecimalInteger(0, std::numeric_limits<std::int64_t>::max()));
  s->add_flag("--no-noise", a->no_noise, "Disable measurement noise (noise.enabled = false)");
  s->add_flag("--no-disturbances", a->no_disturbances, "Disable disturbances (disturbances.enabled = false)");
  s->add_option("--params", a->params,
                "Override file in experiment-key space (e.g. a best.toml), laid over the experiment "
                "(repeatable; the later wins)")
      ->allow_extra_args(false);
  s->add_option(
       "--set", a->set,
       "Override a key of the experiment file, e.g. --set plant.mass=0.44 (repeatable, after --params)")
      ->allow_extra_args(false);
  s->add_option("--out", a->out, "Output directory (default results/simulate/<name>-<controller>-seed<N>)")
      ->check(NonEmptyPath());
  s->add_option("--init-weights", a->init_weights,
                "FEL only: start from the weights in this file (a fel_weights.json)");
  s->add_option("--timeseries", a->timeseries,
                "timeseries.csv: \"every N\" writes rows k with k % N == 0 (default every 1: all rows); "
                "\"none\" writes no "
                "timeseries.csv (the manifest says so). Place it after the experiment file")
      ->expected(1, 2)
      ->allow_extra_args(false)
      ->type_name("every N|none");
  s->add_flag("--quiet", a->quiet, "Do not print the metrics table");
  return [a, command_line] {
    if (a->experiment.empty() && a->timeseries.size() == 2 && a->timeseries[0] == "none") {
      a->experiment = a->timeseries[1];
      a->timeseries.pop_back();
    }
    if (a->experiment.empty()) {
      error("simulate", "found no experiment file, expected one (quadtune simulate EXPERIMENT.toml ...)");
      return kExitBadInput;
    }
    return run_simulate(*a, command_line);
  };
}

Runner add_validate(CLI::App& app) {
  struct Args {
    std::vector<std::string> experiments, set, params;
  };
  auto a = std::make_shared<Args>();
  auto* v = app.add_subcommand(
      "validate",
      "Check experiment files (and study configurations such as paper.toml) without running them");
  v->add_option("experiments", a->experiments, "Experiment files or study configurations (TOML)")->required();
  v->add_option("--params", a->params, "Override file, as for simulate (repeatable)")
      ->allow_extra_args(false);
  v->add_option("--set", a->set, "Override a key, as for simulate (repeatable)")->allow_extra_args(false);
  return [a] {
    int rc = kExitOk;
    std::vector<fs::path> params(a->params.begin(), a->params.end());
    for (const auto& f : a->experiments) {
      try {
        if (is_study_config(f)) {  // paper.toml: its full and --quick values, and its experiments
          if (!a->set.empty() || !a->params.empty())
            throw ConfigError(f +
                              ": a study configuration (it has a [study] table); --set and --params "
                              "apply to experiment files only");
          const StudyConfig full = load_study_config(f, false);
          load_study_config(f, true);
          for (const auto& e : full.study.experiments) load_checked_experiment(e);
          load_checked_experiment(full.study.position_experiment);
          std::printf("%s: ok (study configuration of %zu experiments, full and --quick)\n", f.c_str(),
                      full.study.experiments.size());
          continue;
        }
        const Experiment ex = load_checked_experiment(f, a->set, params);
        std::printf("%s: ok (%s, %ld steps of %g s, controller %s, config_sha256 %s)\n", f.c_str(),
                    ex.name.c_str(), ex.scenario.steps(), ex.scenario.control_period_s,
                    std::string(to_string(ex.scenario.controller.kind)).c_str(), ex.config_sha256.c_str());
      } catch (const ConfigError& e) {
        error("validate", e.what());
        rc = kExitBadInput;
      }
    }
    return rc;
  };
}

}  // namespace quadtune::cli

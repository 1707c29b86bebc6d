// `quadtune identify`: fit the plant of eq. (1)-(4) to a logged flight (tuning/identify.h) and write
// identified.toml (an override file for --params), report.md, residuals.png and manifest.json.
#include <cmath>
#include <cstdio>
#include <memory>
#include <sstream>

#include <CLI/CLI.hpp>

#include "experiments/cli/commands.h"
#include "experiments/cli/common.h"
#include "experiments/io/config.h"
#include "experiments/io/flight_log.h"
#include "experiments/io/log_map.h"
#include "experiments/io/output.h"
#include "experiments/io/output_folder.h"
#include "experiments/io/plot.h"
#include "experiments/io/provenance.h"
#include "experiments/workflows/settings.h"
#include "sim/keys.h"
#include "tuning/identify.h"

namespace quadtune::cli {
namespace fs = std::filesystem;
namespace {

struct IdentifyArgs {
  std::vector<std::string> logs;
  std::string map, experiment, columns = "auto", out;
  std::vector<std::string> fit, set, params;
  int segment_steps = 50, threads = 1;
  bool quiet = false;
  ProgressOptions progress;
};

constexpr const char* kStateUnits[12] = {"m", "m", "m", "m/s", "m/s", "m/s", "rad", "rad", "rad", "rad/s", "rad/s", "rad/s"};

// The state components the fit observed: all 12 with the true state, the pose in measured mode.
std::vector<int> observed_states(LogColumns c) {
  if (c == LogColumns::kTrue) return {0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11};
  return {0, 1, 2, 6, 7, 8};
}

std::string allowed_fit_names() {
  std::string s;
  for (std::size_t i = 0; i < kIdentifyParameterNames.size(); ++i)
    s += (i == 0 ? "" : i + 1 == kIdentifyParameterNames.size() ? " or " : ", ") + std::string(kIdentifyParameterNames[i]);
  return s;
}

std::string identified_toml(const IdentifyResult& r, const std::string& command) {
  std::string t =
      "# quadtune identify: the fitted plant as an override file (quadtune simulate|tune|verify --params "
      "identified.toml).\n";
  t += "# command: " + command + "\n";
  for (const auto& p : r.parameters)
    t += "# " + p.name + ": " + number_text(p.estimate) + " +- " + number_text(p.std_error) +
         " (standard error; start " + number_text(p.start) +
         (p.identifiable ? "" : "; NOT identifiable from this log") + ")\n";
  t += "# constant disturbances (d_*), when fitted, are nuisance parameters: reported above, not written as "
       "keys.\n";
  for (const auto& p : r.parameters)
    if (p.name.rfind("plant.", 0) == 0 && p.identifiable)
      t += p.name + " = " + number_text(p.estimate) + "\n";
  return t;
}

// The estimates and correlations, as tables.
void estimate_tables(std::ostringstream& o, const IdentifyResult& r) {
  o << "## Estimates\n\n| parameter | start | estimate | standard error | 95 % interval | identifiable "
       "|\n|---|---|---|---|---|---|\n";
  for (const auto& p : r.parameters)
    o << "| `" << p.name << "` | " << number_text(p.start, 6) << " | " << number_text(p.estimate, 9) << " | "
      << number_text(p.std_error, 3) << " | [" << number_text(p.ci_low, 7) << ", "
      << number_text(p.ci_high, 7) << "] | " << (p.identifiable ? "yes" : "**no**") << " |\n";
  if (!r.covariance_message.empty()) o << "\nCovariance: " << r.covariance_message << "\n";
  o << "\n## Correlation\n\n|";
  for (const auto& p : r.parameters) o << " | `" << p.name << "`";
  o << " |\n|---";
  for (std::size_t i = 0; i < r.parameters.size(); ++i) o << "|---";
  o << "|\n";
  for (std::size_t i = 0; i < r.parameters.size(); ++i) {
    o << "| `" << r.parameters[i].name << "`";
    for (std::size_t j = 0; j < r.parameters.size(); ++j)
      o << " | " << number_text(r.correlation(static_cast<long>(i), static_cast<long>(j)), 3);
    o << " |\n";
  }
}

std::string report(const IdentifyResult& r, const IdentifyArgs& a, const FlightLog& log, LogColumns columns,
                   const std::string& map, const std::string& command, const std::string& plot_error) {
  std::ostringstream o;
  std::string files;
  for (const auto& f : a.logs) files += (files.empty() ? "" : ", ") + f;
  o << "# quadtune identify: " << files << "\n\nCommand: `" << command << "`\n\n";
  o << "Log map: " << (map.empty() ? "none (the timeseries.csv names)" : map) << "; " << log.rows()
    << " rows on the " << number_text(log.control_period_s) << " s grid in " << log.piece_starts.size() + 1
    << " piece(s) (cut at gaps); " << (log.mixer ? "inputs from rotor commands through the mixer" : "inputs T, tau")
    << ".\n\n";
  o << "Columns: " << to_string(columns) << "; segments of " << a.segment_steps << " control periods ("
    << r.num_segments << " segments";
  if (r.num_rows_unused > 0) o << "; " << r.num_rows_unused << " rows in pieces shorter than a segment left out";
  o << "); " << r.num_residuals << " residuals, " << r.num_free_parameters
    << " free parameters; residual variance sigma^2 = " << number_text(r.residual_variance, 6)
    << " (standard errors scaled by it).\n\n";
  estimate_tables(o, r);
  o << "\n## Residual RMS per fitted state (logged - predicted)\n\n| state | RMS | unit |\n|---|---|---|\n";
  for (int i : observed_states(columns))
    o << "| " << kStateNames[i] << " | " << number_text(r.residual_rms[i], 4) << " | " << kStateUnits[i] << " |\n";
  o << "\n## How to read this\n\n"
    << "- An estimate is trustworthy when its standard error is small against it and its 95 % interval "
       "is narrow; `identifiable: no` means this log cannot tell the parameter apart from others (fly "
       "more varied manoeuvres, or hold it at a known value).\n"
    << "- |correlation| near 1 between two parameters: the log fixes a combination of them, not each "
       "(from states alone the thrust coefficient and the mass are seen only as k_T / m: fit one, hold the "
       "other).\n"
    << "- sigma^2 near 1 (measured columns) says the residuals are as large as the noise the experiment "
       "states; much more than 1, the model misses something (delays, drag, a wrong noise std).\n"
    << "- In residuals.png, each left panel is logged minus predicted over time for one fitted state: it "
       "should look like noise around 0. Drift or a pattern that repeats with the manoeuvres is unmodelled "
       "dynamics. The right panels show logged (grey) against predicted (blue) on a short window, "
       "where both can be seen.\n";
  o << "\n## Ceres\n\n"
    << r.iterations << " iterations, termination " << r.termination << ", "
    << number_text(r.solver_seconds, 4) << " s.\n\n```\n"
    << r.brief_report << "\n```\n\n![residuals](residuals.png)\n";
  if (!plot_error.empty()) o << "\n(residuals.png not drawn: " << plot_error << ")\n";
  return o.str();
}

// For gnuplot: per row in a segment, t, then per fitted state the logged value, the prediction and
// logged - predicted ("nan" where the state was not observed: gnuplot skips it); a blank line
// where the rows are not consecutive (gnuplot breaks the line there).
std::string prediction_csv(const FlightLog& log, const IdentifyResult& r, const std::vector<int>& states) {
  std::string out = "t";
  for (int i : states) out += std::string(",") + kStateNames[i] + "," + kStateNames[i] + "_pred," + kStateNames[i] + "_res";
  out += '\n';
  std::size_t previous = log.rows();
  for (std::size_t k = 0; k < log.rows(); ++k) {
    if (!std::isfinite(r.predicted[k][states.front()])) continue;
    if (previous != log.rows() && previous + 1 != k) out += '\n';
    previous = k;
    append_number(out, log.t[k]);
    for (int i : states) {
      for (double v : {log.state[k][i], r.predicted[k][i], log.state[k][i] - r.predicted[k][i]}) {
        out += ',';
        append_number(out, v);
      }
    }
    out += '\n';
  }
  return out;
}

// Left: residuals over the whole log per fitted state; right (the pose): logged vs predicted on
// [zoom_from, zoom_to]. With the true state a third column holds the velocities' and rates'
// residuals.
std::string residual_plot_script(const std::vector<int>& states, double zoom_from, double zoom_to) {
  const bool full = states.size() == 12;
  std::string s = png_terminal("residuals.png", full ? 1500 : 1100, 1300);
  s += "set datafile separator ','\nset grid\nset multiplot layout 6," +
       std::string(full ? "3" : "2") + " title 'residuals: logged - predicted by the fitted model (left" +
       (full ? ", right" : "") + "); logged (grey) vs predicted (blue), " + number_text(zoom_from, 4) + " to " +
       number_text(zoom_to, 4) + " s (middle)'\n";
  auto col = [&](int i) {  // gnuplot column of state i's logged value
    return 2 + 3 * static_cast<int>(std::find(states.begin(), states.end(), i) - states.begin());
  };
  auto residual = [&](int i) {
    return std::string("set autoscale x\nset xlabel 't (s)'\nset ylabel '") + kStateNames[i] + " residual (" +
           kStateUnits[i] + ")'\nplot '.pred.csv' using 1:" + std::to_string(col(i) + 2) +
           " with points pt 7 ps 0.3 lc rgb '#d62728' notitle\n";
  };
  for (int i : {0, 1, 2, 6, 7, 8}) {
    s += residual(i);
    s += "set xrange [" + number_text(zoom_from) + ":" + number_text(zoom_to) + "]\nset ylabel '" +
         kStateNames[i] + " (" + kStateUnits[i] + ")'\nplot '.pred.csv' using 1:" + std::to_string(col(i)) +
          " with points pt 7 ps 0.5 lc rgb '#999999' notitle, '' using 1:" + std::to_string(col(i) + 1) +
         " with lines lw 2 lc rgb '#1f77b4' notitle\n";
    if (full) s += residual(i + 3);
  }
  return s + "unset multiplot\n";
}

// What identify reads before it fits: the experiment, the options from the flags, the log.
// Throws ConfigError or std::invalid_argument naming the flag or file.
struct IdentifyInputs {
  Experiment ex;
  IdentifyLog log;
  IdentifyOptions opt;
  ModelParameters start;
};

IdentifyInputs read_identify_inputs(const IdentifyArgs& a) {
  IdentifyInputs in;
  in.ex =
      load_checked_experiment(a.experiment, a.set, std::vector<fs::path>(a.params.begin(), a.params.end()));
  const Scenario& sc = in.ex.scenario;
  IdentifyOptions& opt = in.opt;
  if (a.columns != "auto" && !log_columns_from_string(a.columns))
    throw ConfigError("--columns: found \"" + a.columns + "\", expected auto, true or measured");
  if (!a.fit.empty()) opt.fit = a.fit;
  for (const auto& f : opt.fit)
    if (std::find(kIdentifyParameterNames.begin(), kIdentifyParameterNames.end(), f) ==
        kIdentifyParameterNames.end())
      throw ConfigError("--fit: found \"" + f + "\", expected " + allowed_fit_names());
  opt.segment_steps = a.segment_steps;
  opt.threads = a.threads;
  opt.position_noise_std_m = sc.noise.position_std_m > 0 ? sc.noise.position_std_m : opt.position_noise_std_m;
  opt.attitude_noise_std_rad =
      sc.noise.attitude_std_rad > 0 ? sc.noise.attitude_std_rad : opt.attitude_noise_std_rad;
  IdentifyLogRequest q;
  q.files.assign(a.logs.begin(), a.logs.end());
  q.map_file = a.map;
  if (in.ex.document) q.experiment_log = in.ex.document->root["log"].as_table();
  q.experiment_file = a.experiment;
  q.columns = a.columns;
  q.options.control_period_s = sc.control_period_s;
  q.options.integration_substeps = sc.integration_substeps;
  q.options.rotors = sc.rotors;
  q.options.min_rows = opt.segment_steps + 1;
  in.log = read_identify_log(q);
  opt.columns = in.log.columns;
  for (const auto& f : opt.fit)
    if ((f == "plant.thrust_coefficient" || f == "plant.drag_coefficient" || f == "plant.arm_length") &&
        !in.log.log.mixer)
      throw ConfigError("--fit: found " + f + ", expected it only on a log of rotor commands (a log map with "
                        "log.rotors); this log gives T and tau");
  std::string err;
  if (!opt.IsValid(&err)) throw ConfigError(err);
  in.start.plant = sc.plant;
  in.start.rotors = sc.rotors;
  return in;
}

// residuals.png from the fit's predictions; "" when drawn, else why not.
std::string draw_residuals(OutputFolder& folder, const IdentifyInputs& in, const IdentifyResult& r) {
  const FlightLog& log = in.log.log;
  const std::vector<int> states = observed_states(in.opt.columns);
  std::vector<double> used;  // times of the rows with a prediction
  for (std::size_t k = 0; k < log.rows(); ++k)
    if (std::isfinite(r.predicted[k][states.front()])) used.push_back(log.t[k]);
  if (used.empty()) return "no row was predicted";
  const double mid = used[used.size() / 2];
  const double from = std::max(used.front(), mid - 1.0), to = std::min(used.back(), mid + 1.0);
  folder.write(".pred.csv", prediction_csv(log, r, states));
  const std::string plot_error = run_gnuplot(folder.path(""), residual_plot_script(states, from, to));
  folder.remove(".pred.csv");
  return plot_error;
}

// The manifest's "identify" object: the log, the options, the estimates and how the fit ended.
nlohmann::json identify_manifest(const IdentifyArgs& a, const IdentifyInputs& in, const IdentifyResult& r) {
  nlohmann::json est = nlohmann::json::array();
  for (const auto& p : r.parameters)
    est.push_back(
        {{"name", p.name},
         {"start", p.start},
         {"estimate", p.estimate},
         {"std_error", std::isfinite(p.std_error) ? nlohmann::json(p.std_error) : nlohmann::json(nullptr)},
         {"identifiable", p.identifiable}});
  nlohmann::json files = nlohmann::json::array();
  for (const auto& f : a.logs) files.push_back({{"path", f}, {"sha256", file_sha256(f)}});
  return {{"log", a.logs.front()},
          {"log_sha256", file_sha256(a.logs.front())},
          {"log_files", files},
          {"map", in.log.map.empty() ? nlohmann::json(nullptr) : nlohmann::json(in.log.map)},
          {"map_sha256", a.map.empty() ? nlohmann::json(nullptr) : nlohmann::json(file_sha256(a.map))},
          {"columns", std::string(to_string(in.opt.columns))},
          {"columns_flag", a.columns},
          {"rotor_inputs", in.log.log.mixer.has_value()},
          {"segment_steps", in.opt.segment_steps},
          {"rows", in.log.log.rows()},
          {"pieces", in.log.log.piece_starts.size() + 1},
          {"rows_unused", r.num_rows_unused},
          {"estimates", est},
          {"termination", r.termination},
          {"iterations", r.iterations},
          {"converged", r.converged},
          {"covariance_ok", r.covariance_ok},
          {"residual_variance", r.residual_variance},
          {"solver_seconds", r.solver_seconds},
          {"threads", in.opt.threads}};
}

int run_identify(const IdentifyArgs& a, const std::string& command) {
  IdentifyInputs in;
  try {
    in = read_identify_inputs(a);
  } catch (const ConfigError& e) {
    error("identify", e.what());
    return kExitBadInput;
  } catch (const std::invalid_argument& e) {
    error("identify", e.what());
    return kExitBadInput;
  }
  if (!in.log.note.empty() && !a.quiet) std::fprintf(stderr, "identify: %s\n", in.log.note.c_str());
  const fs::path out =
      a.out.empty() ? fs::path("results") / "identify" / fs::path(a.logs.front()).stem() : fs::path(a.out);
  try {
    OutputFolder folder(out);
    in.opt.stop = &stop_flag();
    Progress progress(a.progress, !a.quiet,
                      "identify " + fs::path(a.logs.front()).filename().string() + ", iterations");
    in.opt.on_iteration = [&](long iteration, double cost) {
      char detail[48];
      std::snprintf(detail, sizeof detail, "cost %.6g", cost);
      progress.update(iteration, 0, detail);
    };
    const IdentifyResult r = identify(in.log.log, in.start, in.opt);
    progress.finish();
    if (r.interrupted) return interrupted("identify", out);
    folder.write("identified.toml", identified_toml(r, command));
    const std::string plot_error = draw_residuals(folder, in, r);
    if (plot_error.empty()) folder.add("residuals.png");
    folder.write("report.md", report(r, a, in.log.log, in.opt.columns, in.log.map, command, plot_error));
    nlohmann::json m = command_provenance(command);
    m.update(experiment_provenance(in.ex));
    m["identify"] = identify_manifest(a, in, r);
    m["status"] = r.converged ? "ok" : "not_converged";
    if (stop_requested()) return interrupted("identify", out);  // a signal while the files were written
    folder.commit(std::move(m));
    if (!a.quiet) {
      for (const auto& p : r.parameters)
        std::printf("%-24s %14.8g +- %-10.3g (start %g)%s\n", p.name.c_str(), p.estimate, p.std_error,
                    p.start, p.identifiable ? "" : "  not identifiable");
      std::printf("%s, %d iterations, %.2f s; wrote %s\n", r.termination.c_str(), r.iterations,
                  r.solver_seconds, out.string().c_str());
    }
    return kExitOk;
  } catch (...) {
    return exit_code_of_current_exception("identify");
  }
}

}  // namespace

Runner add_identify(CLI::App& app, const std::string& command_line) {
  auto a = std::make_shared<IdentifyArgs>();
  auto* c = app.add_subcommand(
      "identify",
      "Fit the plant (mass, inertias, constant disturbances, rotor coefficients) to a logged flight with Ceres");
  c->add_option("log", a->logs,
                "Flight log: a timeseries.csv (columns of docs/outputs.md), or with a log map one or more CSV "
                "files (one per topic), joined on time")
      ->required();
  c->add_option("--map", a->map,
                "Log map (TOML, a [log] table): time column and unit, state and input columns, units, frame, "
                "rotor commands, max_gap (README \"Logs from other tools\"); default: the experiment's [log], "
                "else the timeseries.csv names")
      ->check(NonEmptyPath());
  c->add_option("--experiment", a->experiment,
                "Experiment file: control period, integration, starting values")
      ->required();
  c->add_option("--fit", a->fit,
                "Parameters to fit (comma separated): " + allowed_fit_names() +
                    " (default plant.mass, plant.Ix, plant.Iy, plant.Iz; the rotor coefficients need rotor "
                    "commands in the log)")
      ->delimiter(',')
      ->allow_extra_args(false);
  c->add_option("--segment-steps", a->segment_steps, "Control periods per shooting segment (default 50)")
      ->check(DecimalInteger(1, 10000000));
  c->add_option("--columns", a->columns,
                "auto (default): true when the log has the whole state, else measured (said on stderr); "
                "true: fit to the true state; measured: to the observed pose only (x_meas..psi_meas)")
      ->check(CLI::IsMember({"auto", "true", "measured"}));
  c->add_option("--threads", a->threads,
                "Threads for the residuals (default 1); the estimate does not depend on it")
      ->check(DecimalInteger(1, 1024));
  c->add_option("--params", a->params, "Override file laid over the experiment (repeatable)")
      ->allow_extra_args(false);
  c->add_option("--set", a->set, "Override a key of the experiment (repeatable)")->allow_extra_args(false);
  c->add_option("--out", a->out, "Output directory (default results/identify/<log stem>)")
      ->check(NonEmptyPath());
  c->add_flag("--quiet", a->quiet, "Print nothing on success");
  add_progress_options(c, a->progress);
  return [a, command_line] { return run_identify(*a, command_line); };
}

}  // namespace quadtune::cli
